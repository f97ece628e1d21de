"""The robot-side stack: one object, stepped with one measurement per tick.

It sees only what a real robot measures (time, active and passive encoder angles, motor
torques) and keeps its own state: velocity filter, forward kinematics and model terms
(on the ``model`` parameter set), momentum observer, contact detection, trajectory and
reaction modes, impedance controller. It never reads simulation truth; the same object
runs in the simulation loop, on a replayed log, or on a robot.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from prcontact.control.config import RETRACTION_DIRECTIONS, MotionLimits, StackConfig
from prcontact.control.interface import Measurement, Reason, StackOutput
from prcontact.control.kernels import (
    FLAG_CONTACT,
    FLAG_HARD,
    FLAG_STATUS,
    GOAL_FIELDS,
    GOAL_OPENING,
    GOAL_RETRACTION,
    SETTINGS_FIELDS,
    SETTINGS_SIZE,
    STATE_FIELDS,
    STATE_SIZE,
    reaction_goal,
    stack_control,
    stack_tick,
)
from prcontact.control.observers import imu_settings, observer_settings
from prcontact.control.reactions import (
    PATH_MIN_SPEED,
    Action,
    Mode,
    ReactionTarget,
    reaction_for,
    reaction_target,
)
from prcontact.control.trajectory import PointToPoint
from prcontact.robot.buffers import as_vector, bind, copy_with_views
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import PackedParameters, RobotParameters
from prcontact.robot.realtime import ModelStatus, RealtimeModel


@dataclass(slots=True, eq=False)
class StackData:
    """What the stack's compiled tick reads and writes, in the order of
    :func:`~prcontact.control.kernels.stack_tick`'s arguments (the mode aside, which is
    the stack's output): the robot's parameters and the stack's configuration stay as
    they are, these change with every tick, as Pinocchio's ``Data`` beside its ``Model``.
    The arrays are never replaced, so a compiled caller (the monitor's tick, the bench's
    loop) may take them as they are; they are overwritten by each tick.

    Attributes
    ----------
    legs, platform, model_settings, model, info : numpy.ndarray
        The realtime model's :attr:`~prcontact.robot.realtime.RealtimeModel.kernel_arrays`:
        its packed legs and platform, its settings, its buffer of the model terms and its
        status info.
    state : numpy.ndarray
        The stack's state (:data:`~prcontact.control.kernels.STATE_FIELDS`): filters,
        observer, trajectory table, torque command.
    settings : numpy.ndarray
        The stack's configuration, packed (:data:`~prcontact.control.kernels.SETTINGS_FIELDS`).
    flags : numpy.ndarray
        The tick's model status, contact and hard limit (``FLAG_*``), int64.
    first : bool
        The next tick is the first: it starts the filters and the observer afresh.
    pending : tuple or None
        The command the next tick applies (:meth:`RobotStack.move_to`,
        :meth:`RobotStack.command`), None without one.
    """

    legs: np.ndarray
    platform: np.ndarray
    model_settings: np.ndarray
    model: np.ndarray
    info: np.ndarray
    state: np.ndarray
    settings: np.ndarray
    flags: np.ndarray
    first: bool = True
    pending: tuple | None = None


class RobotStack:
    """Filter, forward kinematics, observer, detection, trajectories, reactions, control.

    Parameters
    ----------
    params : RobotParameters
        The model the robot-side software uses (the ``model`` set, not the plant's).
    config : StackConfig
        Controller, observer, detection and reaction settings.

    Attributes
    ----------
    data : StackData
        The buffers and the state of the tick, for a caller that runs the compiled tick
        itself (:class:`~prcontact.monitor.monitor.ContactMonitor`).
    """

    def __init__(self, params: RobotParameters, config: StackConfig) -> None:
        self.params = params
        self.model = RealtimeModel(params)
        self.batch_model = RobotModel(params)  # the reactions' goals (once per reaction)
        self._settings = np.zeros(SETTINGS_SIZE)
        bind(self, self._settings, SETTINGS_FIELDS)
        self.config = config
        self._state = np.zeros(STATE_SIZE)
        bind(self, self._state, STATE_FIELDS)
        # after the model: a deep copy (fork) then copies the model's buffer, with its views,
        # before it meets these references to it
        self.data = StackData(
            *self.model.kernel_arrays, self._state, self._settings, np.zeros(3, dtype=np.int64)
        )
        self.reset()

    @property
    def config(self) -> StackConfig:
        """The stack's settings; setting them packs them for the compiled tick."""
        return self._config

    @config.setter
    def config(self, config: StackConfig) -> None:
        self._config = config
        fc = config.velocity_cutoff_hz
        reactions = config.reactions
        self._K[:] = config.impedance.stiffness
        self._K_reaction[:] = reactions.stiffness
        kind, self._observer[:] = observer_settings(config.observer, config.dt)
        self._ekf[:] = imu_settings(config.observer.imu, config.dt)
        self._eps[:] = config.detection.threshold
        self._hard[:] = config.detection.hard_limit
        self._zero_g_damping[:] = reactions.zero_g_damping
        self._scalars[:] = (
            1.0 if fc is None else 1.0 - math.exp(-2.0 * math.pi * fc * config.dt),
            config.dt,
            config.impedance.damping_ratio,
            config.torque_limit,
            float(reactions.zero_g_friction_compensation),
            float(kind),
            config.detection.inertial_relative,
            1.0 - math.exp(-config.dt / config.detection.inertial_time_constant),
            reactions.retraction_onset_level,
        )
        # packed once, so that the tick that decides a reaction computes only its goal
        self._goal_settings = goal_settings(reactions, self.batch_model.packed)
        self._goal = np.empty(3)

    def reset(self) -> None:
        """Forget all state: the next step starts the filters and the observer afresh."""
        self.data.first = True
        self._state[:] = 0.0
        self._trajectory: PointToPoint | None = None
        self.data.pending = None
        self.output = StackOutput(
            tau_a=self._tau_a,
            F_ext_hat=self._F_ext_hat,
            x_hat=self.model.x,
            xd_hat=self.model.xd,
            x_d=self._x_d,
            threshold=self._threshold,
        )

    def __deepcopy__(self, memo: dict) -> RobotStack:
        return copy_with_views(self, memo, {"_settings": SETTINGS_FIELDS, "_state": STATE_FIELDS})

    def fork(self) -> RobotStack:
        """An independent copy of the stack in its current state (filters, observer,
        trajectory, mode), for running a what-if branch from this tick.

        Returns
        -------
        RobotStack
            Stepping it does not change this stack, and vice versa.
        """
        shared = (self.params, self.config, self.batch_model)
        return copy.deepcopy(self, {id(o): o for o in shared})

    # --- commands (take effect at the next step) -----------------------------------------

    def move_to(self, x_goal: np.ndarray, limits: MotionLimits | None = None) -> None:
        """Start a jerk-limited point-to-point motion to ``x_goal`` at the next step.

        It starts from the current desired state (or the measured pose before the first
        motion), so the reference stays continuous.

        Parameters
        ----------
        x_goal : array_like
            Target pose ``[x, y, phi]``.
        limits : MotionLimits, optional
            Default: the stack's ``motion`` limits.
        """
        self.data.pending = ("move", np.array(x_goal, dtype=float), limits or self.config.motion)

    def command(self, action: Action, chain: int = -1, goal: np.ndarray | None = None) -> None:
        """Command a reaction at the next step.

        Parameters
        ----------
        action : Action
            ``RETRACTION`` (back along the commanded path, or along the estimated
            force), ``STRUCTURE_OPENING`` (open ``chain``), both in
            :mod:`prcontact.control.reactions`; ``ZERO_G`` (no stiffness: friction
            compensation and light damping), or ``NONE`` (keep going).
        chain : int
            The clamped chain (0-based) for a structure opening.
        goal : ReactionTarget, optional
            The reaction's target, as :meth:`reaction_goal` gave it when the reaction was
            chosen; by default it is computed at the next step.
        """
        if action == Action.STRUCTURE_OPENING and chain not in (0, 1, 2):
            raise ValueError(f"a structure opening needs chain 0, 1 or 2, got {chain}")
        if action != Action.NONE:
            self.data.pending = ("react", Action(action), (chain, goal))

    # --- the tick --------------------------------------------------------------------------

    @property
    def steady(self) -> bool:
        """The first tick is done and no command is pending: until a tick changes the mode,
        each tick is :func:`~prcontact.control.kernels.stack_tick` alone, which a compiled
        loop may call (the bench's, with :meth:`tick_arguments`)."""
        return not self.data.first and self.data.pending is None

    def tick_arguments(self) -> tuple:
        """The arguments of :func:`~prcontact.control.kernels.stack_tick` after the
        measurement for a steady stack: the realtime model's buffers, the stack's state
        and settings (without ``first``), then the mode (without ``pending``), the flags
        and the torque command it writes.

        Returns
        -------
        tuple
            ``(L, Pf, model settings, model buffer, info, state, settings, mode, flags,
            tau_a)``.
        """
        d = self.data
        return (
            *(d.legs, d.platform, d.model_settings, d.model, d.info, d.state, d.settings),
            *(int(self.output.mode), d.flags, self.output.tau_a),
        )

    def step(self, m: Measurement) -> StackOutput:
        """Process one measurement; return the torque command and the estimates.

        Parameters
        ----------
        m : Measurement
            This tick's measurement.

        Returns
        -------
        StackOutput
            The command and estimates (buffers overwritten by the next step).
        """
        d = self.data
        controlled = stack_tick(
            float(m.t),
            as_vector(m.qa, "qa"),
            as_vector(m.qp, "qp"),
            as_vector(m.tau_a, "tau_a"),
            NO_IMU if m.imu is None else as_vector(m.imu, "imu"),
            d.legs,
            d.platform,
            d.model_settings,
            d.model,
            d.info,
            d.state,
            d.settings,
            d.first,
            int(self.output.mode),  # numba takes an IntEnum member slowly (about 8 us)
            d.pending is not None,
            d.flags,
        )
        return self.after_tick(m, controlled)

    def after_tick(self, m: Measurement, controlled: bool) -> StackOutput:
        """The rest of a tick after the compiled :func:`~prcontact.control.kernels.stack_tick`
        (which the monitor's own compiled tick calls): the flags, and on a tick that
        changes the mode, the change and the control law.

        Parameters
        ----------
        m : Measurement
            This tick's measurement.
        controlled : bool
            What ``stack_tick`` returned.

        Returns
        -------
        StackOutput
            The command and estimates.
        """
        out = self.output
        rt = self.model
        d = self.data
        flags = d.flags
        out.contact, out.hard_limit = bool(flags[FLAG_CONTACT]), bool(flags[FLAG_HARD])
        if controlled:
            if out.model_status:  # a failed tick before
                rt.status = out.model_status = ModelStatus.OK
            return out
        rt.status = out.model_status = ModelStatus(int(flags[FLAG_STATUS]))
        if out.model_status != ModelStatus.OK:
            # Fail safe: without a valid model no torque can be computed; zero-g (no torque).
            self._enter_zero_g(Reason.MODEL_FAILURE)
            out.tau_a[:] = 0.0
            return out
        if d.first:
            d.first = False
            # hold the pose, unless a move is pending: it plans from rest at the pose itself
            # (the same trajectory, one plan fewer in the first tick)
            if d.pending is None or d.pending[0] != "move":
                self._start_motion(rt.x, rt.x.copy(), self.config.motion, m.t, from_rest=True)
        if out.hard_limit and out.mode == Mode.MOVE:
            # the task stops; a reaction moving away from the person goes on (at 1.5 m/s
            # an impact passes the hard limit, and zero-g waits to be pushed away:
            # benchmarks/reactions.py, docs/bench.md)
            pending = d.pending
            self._enter_zero_g(Reason.HARD_LIMIT)
            d.pending = pending  # applied below: a move is refused, a reaction runs
        if d.pending is not None:
            if self._trajectory is not None:  # the desired state now, to plan a move from
                self._trajectory.sample(m.t - self._t0[0], out.x_d, self._xd_d, self._xdd_d)
            self._apply_pending(m.t)
        stack_control(m.t, d.model, d.state, d.settings, int(out.mode))
        return out

    # --- mode changes ----------------------------------------------------------------------

    def _enter_zero_g(self, reason: Reason) -> None:
        self.output.mode = Mode.ZERO_G
        self.output.chain = -1
        self.output.reaction_fraction = math.nan
        self.output.reason = reason
        self._trajectory = None
        self.data.pending = None

    def _start_motion(self, x0, x_goal, limits, t, from_rest=False, mode=Mode.MOVE, chain=-1):
        xd0 = None if from_rest else self.model.xd
        self._follow(PointToPoint(x0, x_goal, limits, xd0=xd0), t)
        self.output.mode = mode
        self.output.chain = chain
        self.output.reaction_fraction = math.nan

    def _follow(self, trajectory: PointToPoint, t: float) -> None:
        """Follow ``trajectory`` from time ``t``: the compiled tick samples its table."""
        self._trajectory = trajectory
        self._segments[:] = trajectory.segments
        self._t0[0] = t

    def _apply_pending(self, t: float) -> None:
        kind, what, extra = self.data.pending
        self.data.pending = None
        given = None
        if kind == "react":
            extra, given = extra
        out = self.output
        rt = self.model
        stopped = self.stopped_at_hard_limit
        if kind == "move":
            if stopped:
                return  # the hard limit stopped the task: only reset() resumes one
            x0 = out.x_d.copy() if self._trajectory is not None else rt.x.copy()
            xd0 = self._xd_d.copy() if self._trajectory is not None else None
            self._follow(PointToPoint(x0, what, extra, xd0=xd0, xdd0=self._xdd_d.copy()), t)
            out.mode, out.chain, out.reason = Mode.MOVE, -1, Reason.COMMANDED
            out.reaction_fraction = math.nan
            return
        reactions = self.config.reactions
        target = None
        if what != Action.ZERO_G:
            target = self.reaction_goal(what, extra) if given is None else given
        if target is None or target.fraction <= 0.0:
            if stopped:  # still stopped at the hard limit: no task may resume
                reason = Reason.HARD_LIMIT
            elif what == Action.ZERO_G:
                reason = Reason.COMMANDED
            else:
                reason = Reason.NO_FORCE_DIRECTION if target is None else Reason.OUT_OF_REACH
            self._enter_zero_g(reason)
            return
        out.reason = Reason.COMMANDED
        reaction = reaction_for(what, extra)
        limits = reactions.retraction if what == Action.RETRACTION else reactions.opening
        at_rest = reactions.start == "at_rest"
        self._start_motion(
            rt.x.copy(), target.goal, limits, t, at_rest, mode=reaction.mode, chain=extra
        )
        out.reaction_fraction = float(target.fraction)

    @property
    def trajectory(self) -> PointToPoint | None:
        """The motion the stack follows (its goal is ``x_goal``); None before the first
        move and in zero-g."""
        return self._trajectory

    @property
    def stopped_at_hard_limit(self) -> bool:
        """The hard limit stopped the task in zero-g, and no reaction has run since."""
        out = self.output
        return out.mode == Mode.ZERO_G and out.reason == Reason.HARD_LIMIT

    @property
    def onset_pose(self) -> np.ndarray:
        """Where the contact began, as far as the stack can tell: the pose of the last
        tick whose ``F_ext_hat`` was below ``retraction_onset_level`` of the detection
        threshold on every axis (the retraction goes beyond it)."""
        return self._x_onset

    @property
    def path_velocity(self) -> np.ndarray | None:
        """The commanded platform velocity that a path retraction retraces: the motion's
        being followed, or the one the hard limit stopped (zero-g leaves it as it was);
        None in a reaction or another zero-g (a reaction's own path is not retraced)."""
        out = self.output
        if out.mode == Mode.MOVE and self._trajectory is not None:
            return self._xd_d
        if self.stopped_at_hard_limit:
            return self._xd_d
        return None

    def reaction_goal(self, action: Action, chain: int = -1) -> ReactionTarget | None:
        """Where a reaction would move to, from the current pose and ``F_ext_hat``.

        Parameters
        ----------
        action : Action
            ``RETRACTION`` or ``STRUCTURE_OPENING`` (see
            :mod:`prcontact.control.reactions`, and the stack's ``reactions`` settings).
        chain : int
            The clamped chain (0-based) of a structure opening.

        Returns
        -------
        ReactionTarget or None
            The goal pose ``[x, y, phi]`` and the share of the configured motion it
            commands (0 where none of it is within reach: the stack then falls back to
            zero-g); None for a retraction without a force direction (or for any other
            action).
        """
        if action not in (Action.RETRACTION, Action.STRUCTURE_OPENING):
            return None
        if action == Action.STRUCTURE_OPENING and chain not in (0, 1, 2):
            return None
        rt = self.model
        path = self.path_velocity
        reactions = self.config.reactions
        if action == Action.RETRACTION or reactions.opening_variant == "chain_joints":
            # compiled: the tick that decides a reaction stays within the period
            goal = self._goal
            fraction = reaction_goal(
                self.batch_model.packed.legs,
                rt.x,
                self.output.F_ext_hat,
                rt.J_x_qa,
                _NO_PATH if path is None else path,
                self._x_onset,
                GOAL_RETRACTION if action == Action.RETRACTION else GOAL_OPENING,
                chain,
                self._goal_settings,
                goal,
            )
            finite = math.isfinite(goal[0]) and math.isfinite(goal[1]) and math.isfinite(goal[2])
            return ReactionTarget(goal.copy(), fraction) if finite else None
        target = reaction_target(
            reaction_for(action, chain),
            self.batch_model,
            rt.x,
            self.output.F_ext_hat,
            self.config.reactions,
            rt.J_x_qa,
            path,
            self._x_onset,
        )
        if not np.isfinite(target.goal).all():
            return None
        return ReactionTarget(target.goal.copy(), float(target.fraction))


_NO_PATH = np.full(3, np.nan)  # no commanded motion to retrace
NO_IMU = np.full(3, np.nan)  # the IMU sample of a measurement without one (never written)


def goal_settings(reactions, packed: PackedParameters) -> np.ndarray:
    """The settings of :func:`~prcontact.control.kernels.reaction_goal`
    (:data:`~prcontact.control.kernels.GOAL_FIELDS`) from the stack's ``[reactions]``.

    Parameters
    ----------
    reactions : ReactionConfig
        The reactions' settings.
    packed : PackedParameters
        The robot's model.

    Returns
    -------
    numpy.ndarray
        One value per field.
    """
    low, high = np.radians(reactions.passive_limits_deg)
    values = {
        "retraction_distance": reactions.retraction_distance,
        "retraction_direction": RETRACTION_DIRECTIONS.index(reactions.retraction_direction),
        "retraction_onset_margin": (
            reactions.retraction_onset_margin if reactions.retraction_onset_level > 0 else np.nan
        ),
        "opening_passive_angle": reactions.opening_passive_angle,
        "opening_active_angle": reactions.opening_active_angle,
        "opening_keep_position": reactions.opening_keep == "position",
        "cos_passive_low": np.cos(low),
        "cos_passive_high": np.cos(high),
        "workspace_radius": reactions.workspace_radius,
        "orientation_limit": np.radians(reactions.orientation_limit_deg),
        "min_platform_measure": reactions.min_platform_measure,
        "min_leg_measure": reactions.min_leg_measure,
        "reach_checks": reactions.reach_checks,
        "path_min_speed": PATH_MIN_SPEED,
        "coupling_radius": packed.coupling_radius,
    }
    return np.array([float(values[name]) for name in GOAL_FIELDS])
