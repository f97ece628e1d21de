"""The 1 kHz contact monitor: one object, one measurement in, one decision out.

:class:`ContactMonitor` runs the whole robot-side chain on what a real robot measures:
input checks, the stack of :mod:`prcontact.control.stack` (velocity filter, forward
kinematics, momentum observer, detection, controller), the contact-type and chain
networks (the exported weights, evaluated by compiled kernels, never scikit-learn), and
the reaction choice of :class:`~prcontact.monitor.config.DecisionConfig`. It commands the
chosen reaction to its stack, whose torque command is part of the decision.

Fail-safe: ``step`` never raises. Any fault (non-finite or out-of-range input, a
repeated, backward or skipped time stamp, forward kinematics that does not converge, a
singular pose, passive encoders that disagree with the kinematics of the active ones, a
missing or incompatible model, a non-finite probability, an internal error) gives the
zero-g decision with its reason, with zero torque, latched until
:meth:`ContactMonitor.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np

from prcontact.control.config import StackConfig
from prcontact.control.interface import Measurement
from prcontact.control.reactions import Action
from prcontact.control.stack import NO_IMU, RobotStack
from prcontact.monitor.config import DEADLINE_TOLERANCE, MonitorConfig
from prcontact.monitor.kernels import (
    MONITOR_FIELDS,
    MONITOR_SIZE,
    TICK_ENCODERS,
    TICK_NON_FINITE,
    TICK_NON_FINITE_OUTPUT,
    TICK_NON_FINITE_PROBABILITY,
    TICK_NOT_ADVANCING,
    TICK_OK,
    TICK_OUT_OF_RANGE,
    TICK_STACK,
    PackedEnsemble,
    PackedNetwork,
    coupling_geometry,
    monitor_after_stack,
    monitor_tick,
)
from prcontact.monitor.networks import (
    INPUT_FEATURES,
    RATES,
    TICK_STATE,
    TIME_COURSE_WINDOW,
    ExportedModel,
    load_model,
)
from prcontact.monitor.policy import ThresholdPolicy
from prcontact.robot.buffers import bind, copy_with_views
from prcontact.robot.parameters import BPX, BPY, RobotParameters, pack
from prcontact.robot.realtime import ModelStatus


class MonitorReason(IntEnum):
    """Why the monitor decided what it did; 10 and above are faults (latched)."""

    NOMINAL = 0  # no contact
    CLASSIFYING = 1  # a contact is detected; waiting for enough evidence
    DECIDED = 2  # the reaction was chosen by the classifiers
    DEADLINE = 3  # no confident class within the deadline: the fallback
    HARD_LIMIT = 4  # F_ext_hat above the stack's hard limit stopped the task in zero-g;
    # the monitor still decides the reaction
    NO_FORCE_DIRECTION = 5  # no force direction, or no part of the motion within reach: zero-g
    NON_FINITE = 10
    OUT_OF_RANGE = 11
    TIMING = 12
    FK_NOT_CONVERGED = 13
    SINGULAR_POSE = 14
    ENCODERS_DISAGREE = 15  # passive encoders off the forward kinematics of the active ones
    MODEL_UNAVAILABLE = 16
    CLASSIFIER_FAILURE = 17
    INTERNAL_ERROR = 18
    NO_IMU = 19  # the observer needs the platform IMU's sample, and it is missing or NaN


FAULTS = frozenset(r for r in MonitorReason if r >= 10)

_MODEL_FAULTS = {
    ModelStatus.NON_FINITE_INPUT: MonitorReason.NON_FINITE,
    ModelStatus.UNREACHABLE: MonitorReason.FK_NOT_CONVERGED,
    ModelStatus.FK_NOT_CONVERGED: MonitorReason.FK_NOT_CONVERGED,
    ModelStatus.FK_WORKING_MODE: MonitorReason.FK_NOT_CONVERGED,
    ModelStatus.LEG_SINGULAR: MonitorReason.SINGULAR_POSE,
    ModelStatus.PLATFORM_SINGULAR: MonitorReason.SINGULAR_POSE,
    ModelStatus.NO_IMU: MonitorReason.NO_IMU,
}


@dataclass
class Decision:
    """What the monitor returns each tick. The arrays are the monitor's own buffers,
    overwritten by the next step: copy what must be kept.

    Attributes
    ----------
    t : float
        Time stamp of the measurement (s).
    action : Action
        ``NONE``, ``RETRACTION``, ``STRUCTURE_OPENING`` or ``ZERO_G``.
    reason : MonitorReason
        Why.
    chain : int
        The chain (0-based) of a structure opening, else -1.
    contact : bool
        ``F_ext_hat`` above the detection thresholds this tick.
    contact_type : int
        The class the decision rests on: 0 collision, 1 clamping (by the evidence, or the
        tick's probability), -1 before any classification.
    p_clamping : float
        ``p(clamping)`` of this tick (NaN where nothing was classified).
    evidence : float
        The policy's score (``score_``), what its class rests on: ``p(clamping)`` from the
        evidence since detection (or the tick's, for a policy without evidence); NaN
        before a classification.
    p_chain : numpy.ndarray
        Probabilities of chains 1-3 (NaN where nothing was classified), (3,).
    waited : float
        Time since the detection (s), NaN before one.
    F_ext_hat, x_hat : numpy.ndarray
        The observer's wrench and the pose of the forward kinematics, (3,).
    setpoint : numpy.ndarray
        Goal pose of the chosen reaction (NaN without one), (3,).
    tau_a : numpy.ndarray
        Motor torque command (N m): the stack's, zero after a fault, (3,).
    detail : str
        A fault's description ('' otherwise).
    """

    t: float = math.nan
    action: Action = Action.NONE
    reason: MonitorReason = MonitorReason.NOMINAL
    chain: int = -1
    contact: bool = False
    contact_type: int = -1
    p_clamping: float = math.nan
    evidence: float = math.nan
    p_chain: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    waited: float = math.nan
    F_ext_hat: np.ndarray = field(default_factory=lambda: np.zeros(3))
    x_hat: np.ndarray = field(default_factory=lambda: np.zeros(3))
    setpoint: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    tau_a: np.ndarray = field(default_factory=lambda: np.zeros(3))
    detail: str = ""


def _check_models(contact: list[ExportedModel], chain: ExportedModel | None) -> str:
    """'' if the models fit the monitor, else what is wrong."""
    if not contact or chain is None:
        return "no model given"
    for model in contact:
        if model.kind != "contact_type":
            return f"the contact-type model has kind {model.kind!r}; expected contact_type"
        if list(model.classes) != [0, 1]:
            return f"the contact-type model has classes {list(model.classes)}; expected [0, 1]"
    if any(model.features != contact[0].features for model in contact):
        return "the contact-type models of an ensemble need the same inputs"
    for model in (contact[0], chain):
        unknown = [f for f in model.features if f not in INPUT_FEATURES]
        if unknown:
            return f"the {model.kind} model has inputs {unknown} the monitor does not compute"
    if chain.kind != "chain":
        return f"the chain model has kind {chain.kind!r}; expected chain"
    if not set(int(c) for c in chain.classes) <= {0, 1, 2} or len(chain.classes) < 2:
        return f"the chain model has classes {list(chain.classes)}; expected some of 0, 1, 2"
    return ""


def _input_index(model: ExportedModel) -> np.ndarray:
    """Where a network's inputs are in the monitor's feature vector."""
    return np.array([INPUT_FEATURES.index(f) for f in model.features], dtype=np.int64)


class ContactMonitor:
    """The robot-side stack, the classifiers and the reaction choice, stepped per tick.

    Parameters
    ----------
    params : RobotParameters
        The model the robot uses (the ``model`` set).
    stack_config : StackConfig
        Controller, observer, detection and reaction settings.
    contact_models : ExportedModel or list of ExportedModel or None
        Loaded contact-type model files (:func:`prcontact.monitor.networks.load_model`);
        with several, their mean probability (a deep ensemble).
    chain_model : ExportedModel or None
        The loaded chain model. A missing or incompatible model does not raise: every
        step then decides zero-g with reason ``MODEL_UNAVAILABLE`` (see
        :attr:`unavailable`).
    config : MonitorConfig
        Decision policy and input checks.
    stack : RobotStack, optional
        An existing stack to drive (the simulated bench passes its own); by default one
        is made from ``params`` and ``stack_config``.
    outcome_model : ExportedModel, optional
        The loaded outcome model, for ``decision.kind = 'outcome'``; missing or unfit,
        every step decides zero-g with reason ``MODEL_UNAVAILABLE``.
    """

    def __init__(
        self,
        params: RobotParameters,
        stack_config: StackConfig,
        contact_models: ExportedModel | list[ExportedModel] | None,
        chain_model: ExportedModel | None,
        config: MonitorConfig | None = None,
        stack: RobotStack | None = None,
        outcome_model: ExportedModel | None = None,
    ) -> None:
        self.config = config or MonitorConfig()
        self.stack = stack or RobotStack(params, stack_config)
        self.dt = self.stack.config.dt
        if isinstance(contact_models, ExportedModel):
            contact_models = [contact_models]
        contact_models = [m for m in (contact_models or []) if m is not None]
        self.unavailable = _check_models(contact_models, chain_model)
        try:
            self._policy = self.config.decision.policy(outcome_model)
        except ValueError as e:  # an outcome model missing or unfit: falls back at every step
            self.unavailable = "; ".join(filter(None, [self.unavailable, str(e)]))
            self._policy = ThresholdPolicy(0.0, 1.0)  # never streamed while unavailable
        # the tick's state a policy may use (TICK_STATE): time since detection, F_ext_hat, pose
        self._state = np.zeros(len(TICK_STATE))
        checks = self.config.checks
        self._buffer = np.zeros(MONITOR_SIZE)
        bind(self, self._buffer, MONITOR_FIELDS)
        self._ranges[:] = np.radians([*checks.active_range_deg, *checks.passive_range_deg])
        self._limits[:] = (
            checks.torque_limit,
            checks.max_tick_gap * self.dt,
            math.radians(checks.encoder_tolerance_deg),
            checks.coupling_tolerance,
            self.config.decision.deadline + DEADLINE_TOLERANCE,
        )
        self._coupling[:] = pack(params).legs[:, [BPX, BPY]]
        self._legs[:], self._sides[:] = coupling_geometry(params)
        self.time_course = False
        if not self.unavailable:
            self._contact = PackedEnsemble(contact_models)
            self._chain = PackedNetwork(chain_model)
            self._chain_classes = self._chain.classes.astype(np.int64)
            self._work = np.zeros((3, max(self._contact.width, self._chain.width)))
            # the networks' arguments of the compiled tick
            self._networks = (
                self._contact.params,
                self._contact.layouts,
                self._chain.params,
                self._chain.layouts[0],
                self._chain_classes,
                self._work,
                _input_index(contact_models[0]),
                _input_index(chain_model),
            )
            inputs = {*contact_models[0].features, *chain_model.features}
            self.time_course = any(rate in inputs for rate in RATES)
        lag = max(round(TIME_COURSE_WINDOW / self.dt), 1)
        self._ring = np.zeros((lag + 1, 7))
        # the compiled tick writes the decision's arrays
        self.decision = Decision(
            p_chain=self._p_chain, F_ext_hat=self._F_ext_hat, x_hat=self._x_hat, tau_a=self._tau_a
        )
        self._clear()  # not the stack: a given stack may hold a command already

    def __deepcopy__(self, memo: dict) -> ContactMonitor:
        return copy_with_views(self, memo, {"_buffer": MONITOR_FIELDS})

    @classmethod
    def from_files(
        cls,
        params: RobotParameters,
        stack_config: StackConfig,
        models: str | Path,
        config: MonitorConfig | None = None,
        stack: RobotStack | None = None,
    ) -> ContactMonitor:
        """A monitor with the model files of a directory (``prcontact train --out``).

        A missing or damaged file is not an exception: the monitor is built and falls
        back at every step, naming the problem in :attr:`unavailable` and in each
        decision's ``detail``.

        Parameters
        ----------
        params : RobotParameters
            The robot's model.
        stack_config : StackConfig
            The stack's settings.
        models : str or Path
            Directory with the files named by ``config`` (``contact_models``,
            ``chain_model``).
        config : MonitorConfig, optional
            Decision policy and checks.
        stack : RobotStack, optional
            An existing stack to drive.

        Returns
        -------
        ContactMonitor
            The monitor.
        """
        config = config or MonitorConfig()
        loaded, problems = {}, []
        for name in config.model_files():
            try:
                loaded[name] = load_model(Path(models) / name)
            except Exception as e:  # any unreadable file: the monitor falls back, naming it
                problems.append(str(e) or type(e).__name__)
        monitor = cls(
            params,
            stack_config,
            [loaded.get(name) for name in config.contact_models],
            loaded.get(config.chain_model),
            config,
            stack,
            loaded.get(config.outcome_model),
        )
        if problems:
            monitor.unavailable = "; ".join(problems)
        return monitor

    def reset(self) -> None:
        """Clear every latch and all state: filters, observer, evidence, faults."""
        self.stack.reset()
        self._clear()

    def _clear(self) -> None:
        self._k = 0
        self._clock[:] = math.nan  # the last tick's time, the detection's
        self._p_chain[:] = math.nan
        self._policy.reset()
        self._fault: MonitorReason | None = None
        self._detail = ""
        self._latched: Action | None = None
        self._latched_reason = MonitorReason.NOMINAL
        self._latched_chain = -1
        d = self.decision
        d.action, d.reason, d.chain, d.detail = Action.NONE, MonitorReason.NOMINAL, -1, ""
        d.contact_type, d.evidence = -1, math.nan
        d.setpoint[:] = np.nan

    @property
    def fault(self) -> MonitorReason | None:
        """The latched fault, or None."""
        return self._fault

    def step(self, m: Measurement) -> Decision:
        """Process one tick; never raises.

        Parameters
        ----------
        m : Measurement
            Time stamp, active and passive encoder angles, motor torques.

        Returns
        -------
        Decision
            The monitor's buffer (overwritten by the next step).
        """
        try:
            return self._step(m)
        except Exception as e:  # fail safe: whatever went wrong, zero-g with a reason
            return self._enter_fault(MonitorReason.INTERNAL_ERROR, f"{type(e).__name__}: {e}")

    def fail(self, reason: MonitorReason, detail: str) -> Decision:
        """Latch a fault found outside the tick (a live watchdog: a measurement that came
        late, out of order or malformed): the zero-g decision with its reason, as a bad
        tick gives.

        Parameters
        ----------
        reason : MonitorReason
            One of :data:`FAULTS`.
        detail : str
            What went wrong.

        Returns
        -------
        Decision
            The monitor's buffer.
        """
        return self._enter_fault(reason, detail)

    # --- the tick ------------------------------------------------------------------------

    def _step(self, m: Measurement) -> Decision:
        d = self.decision
        if self._fault is not None:
            d.tau_a[:] = 0.0
            return d
        if self.unavailable:
            return self._enter_fault(MonitorReason.MODEL_UNAVAILABLE, self.unavailable)
        try:  # float64 and contiguous, as the compiled kernels expect (no copy if they are)
            t = float(m.t)
            qa = np.ascontiguousarray(m.qa, dtype=np.float64)
            qp = np.ascontiguousarray(m.qp, dtype=np.float64)
            tau = np.ascontiguousarray(m.tau_a, dtype=np.float64)
            imu = NO_IMU if m.imu is None else np.ascontiguousarray(m.imu, dtype=np.float64)
        except (TypeError, ValueError) as e:
            return self._enter_fault(
                MonitorReason.NON_FINITE, f"a measurement is not numeric: {e}"
            )
        d.t = t
        if qa.shape != (3,) or qp.shape != (3,) or tau.shape != (3,) or imu.shape != (3,):
            return self._enter_fault(
                MonitorReason.OUT_OF_RANGE,
                f"a measurement needs 3 values each of qa, qp, tau_a (and imu, if given); got "
                f"shapes {qa.shape}, {qp.shape}, {tau.shape}, {imu.shape}",
            )
        given = m.imu
        if t is not m.t or qa is not m.qa or qp is not m.qp or tau is not m.tau_a:
            m = Measurement(t, qa, qp, tau, None if given is None else imu)
        elif given is not None and imu is not given:
            m = Measurement(t, qa, qp, tau, imu)
        stack = self.stack
        data = stack.data
        found = monitor_tick(
            t,
            qa,
            qp,
            tau,
            imu,
            data.legs,
            data.platform,
            data.model_settings,
            data.model,
            data.info,
            data.state,
            data.settings,
            data.first,
            int(stack.output.mode),  # numba takes an IntEnum member slowly
            data.pending is not None,
            data.flags,
            self._buffer,
            self._ring,
            self._k,
            self.time_course,
            self._latched is None,
            *self._networks,
        )
        if TICK_OK < found < TICK_STACK:  # the input checks
            return self._input_fault(found, t, qa, qp, tau)
        out = stack.after_tick(m, found != TICK_STACK)
        if found == TICK_STACK:
            if out.model_status != ModelStatus.OK:
                status = ModelStatus(out.model_status)
                return self._enter_fault(_MODEL_FAULTS[status], f"model: {status.name}")
            found = monitor_after_stack(
                t,
                qa,
                qp,
                data.model,
                data.state,
                data.flags,
                self._buffer,
                self._ring,
                self._k,
                self.time_course,
                self._latched is None,
                *self._networks,
            )
        if found != TICK_OK:
            return self._output_fault(found)
        d.contact = out.contact
        self._k += 1
        d.p_clamping = math.nan
        d.waited = t - self._clock[1]
        if self._latched is not None:
            d.p_chain[:] = np.nan  # decided before this tick: it did not classify
            return self._latched_decision()
        if math.isnan(d.waited):  # no detection yet
            d.action, d.reason, d.chain, d.evidence = (
                Action.NONE,
                MonitorReason.NOMINAL,
                -1,
                math.nan,
            )
            return d
        if d.waited > self.config.decision.deadline + DEADLINE_TOLERANCE:
            self._fall_back()
            return self._latched_decision()
        if out.contact:
            d.p_clamping = float(self._found[0])  # classified in the compiled tick
            self._choose()
        if (
            self._latched is None
            and d.waited >= self.config.decision.deadline - DEADLINE_TOLERANCE
        ):
            self._fall_back()  # undecided at the deadline's own tick (as scored offline)
        if self._latched is not None:
            return self._latched_decision()
        d.action, d.chain = Action.NONE, -1
        stopped = self.stack.stopped_at_hard_limit
        d.reason = MonitorReason.HARD_LIMIT if stopped else MonitorReason.CLASSIFYING
        return d

    def _input_fault(self, found: int, t: float, qa, qp, tau) -> Decision:
        checks = self.config.checks
        if found in (TICK_NON_FINITE, TICK_OUT_OF_RANGE):
            reason = (
                MonitorReason.NON_FINITE
                if found == TICK_NON_FINITE
                else MonitorReason.OUT_OF_RANGE
            )
            return self._enter_fault(reason, _describe(t, qa, qp, tau, checks, reason))
        t_prev = self._clock[0]
        if found == TICK_NOT_ADVANCING:
            detail = f"time stamp {t} s does not advance on {t_prev} s"
        else:
            gap = t - t_prev
            detail = (
                f"time stamp jumped by {gap * 1e3:.3f} ms ({gap / self.dt - 1:.0f} ticks "
                f"missing; at most {checks.max_tick_gap} sample times allowed)"
            )
        return self._enter_fault(MonitorReason.TIMING, detail)

    def _output_fault(self, found: int) -> Decision:
        checks = self.config.checks
        if found == TICK_NON_FINITE_PROBABILITY:
            return self._enter_fault(
                MonitorReason.CLASSIFIER_FAILURE,
                f"non-finite probability: p(clamping) = {self._found[0]}, p(chain) = "
                f"{self._p_chain}",
            )
        if found == TICK_NON_FINITE_OUTPUT:
            return self._enter_fault(
                MonitorReason.NON_FINITE, "the observer or the controller gave a non-finite value"
            )
        if found == TICK_ENCODERS:
            return self._enter_fault(
                MonitorReason.ENCODERS_DISAGREE,
                f"passive encoders {math.degrees(self._found[1]):.2f} deg off the forward "
                f"kinematics of the active ones (allowed {checks.encoder_tolerance_deg} deg)",
            )
        return self._enter_fault(  # TICK_COUPLING
            MonitorReason.ENCODERS_DISAGREE,
            f"the legs' encoders place the coupling points {self._found[2] * 1e3:.2f} mm off "
            f"the rigid platform (allowed {checks.coupling_tolerance * 1e3:.1f} mm): an "
            "encoder slipped",
        )

    def _choose(self) -> None:
        """Stream the tick through the policy; command its reaction to the stack."""
        d = self.decision
        state = self._state
        state[0] = d.waited
        state[1:4] = d.F_ext_hat
        state[4:7] = d.x_hat
        action, chain = self._policy.update(d.p_clamping, d.p_chain, state)
        d.evidence = self._policy.score_
        d.contact_type = int(d.evidence > 0.5)
        if action == Action.NONE:
            return
        if action == Action.ZERO_G:  # a policy's own choice (the protocol allows it)
            self.stack.command(Action.ZERO_G)
            self._latch(Action.ZERO_G, MonitorReason.DECIDED, -1)
            return
        if not self._react(action, chain, MonitorReason.DECIDED):
            self.stack.command(Action.ZERO_G)
            self._latch(Action.ZERO_G, MonitorReason.NO_FORCE_DIRECTION, -1)

    def _fall_back(self) -> None:
        """No confident class by the deadline: the configured fallback, else zero-g."""
        fallback = self.config.decision.fallback
        if fallback == "retraction" and self._react(Action.RETRACTION, -1, MonitorReason.DEADLINE):
            return
        self.stack.command(Action.ZERO_G)
        self._latch(Action.ZERO_G, MonitorReason.DEADLINE, -1)

    def _react(self, action: Action, chain: int, reason: MonitorReason) -> bool:
        """Command a reaction that moves the robot, to its goal from this tick; False
        (nothing commanded) where it has no direction or no part of it is in reach."""
        goal = self.stack.reaction_goal(action, chain)
        if goal is None or goal.fraction <= 0.0:
            return False
        self.decision.setpoint[:] = goal.goal
        self.stack.command(action, chain, goal)  # the stack moves to this very set-point
        self._latch(action, reason, chain)
        return True

    # --- latches -------------------------------------------------------------------------

    def _latch(self, action: Action, reason: MonitorReason, chain: int) -> None:
        if self._latched is None:
            self._latched, self._latched_reason, self._latched_chain = action, reason, chain

    def _latched_decision(self) -> Decision:
        d = self.decision
        d.action, d.reason, d.chain = self._latched, self._latched_reason, self._latched_chain
        return d

    def _enter_fault(self, reason: MonitorReason, detail: str) -> Decision:
        d = self.decision
        if self._fault is None:
            self._fault, self._detail = reason, detail
        d.action, d.reason, d.chain, d.detail = Action.ZERO_G, self._fault, -1, self._detail
        d.setpoint[:] = np.nan
        d.tau_a[:] = 0.0  # the measurements cannot be trusted: no torque at all
        return d


def _describe(t, qa, qp, tau, checks, reason: MonitorReason) -> str:
    values = {"t": t, "qa": qa, "qp": qp, "tau_a": tau}
    if reason == MonitorReason.NON_FINITE:
        bad = [k for k, v in values.items() if not np.isfinite(v).all()]
        return f"non-finite measurement in {', '.join(bad)}"
    return (
        f"measurement out of range: qa = {np.degrees(qa).round(3).tolist()} deg "
        f"(allowed {list(checks.active_range_deg)}), qp = {np.degrees(qp).round(3).tolist()} "
        f"deg (allowed {list(checks.passive_range_deg)}), tau_a = "
        f"{tau.round(3).tolist()} N m (allowed |tau| <= {checks.torque_limit})"
    )
