"""Immutable parameters of a planar 3-RRR parallel robot.

Conventions (seed paper section 2; ``docs/sources.md``): plane x-y, angles
counter-clockwise, SI units, angles in radians. Leg ``i`` has its actuated base joint at
``B_i``, an active link of length ``l1`` to the elbow ``E_i``, a passive link of length
``l2`` to the coupling point ``C_i``::

    E_i = B_i + l1 u(psi_i + qa_i)
    C_i = E_i + l2 u(psi_i + qa_i + qp_i) = p + R(phi) b_i
    qc_i = phi - (psi_i + qa_i + qp_i)

with ``u(t) = [cos t, sin t]``, ``p = [x, y]`` and ``b_i`` the coupling point in the
platform frame. Each body's centre of mass is a 2-vector in its body frame (x along the
link from its proximal joint; for the platform, from ``P``) and may lie off the axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from prcontact.errors import ConfigError

Vector2 = tuple[float, float]


def _check_finite(owner: str, name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{owner}.{name} = {value!r} is not a finite number; give a real value")


def _check_positive(owner: str, name: str, value: float) -> None:
    _check_finite(owner, name, value)
    if value <= 0.0:
        raise ConfigError(f"{owner}.{name} = {value!r} must be > 0")


def _check_nonnegative(owner: str, name: str, value: float) -> None:
    _check_finite(owner, name, value)
    if value < 0.0:
        raise ConfigError(f"{owner}.{name} = {value!r} must be >= 0")


def _vector2(owner: str, name: str, value: object) -> Vector2:
    try:
        vx, vy = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(
            f"{owner}.{name} = {value!r} must be a 2-vector [x, y] of numbers"
        ) from None
    _check_finite(owner, name, vx)
    _check_finite(owner, name, vy)
    return (vx, vy)


@dataclass(frozen=True)
class BodyParameters:
    """Inertial parameters of one rigid body moving in the plane.

    Parameters
    ----------
    mass : float
        Mass (kg), > 0.
    com : tuple of float
        Centre of mass ``[sx, sy]`` in the body frame (m). For a link the frame's x axis
        runs from its proximal joint along the link; for the platform the origin is ``P``.
    inertia : float
        Moment of inertia about the centre of mass, about z (kg m^2), > 0.
    """

    mass: float
    com: Vector2
    inertia: float

    def __post_init__(self) -> None:
        _check_positive("body", "mass", self.mass)
        _check_positive("body", "inertia", self.inertia)
        object.__setattr__(self, "com", _vector2("body", "com", self.com))


@dataclass(frozen=True)
class JointFriction:
    """Friction of one joint, ``tau = viscous * qdot + coulomb * sign(qdot)``.

    Parameters
    ----------
    viscous : float
        Viscous coefficient (N m s/rad), >= 0.
    coulomb : float
        Coulomb friction torque (N m), >= 0. Zeroed below the robot's
        ``coulomb_deadband`` joint speed.
    """

    viscous: float = 0.0
    coulomb: float = 0.0

    def __post_init__(self) -> None:
        _check_nonnegative("friction", "viscous", self.viscous)
        _check_nonnegative("friction", "coulomb", self.coulomb)


@dataclass(frozen=True)
class LegParameters:
    """Geometry, working mode, inertia and friction of one RRR leg.

    Parameters
    ----------
    base : tuple of float
        Position ``B_i`` of the actuated base joint (m).
    psi : float
        Leg angle ``psi_i`` (rad): the active link's absolute angle is ``psi_i + qa_i``.
    l1, l2 : float
        Lengths of the active and the passive link (m).
    coupling : tuple of float
        Coupling point ``b_i`` in the platform frame (m).
    active, passive : BodyParameters
        Inertial parameters of the active and the passive link.
    friction_active, friction_passive, friction_coupling : JointFriction
        Friction of the base (active), elbow (passive) and coupling joint.
    working_mode : int
        ``+1`` for ``qp in (0, pi)`` (default), ``-1`` for ``qp in (-pi, 0)``.
    """

    base: Vector2
    psi: float
    l1: float
    l2: float
    coupling: Vector2
    active: BodyParameters
    passive: BodyParameters
    friction_active: JointFriction = field(default_factory=JointFriction)
    friction_passive: JointFriction = field(default_factory=JointFriction)
    friction_coupling: JointFriction = field(default_factory=JointFriction)
    working_mode: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "base", _vector2("leg", "base", self.base))
        object.__setattr__(self, "coupling", _vector2("leg", "coupling", self.coupling))
        _check_finite("leg", "psi", self.psi)
        _check_positive("leg", "l1", self.l1)
        _check_positive("leg", "l2", self.l2)
        if self.working_mode not in (1, -1):
            raise ConfigError(
                f"leg.working_mode = {self.working_mode!r} must be +1 (qp in (0, pi)) "
                "or -1 (qp in (-pi, 0))"
            )


@dataclass(frozen=True)
class RobotParameters:
    """All parameters of a planar 3-RRR parallel robot.

    Parameters
    ----------
    legs : tuple of LegParameters
        Exactly three legs, in chain order C1, C2, C3.
    platform : BodyParameters
        The moving platform; its centre of mass is given relative to ``P``.
    coulomb_deadband : float
        Joint speed (rad/s) below which Coulomb friction is zeroed, so that the
        friction model does not chatter at rest.
    """

    legs: tuple[LegParameters, LegParameters, LegParameters]
    platform: BodyParameters
    coulomb_deadband: float = 0.01

    def __post_init__(self) -> None:
        legs = tuple(self.legs)
        if len(legs) != 3:
            raise ConfigError(f"a 3-RRR robot needs exactly 3 legs, got {len(legs)}")
        object.__setattr__(self, "legs", legs)
        _check_nonnegative("robot", "coulomb_deadband", self.coulomb_deadband)

    @property
    def coupling_radius(self) -> float:
        """The mean distance of the coupling points from the platform's point ``P`` (m),
        see :attr:`PackedParameters.coupling_radius`."""
        return pack(self).coupling_radius

    def with_changes(self, **changes: object) -> RobotParameters:
        """Return a copy with some fields replaced (the parameters themselves are immutable).

        Parameters
        ----------
        **changes
            Field names of :class:`RobotParameters` and their new values.

        Returns
        -------
        RobotParameters
            The modified copy.
        """
        return replace(self, **changes)

    def frictionless(self) -> RobotParameters:
        """Return a copy with all joint friction set to zero.

        Returns
        -------
        RobotParameters
            The same robot without friction.
        """
        zero = JointFriction()
        legs = tuple(
            replace(leg, friction_active=zero, friction_passive=zero, friction_coupling=zero)
            for leg in self.legs
        )
        return replace(self, legs=legs)


def symmetric_robot(
    base_radius: float = 0.6829,
    l1: float = 0.5816,
    l2: float = 0.6198,
    platform_radius: float = 0.107,
    psi_deg: tuple[float, float, float] = (90.0, 210.0, 330.0),
    beta_deg: tuple[float, float, float] = (0.0, 120.0, 240.0),
    active: BodyParameters | None = None,
    passive: BodyParameters | None = None,
    platform: BodyParameters | None = None,
    friction: tuple[JointFriction, JointFriction] | None = None,
) -> RobotParameters:
    """Build a symmetric 3-RRR with base joints ``B_i = r_b [sin psi_i, -cos psi_i]``.

    The defaults are the nominal IMES robot of docs/sources.md: masses 2.272 / 0.75 / 0.642 kg,
    centres of mass 0.29 m and 0.311 m along the links, rod and disc inertias.

    Parameters
    ----------
    base_radius : float
        Distance of every base joint from the origin (m).
    l1, l2 : float
        Active and passive link lengths (m).
    platform_radius : float
        Distance ``r_p`` of the coupling points from ``P`` (m).
    psi_deg, beta_deg : tuple of float
        Leg angles and coupling-point angles (degrees).
    active, passive, platform : BodyParameters, optional
        Inertial parameters; defaults as above.
    friction : tuple of JointFriction, optional
        (active, passive) joint friction used for every leg; default frictionless.

    Returns
    -------
    RobotParameters
        The symmetric robot.
    """
    active = active or BodyParameters(2.272, (0.29, 0.0), 2.272 * l1**2 / 12.0)
    passive = passive or BodyParameters(0.75, (0.311, 0.0), 0.75 * l2**2 / 12.0)
    platform = platform or BodyParameters(0.642, (0.0, 0.0), 0.642 * platform_radius**2 / 2.0)
    f_active, f_passive = friction or (JointFriction(), JointFriction())
    legs = []
    for psi_i, beta_i in zip(np.deg2rad(psi_deg), np.deg2rad(beta_deg), strict=True):
        legs.append(
            LegParameters(
                base=(base_radius * math.sin(psi_i), -base_radius * math.cos(psi_i)),
                psi=float(psi_i),
                l1=l1,
                l2=l2,
                coupling=(platform_radius * math.cos(beta_i), platform_radius * math.sin(beta_i)),
                active=active,
                passive=passive,
                friction_active=f_active,
                friction_passive=f_passive,
            )
        )
    return RobotParameters(legs=tuple(legs), platform=platform)


# Column layout of the packed leg array used by the numerical kernels. Module-level
# integers, so numba treats them as compile-time constants.
BX, BY, PSI, L1, L2, BPX, BPY, MODE = range(8)
M1, S1X, S1Y, I1, M2, S2X, S2Y, I2 = range(8, 16)
RV_A, RC_A, RV_P, RC_P, RV_C, RC_C = range(16, 22)
N_LEG_COLUMNS = 22
# Layout of the packed platform array.
MP, SPX, SPY, IP, DEADBAND = range(5)


@dataclass(frozen=True)
class PackedParameters:
    """Parameters as float arrays for the numerical kernels (read-only).

    Attributes
    ----------
    legs : numpy.ndarray
        Shape (3, N_LEG_COLUMNS); columns named by the module constants ``BX`` ... ``RC_C``.
    platform : numpy.ndarray
        ``[m_P, s_Px, s_Py, I_P, coulomb_deadband]``.
    """

    legs: np.ndarray
    platform: np.ndarray

    @property
    def coupling_radius(self) -> float:
        """The mean distance ``|b_i|`` of the coupling points from the platform's point
        ``P`` (m): the length that makes a rotation of the platform comparable with a
        translation (the singularity measure's reference length, a rotation's length on
        a retraction's path, the orientation's scale in the spatial blocks)."""
        return float(np.mean(np.hypot(self.legs[:, BPX], self.legs[:, BPY])))


def pack(params: RobotParameters) -> PackedParameters:
    """Pack robot parameters into the float arrays the kernels read.

    Parameters
    ----------
    params : RobotParameters
        The robot.

    Returns
    -------
    PackedParameters
        Read-only arrays.
    """
    legs = np.empty((3, N_LEG_COLUMNS))
    for i, leg in enumerate(params.legs):
        legs[i] = (
            *leg.base,
            leg.psi,
            leg.l1,
            leg.l2,
            *leg.coupling,
            leg.working_mode,
            leg.active.mass,
            *leg.active.com,
            leg.active.inertia,
            leg.passive.mass,
            *leg.passive.com,
            leg.passive.inertia,
            leg.friction_active.viscous,
            leg.friction_active.coulomb,
            leg.friction_passive.viscous,
            leg.friction_passive.coulomb,
            leg.friction_coupling.viscous,
            leg.friction_coupling.coulomb,
        )
    p = params.platform
    platform = np.array([p.mass, *p.com, p.inertia, params.coulomb_deadband])
    legs.setflags(write=False)
    platform.setflags(write=False)
    return PackedParameters(legs=legs, platform=platform)
