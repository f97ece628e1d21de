"""prcontact: safe physical human-robot collaboration with parallel robots.

Subpackages
-----------
robot
    Parameters, kinematics and operational-space dynamics of a planar 3-RRR.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("prcontact")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"
