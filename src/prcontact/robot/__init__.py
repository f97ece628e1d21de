"""The planar 3-RRR parallel robot: parameters, kinematics, operational-space dynamics.

Two evaluation paths with identical results:

- :class:`RobotModel`: batched numpy, one pose ``(3,)`` or many ``(..., 3)``, for offline work;
- :class:`RealtimeModel` (``RobotModel(...).realtime()``): compiled single-pose kernels with
  preallocated buffers, for the 1 kHz loop.
"""

from prcontact.robot.config import load_robot, load_robot_sets
from prcontact.robot.kinematics import (
    ForwardKinematicsResult,
    JointAngles,
    SingularityMeasure,
    wrap_angle,
)
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import (
    BodyParameters,
    JointFriction,
    LegParameters,
    RobotParameters,
    symmetric_robot,
)
from prcontact.robot.perturbation import ParameterErrors, perturb
from prcontact.robot.realtime import ModelStatus, RealtimeModel

__all__ = [
    "BodyParameters",
    "ForwardKinematicsResult",
    "JointAngles",
    "JointFriction",
    "LegParameters",
    "ModelStatus",
    "ParameterErrors",
    "RealtimeModel",
    "RobotModel",
    "RobotParameters",
    "SingularityMeasure",
    "load_robot",
    "load_robot_sets",
    "perturb",
    "symmetric_robot",
    "wrap_angle",
]
