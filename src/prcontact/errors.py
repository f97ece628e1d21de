"""Exceptions raised by prcontact.

Every exception carries a message that names what is wrong and how to fix it.
All derive from :class:`PrcontactError`, so a caller (the CLI, a supervisor loop)
can catch the whole family at once.
"""

from __future__ import annotations


class PrcontactError(Exception):
    """Base class of every error raised by prcontact."""


class ConfigError(PrcontactError, ValueError):
    """A configuration file or parameter value is invalid (unknown, missing or mistyped key)."""


class KinematicsError(PrcontactError, ValueError):
    """Base class of the kinematic errors (unreachable, singular, no convergence)."""


class UnreachablePoseError(KinematicsError):
    """A platform pose cannot be reached by (at least) one leg.

    Attributes
    ----------
    leg : int
        Index (0-based) of the first leg that cannot reach the pose.
    index : int or None
        Index of the offending pose in a batch, ``None`` for a single pose.
    """

    def __init__(self, message: str, leg: int, index: int | None = None) -> None:
        super().__init__(message)
        self.leg = leg
        self.index = index


class SingularPoseError(KinematicsError):
    """The robot is at (or too close to) a singular configuration.

    Attributes
    ----------
    kind : str
        ``"leg"`` for a stretched or folded leg (type I, ``sin qp = 0``),
        ``"platform"`` for a platform singularity (type II, ``det(d delta_red/dx) = 0``).
    leg : int or None
        Index of the leg for a type-I singularity.
    index : int or None
        Index of the offending pose in a batch, ``None`` for a single pose.
    """

    def __init__(
        self, message: str, kind: str, leg: int | None = None, index: int | None = None
    ) -> None:
        super().__init__(message)
        self.kind = kind
        self.leg = leg
        self.index = index


class ForwardKinematicsError(KinematicsError):
    """Newton-Raphson forward kinematics did not converge (or left the working mode).

    Attributes
    ----------
    iterations : int
        Iterations done.
    residual : float
        Largest loop-closure error ``| |C_i - E_i| - l2_i |`` (m) at the last iterate.
    """

    def __init__(self, message: str, iterations: int, residual: float) -> None:
        super().__init__(message)
        self.iterations = iterations
        self.residual = residual


class DatasetError(PrcontactError, ValueError):
    """A dataset file does not match the schema or its manifest."""


class ModelFileError(PrcontactError, ValueError):
    """A model file is not a valid prcontact model (foreign, damaged or edited)."""


class ReplayError(PrcontactError, ValueError):
    """A log or bag cannot be replayed (missing columns, topics or joints)."""


class ScenarioError(PrcontactError, ValueError):
    """A scenario cannot be set up as asked (unreachable, or the contact cannot be placed)."""


class PlantError(PrcontactError):
    """The simulation left its valid range (loop gap, NaN, joint limit): the run is void."""


class ServeError(PrcontactError):
    """The bench cannot serve: no monitor answers."""


class UnknownFamilyError(ConfigError):
    """A name that is no policy family's."""


class RealtimePriorityError(PrcontactError):
    """The system does not allow the real-time scheduling asked for."""
