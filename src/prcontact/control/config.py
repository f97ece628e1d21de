"""Configuration of the robot-side stack: control, observer, detection, reactions (the
published values: docs/sources.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from prcontact.errors import ConfigError
from prcontact.tomlio import load_file


def _all_positive(owner: str, name: str, values: tuple[float, ...]) -> None:
    if not all(math.isfinite(v) and v > 0.0 for v in values):
        raise ConfigError(f"{owner}.{name} = {list(values)} must all be > 0")


@dataclass(frozen=True)
class ImpedanceConfig:
    """Cartesian impedance controller with factorization damping design.

    Parameters
    ----------
    stiffness : tuple of float
        ``K_d`` diagonal (N/m, N/m, N m/rad); the seed uses 2 N/mm, 2 N/mm, 85 N m/rad.
    damping_ratio : float
        ``D_xi`` (times identity); 1 is critical damping.
    """

    stiffness: tuple[float, float, float] = (2000.0, 2000.0, 85.0)
    damping_ratio: float = 1.0

    def __post_init__(self) -> None:
        _all_positive("impedance", "stiffness", self.stiffness)
        if not (math.isfinite(self.damping_ratio) and self.damping_ratio >= 0.0):
            raise ConfigError("impedance.damping_ratio must be >= 0")


OBSERVERS = ("momentum", "kalman", "sliding_mode", "imu")
"""The external-wrench observers of the stack, by ``[observer] kind``."""


@dataclass(frozen=True)
class KalmanObserverConfig:
    """A Kalman filter on the generalized momentum, the external wrench a random walk
    (Wahrburg et al. 2018; compared on this robot in ICRA 2023: docs/sources.md).

    Per axis the state is ``[p, F_ext]``: ``p`` moves with the platform force
    ``J_qa,x^T tau_a - beta + F_ext`` and is measured as ``M_x xd``. The stack runs the
    steady-state gains of these noises (:func:`~prcontact.control.observers.kalman_gains`).

    Parameters
    ----------
    input_noise : tuple of float
        Standard deviation of the platform force from the measured torques, per tick
        (N, N, N m): the torque noise mapped to the platform.
    force_noise : tuple of float
        Random-walk intensity of ``F_ext`` (N/sqrt(s), N m/sqrt(s)): how fast a contact's
        force is expected to change. Higher is faster and noisier.
    momentum_noise : tuple of float
        Standard deviation of the momentum ``M_x xd`` from the filtered encoder rates
        (N s, N m s).
    """

    input_noise: tuple[float, float, float] = (4.0, 4.0, 0.4)
    force_noise: tuple[float, float, float] = (10.0, 10.0, 1.0)
    momentum_noise: tuple[float, float, float] = (0.05, 0.05, 0.005)

    def __post_init__(self) -> None:
        for name in ("input_noise", "force_noise", "momentum_noise"):
            _all_positive("observer.kalman", name, getattr(self, name))


@dataclass(frozen=True)
class SlidingModeObserverConfig:
    """A second-order sliding-mode (super-twisting) observer on the generalized momentum
    with linear terms (Garofalo et al. 2019; compared on this robot in ICRA 2023:
    docs/sources.md).

    With ``e = M_x xd - p_hat``: ``dp_hat/dt = J_qa,x^T tau_a - beta + F_hat + T_1
    sqrt|e| sgn(e) + S_1 e`` and ``dF_hat/dt = T_2 sgn(e) + S_2 e``. The linear part is a
    critically damped second order of ``bandwidth`` (``S_1 = 2 omega``, ``S_2 =
    omega^2``); the super-twisting part has Levant's gains for a wrench whose rate is at
    most ``force_rate_bound`` (``T_2 = 1.1 L``, ``T_1 = 1.5 sqrt(L)``).

    Parameters
    ----------
    bandwidth : tuple of float
        ``omega`` (rad/s).
    force_rate_bound : tuple of float
        ``L`` (N/s, N m/s): the super-twisting part tracks a wrench changing this fast in
        finite time; 0 leaves the linear observer.
    """

    bandwidth: tuple[float, float, float] = (60.0, 60.0, 60.0)
    force_rate_bound: tuple[float, float, float] = (200.0, 200.0, 20.0)

    def __post_init__(self) -> None:
        _all_positive("observer.sliding_mode", "bandwidth", self.bandwidth)
        if not all(math.isfinite(v) and v >= 0.0 for v in self.force_rate_bound):
            raise ConfigError(
                f"observer.sliding_mode.force_rate_bound = {list(self.force_rate_bound)} "
                "must all be >= 0"
            )


@dataclass(frozen=True)
class ImuObserverConfig:
    """The wrench from the dynamics, with the platform's acceleration from an extended
    Kalman filter that fuses the encoders' pose and one IMU on the platform (the authors'
    RA-L 2025 approach: docs/sources.md).

    The filter's state is the platform's pose, twist and acceleration (a white jerk on
    each axis) and the IMU's biases (random walks). It is corrected each tick by the
    pose from the forward kinematics of the encoders and by the IMU's accelerometer (two
    axes in the plane, with the lever arm of its mount) and gyroscope (about the plane's
    normal). The wrench is ``F_ext_hat = M_x xdd_hat + c_x + F_fr,x - J_qa,x^T tau_a``
    through a first-order low-pass: no observer's first-order lag.

    Parameters
    ----------
    mount_position : tuple of float
        The IMU's position in platform coordinates (m), as the robot was built.
    mount_angle_deg : float
        The angle of its x axis from the platform's.
    accelerometer_noise, gyroscope_noise : float
        Standard deviation of one sample (m/s^2, rad/s): the sensor's noise density times
        the square root of its output bandwidth.
    accelerometer_bias_walk, gyroscope_bias_walk : float
        Random-walk intensity of the biases (m/s^2/sqrt(s), rad/s/sqrt(s)).
    accelerometer_bias, gyroscope_bias : float
        Standard deviation of the initial biases (m/s^2, rad/s): the datasheet's offset.
    jerk_noise : tuple of float
        White-jerk intensity per axis (m/s^3/sqrt(Hz), rad/s^3/sqrt(Hz)): how fast the
        platform's acceleration may change. Higher follows a contact's onset sooner and
        passes more noise.
    pose_noise : tuple of float
        Standard deviation of the pose from the forward kinematics (m, m, rad): beyond the
        encoders' resolution, the structure's own compliance, which bends the links under
        the accelerations by about a milliradian of the platform's angle. Trusted more,
        the filter passes that deformation's second difference into the acceleration.
    force_cutoff_hz : float
        Cut-off of the low-pass on the wrench: the measured torques' noise enters it
        unfiltered otherwise.
    """

    mount_position: tuple[float, float] = (0.04, 0.02)
    mount_angle_deg: float = 0.0
    accelerometer_noise: float = 0.011
    gyroscope_noise: float = 7.7e-4
    accelerometer_bias_walk: float = 2e-4
    gyroscope_bias_walk: float = 1e-5
    accelerometer_bias: float = 0.11
    gyroscope_bias: float = 5e-3
    jerk_noise: tuple[float, float, float] = (300.0, 300.0, 3000.0)
    pose_noise: tuple[float, float, float] = (1e-4, 1e-4, 1e-3)
    force_cutoff_hz: float = 30.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (*self.mount_position, self.mount_angle_deg)):
            raise ConfigError("observer.imu.mount_position and mount_angle_deg must be finite")
        for name in (
            "accelerometer_noise",
            "gyroscope_noise",
            "accelerometer_bias_walk",
            "gyroscope_bias_walk",
            "accelerometer_bias",
            "gyroscope_bias",
            "force_cutoff_hz",
        ):
            _all_positive("observer.imu", name, (getattr(self, name),))
        _all_positive("observer.imu", "jerk_noise", self.jerk_noise)
        _all_positive("observer.imu", "pose_noise", self.pose_noise)


@dataclass(frozen=True)
class ObserverConfig:
    """The observer of the external wrench in platform coordinates, from encoders and
    motor torques.

    Parameters
    ----------
    kind : str
        One of :data:`OBSERVERS`: ``"momentum"``, the generalized-momentum observer of
        the seed (first order: the default for a robot without an IMU,
        ``configs/stack_without_imu.toml``); ``"kalman"``
        (:class:`KalmanObserverConfig`); ``"sliding_mode"``
        (:class:`SlidingModeObserverConfig`); ``"imu"``, the wrench from the dynamics
        with an IMU on the platform (:class:`ImuObserverConfig`; every measurement
        needs its ``imu``), the default. ``benchmarks/false_alarms.py`` compares them.
    gain : tuple of float
        The momentum observer's ``K_o`` diagonal (1/s): ``1 / 50 ms`` on every axis in
        the seed.
    kalman, sliding_mode, imu : dataclass
        The other observers' settings (used with their ``kind``).
    """

    kind: str = "imu"
    gain: tuple[float, float, float] = (20.0, 20.0, 20.0)
    kalman: KalmanObserverConfig = field(default_factory=KalmanObserverConfig)
    sliding_mode: SlidingModeObserverConfig = field(default_factory=SlidingModeObserverConfig)
    imu: ImuObserverConfig = field(default_factory=ImuObserverConfig)

    def __post_init__(self) -> None:
        if self.kind not in OBSERVERS:
            raise ConfigError(
                f"observer.kind = {self.kind!r} is not an observer; choose one of "
                f"{', '.join(OBSERVERS)}"
            )
        _all_positive("observer", "gain", self.gain)


@dataclass(frozen=True)
class DetectionConfig:
    """Contact detection on ``F_ext_hat``.

    Parameters
    ----------
    threshold : tuple of float
        ``eps``: a contact when any ``|F_ext_hat,i| > eps_i (1 + rho n)`` (N, N, N m).
        The default is the default observer's (the IMU fusion's) per axis without a
        false alarm in ``benchmarks/false_alarms.py``'s hour of free motion; the authors'
        is ``[10 N, 10 N, 1 N m]`` (with their momentum observer).
    hard_limit : tuple of float
        Above any of these the stack stops the task's motion in zero-g (N, N, N m); a
        reaction commanded then still runs, and a running reaction goes on
        (:meth:`~prcontact.control.stack.RobotStack.after_tick`).
    inertial_relative : float
        ``rho``: how much the threshold rises with the inertial force the reference
        demands, ``n = ||M_x xdd_d / eps||`` through a first-order low-pass. The
        estimate's error in free motion grows with it (the model's mass errors), and a
        contact does not raise it; 0 keeps ``eps``.
    inertial_time_constant : float
        Of that low-pass (s): about the observer's response time, so that the threshold
        rises as the error does.
    """

    threshold: tuple[float, float, float] = (10.3, 11.0, 1.34)
    hard_limit: tuple[float, float, float] = (60.0, 60.0, 3.0)
    inertial_relative: float = 0.2
    inertial_time_constant: float = 0.015

    def __post_init__(self) -> None:
        _all_positive("detection", "threshold", self.threshold)
        _all_positive("detection", "hard_limit", self.hard_limit)
        if not (math.isfinite(self.inertial_relative) and self.inertial_relative >= 0.0):
            raise ConfigError(
                f"detection.inertial_relative = {self.inertial_relative} must be >= 0"
            )
        if not self.inertial_time_constant > 0.0:
            raise ConfigError("detection.inertial_time_constant must be > 0 s")
        if any(h <= t for h, t in zip(self.hard_limit, self.threshold, strict=True)):
            raise ConfigError("detection.hard_limit must exceed detection.threshold on every axis")


@dataclass(frozen=True)
class MotionLimits:
    """Limits of a jerk-limited point-to-point motion, per axis ``[x, y, phi]``.

    Parameters
    ----------
    velocity : tuple of float
        (m/s, m/s, rad/s).
    acceleration : tuple of float
        (m/s^2, m/s^2, rad/s^2).
    jerk : tuple of float
        (m/s^3, m/s^3, rad/s^3).
    """

    velocity: tuple[float, float, float] = (0.3, 0.3, 1.0)
    acceleration: tuple[float, float, float] = (2.0, 2.0, 6.0)
    jerk: tuple[float, float, float] = (40.0, 40.0, 120.0)

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            _all_positive("motion", name, getattr(self, name))


def _reaction_limits() -> MotionLimits:
    # fast from a stop: the contact's force falls within tens of ms; from rest (start =
    # "at_rest") the braking is the controller's, not the profile's, which keeps the
    # start from pressing harder (benchmarks/reactions.py; docs/bench.md)
    return MotionLimits(
        velocity=(1.0, 1.0, 6.0), acceleration=(30.0, 30.0, 120.0), jerk=(3000.0, 3000.0, 12000.0)
    )


OPENING_VARIANTS = ("chain_joints", "platform_rotation")
OPENING_KEEPS = ("position", "orientation")
RETRACTION_DIRECTIONS = ("path", "force", "joint_torque")
REACTION_STARTS = ("moving", "at_rest")


@dataclass(frozen=True)
class ReactionConfig:
    """Reactions (:mod:`prcontact.control.reactions`; the authors' in ``docs/sources.md``).

    Parameters
    ----------
    retraction_distance : float
        ``d_retr``: how far the platform moves back (m; for ``path``, rotations count with
        the platform's coupling radius). The authors' default is 0.3 m; on the bench a
        longer retraction sweeps the links into more second contacts
        (``benchmarks/reactions.py``), so the default is shorter.
    retraction_direction : str
        ``path``: back along the commanded motion, orientation included (every link
        retraces poses it passed before the contact; where the robot was not commanded
        to move, along the force); ``force``: along ``F_ext_hat`` in the plane,
        orientation held (the authors'); ``joint_torque``: the platform motion of the
        motors moving along the estimated external joint torques ``J_x,qa^T F_ext_hat``,
        translation part.
    retraction_onset_level : float
        Where the contact began, as far as the robot can tell: the last pose whose
        ``|F_ext_hat,i|`` was below this share of its detection threshold on every axis.
        A retraction goes at least ``retraction_onset_margin`` beyond it: a body part
        that gave way under a slowly rising force springs back to that pose once
        released, and a retraction that stops short meets it there again
        (``benchmarks/reactions.py``). 0 retracts ``retraction_distance`` alone.
    retraction_onset_margin : float
        How far beyond the onset pose a retraction goes (m; rotations count with the
        platform's coupling radius).
    retraction : MotionLimits
        Limits of the retraction motion.
    opening_variant : str
        ``chain_joints``: open the clamped chain in its joint space (the authors' later
        code); ``platform_rotation``: rotate the platform by ``opening_angle_deg`` the way
        that opens the chain (the seed's predecessor).
    opening_passive_angle : float
        ``chain_joints``: the chain's passive angle decreases by this much (rad), so its
        gap ``pi - qp`` opens. The authors use 0.1 rad; by detection a chain has often
        closed on the hand by more than that, so the default opens further.
    opening_active_angle : float
        ``chain_joints``: the chain's active joint moves by this much (rad) with the sign
        of the estimated external torque on its motor; 0 holds it.
    opening_keep : str
        ``chain_joints``: what the one remaining freedom keeps, ``position`` (the
        authors' priority: the platform position, then its orientation) or
        ``orientation``.
    opening_angle_deg : float
        ``platform_rotation``: ``phi_SO``, the platform rotation (deg).
    opening : MotionLimits
        Limits of the structure-opening motion.
    start : str
        Where a reaction's reference starts: ``moving``, from the estimated pose and
        velocity (the reference first brakes within the reaction's limits, still moving
        into the person); ``at_rest``, from the estimated pose at rest (the reference
        stops at once and the controller brakes the robot as hard as the reaction
        stiffness and the torque limits allow).
    stiffness : tuple of float
        Cartesian stiffness while a retraction or an opening runs (N/m, N/m, N m/rad);
        the authors' reaction stiffness is 2 N/mm, 2 N/mm, 85 N m/rad, whatever the
        stiffness of the task before.
    passive_limits_deg : tuple of float
        A reaction's path keeps every passive angle ``qp`` within these (deg); the
        robot's elbow stops lie outside.
    workspace_radius : float
        A reaction's path keeps ``|[x, y]|`` within this (m).
    orientation_limit_deg : float
        A reaction's path keeps ``|phi|`` within this (deg).
    min_platform_measure, min_leg_measure : float
        A reaction's path keeps the singularity measures (platform, legs) above these.
    reach_checks : int
        Points along a reaction's path checked against the limits above; a motion that
        would leave them is shortened to the last feasible point.
    zero_g_friction_compensation : bool
        Whether the zero-g mode compensates the model's joint friction.
    zero_g_damping : tuple of float
        Light viscous damping of the zero-g mode (N s/m, N s/m, N m s/rad), so that a robot
        pushed away by a person (or compensated to near zero friction) comes to rest
        instead of coasting into a singularity. Zero makes it a pure zero-g mode.
    """

    retraction_distance: float = 0.1
    retraction_direction: str = "path"
    retraction_onset_level: float = 0.3
    retraction_onset_margin: float = 0.05
    retraction: MotionLimits = field(default_factory=_reaction_limits)
    opening_variant: str = "chain_joints"
    opening_passive_angle: float = 0.2
    opening_active_angle: float = 0.02
    opening_keep: str = "orientation"
    opening_angle_deg: float = 10.0
    opening: MotionLimits = field(default_factory=_reaction_limits)
    start: str = "at_rest"
    stiffness: tuple[float, float, float] = (2000.0, 2000.0, 85.0)
    passive_limits_deg: tuple[float, float] = (25.0, 155.0)
    workspace_radius: float = 0.4
    orientation_limit_deg: float = 45.0
    min_platform_measure: float = 0.2
    min_leg_measure: float = 0.15
    reach_checks: int = 10
    zero_g_friction_compensation: bool = True
    zero_g_damping: tuple[float, float, float] = (20.0, 20.0, 0.5)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) and v >= 0.0 for v in self.zero_g_damping):
            raise ConfigError("reactions.zero_g_damping must be >= 0 on every axis")
        if not (self.retraction_distance > 0.0 and 0.0 < self.opening_angle_deg < 90.0):
            raise ConfigError(
                "reactions.retraction_distance must be > 0 and reactions.opening_angle_deg "
                "in (0, 90)"
            )
        if not (0.0 <= self.retraction_onset_level < 1.0 and self.retraction_onset_margin >= 0.0):
            raise ConfigError(
                "reactions.retraction_onset_level must be in [0, 1) (0: no onset) and "
                "reactions.retraction_onset_margin >= 0"
            )
        for name, value, choices in (
            ("opening_variant", self.opening_variant, OPENING_VARIANTS),
            ("opening_keep", self.opening_keep, OPENING_KEEPS),
            ("retraction_direction", self.retraction_direction, RETRACTION_DIRECTIONS),
            ("start", self.start, REACTION_STARTS),
        ):
            if value not in choices:
                raise ConfigError(
                    f"reactions.{name} = '{value}' is unknown; choose one of {', '.join(choices)}"
                )
        if not (0.0 < self.opening_passive_angle < 1.0 and 0.0 <= self.opening_active_angle < 1.0):
            raise ConfigError(
                "reactions.opening_passive_angle must be in (0, 1) rad and "
                "reactions.opening_active_angle in [0, 1) rad"
            )
        _all_positive("reactions", "stiffness", self.stiffness)
        lo, hi = self.passive_limits_deg
        if not 0.0 < lo < hi < 180.0:
            raise ConfigError("reactions.passive_limits_deg must satisfy 0 < low < high < 180")
        if not (
            self.workspace_radius > 0.0
            and 0.0 < self.orientation_limit_deg <= 180.0
            and self.min_platform_measure >= 0.0
            and self.min_leg_measure >= 0.0
            and self.reach_checks >= 1
        ):
            raise ConfigError(
                "reactions: workspace_radius must be > 0, orientation_limit_deg in (0, 180], "
                "the singularity minima >= 0 and reach_checks >= 1"
            )

    @property
    def opening_angle(self) -> float:
        """``phi_SO`` (rad)."""
        return math.radians(self.opening_angle_deg)


@dataclass(frozen=True)
class StackConfig:
    """The whole robot-side stack.

    Parameters
    ----------
    dt : float
        Sample time (s); the robot runs at 1 kHz.
    velocity_cutoff_hz : float or None
        Cut-off of the first-order low-pass on the differentiated joint angles (Hz);
        ``None`` uses the raw backward difference.
    torque_limit : float
        Saturation of the commanded motor torques (N m).
    impedance, observer, detection, motion, reactions : dataclass
        See the classes.
    """

    dt: float = 0.001
    velocity_cutoff_hz: float | None = 30.0
    torque_limit: float = 40.0
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    motion: MotionLimits = field(default_factory=MotionLimits)
    reactions: ReactionConfig = field(default_factory=ReactionConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.dt <= 0.01:
            raise ConfigError(f"stack.dt = {self.dt} must be in (0, 0.01] s")
        if self.velocity_cutoff_hz is not None and not (
            0.0 < self.velocity_cutoff_hz < 0.5 / self.dt
        ):
            raise ConfigError("stack.velocity_cutoff_hz must be between 0 and the Nyquist rate")
        if not self.torque_limit > 0.0:
            raise ConfigError("stack.torque_limit must be > 0")


def load_stack(path: str | Path) -> StackConfig:
    """Load the stack's settings from TOML (``configs/stack.toml``); absent keys keep
    their defaults.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    StackConfig
        The settings.

    Raises
    ------
    ConfigError
        For a missing file, or an unknown, missing or mistyped key (naming the key and
        the file).
    """
    return load_file(StackConfig, path)
