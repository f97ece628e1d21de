"""The closed loop: plant and robot-side stack, one measurement and one command per tick.

:func:`run_scenario` builds the plant (``plant`` parameter set, body part placed from the
planned motion) and the stack (``model`` parameter set), runs the loop and returns a
:class:`ScenarioLog` of the measurements, the stack's outputs and the ground truth.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

from prcontact.control.interface import IMU_AXES, Measurement, StackOutput
from prcontact.control.reactions import Action
from prcontact.control.stack import NO_IMU, RobotStack
from prcontact.data.outcome import RELEASE_FORCE, contact_outcome
from prcontact.data.schema import AXES, CHAINS, log_columns
from prcontact.io import write_with
from prcontact.monitor.monitor import ContactMonitor, Decision
from prcontact.monitor.replay import DecisionLog
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.config import BenchConfig
from prcontact.sim.kernels import DETECTED, NEEDS_PYTHON
from prcontact.sim.mjcf import HumanBody
from prcontact.sim.plant import Plant
from prcontact.sim.scenario import CONTACT_KINDS, ReactionSpec, Scenario, place_body_part


@dataclass
class ScenarioLog:
    """Everything recorded in one run, one row per 1 kHz tick.

    Attributes
    ----------
    scenario : Scenario
        What was run.
    human : HumanBody or None
        The placed body part.
    t_contact_planned : float
        Planned contact time (s), NaN without contact.
    columns : dict of str to numpy.ndarray
        The per-tick signals (see :func:`prcontact.data.schema.log_columns`).
    decisions : pandas.DataFrame or None
        A contact monitor's decisions per tick, if one ran the stack
        (:class:`prcontact.monitor.replay.DecisionLog`).
    """

    scenario: Scenario
    human: HumanBody | None
    t_contact_planned: float
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    decisions: pd.DataFrame | None = None

    def frame(self) -> pd.DataFrame:
        """The log as a table, one row per tick.

        Returns
        -------
        pandas.DataFrame
            Columns as in :func:`prcontact.data.schema.log_columns`.
        """
        return pd.DataFrame(self.columns)

    def write_parquet(self, path: str | Path) -> Path:
        """Write the log atomically as Parquet, with the scenario in the file metadata.

        Parameters
        ----------
        path : str or Path
            Output file.

        Returns
        -------
        Path
            The written file.
        """
        frame = self.frame()
        frame.attrs["scenario"] = repr(self.scenario)
        return write_with(path, lambda tmp: frame.to_parquet(tmp, index=False))


# the int columns, in the order of the recorder's int matrix (the kernels' LOG_ columns)
_INT_COLUMNS = {
    "contact_detected": bool,
    "hard_limit": bool,
    "mode": np.int8,
    "model_status": np.int8,
    "contact_points": np.int16,
    "contact_geom": np.int8,
    "contact_kind": np.int8,
    "contact_chain": np.int8,
}
# the truth of a touching contact, in the order of the recorder's contact matrix
_CONTACT_COLUMNS = (
    "contact_force",
    "contact_force_total",
    "contact_point_x",
    "contact_point_y",
    "iso_ratio",
)
# the float columns, in this order, are one row of the recorder's matrix
_VECTORS = (
    "qa",
    "qp",
    "tau_meas",
    "tau_cmd",
    "x_hat",
    "xd_hat",
    "x_d",
    "F_ext_hat",
    "x_true",
    "F_ext_true",
    "imu",
)
_SUFFIXES = {"qa": CHAINS, "qp": CHAINS, "tau_meas": CHAINS, "tau_cmd": CHAINS, "imu": IMU_AXES}


@njit(cache=True)
def _record_row(row, t, a, b, c, d, e, f, g, h, i, j, imu):
    row[0] = t
    k = 1
    for v in (a, b, c, d, e, f, g, h, i, j, imu):
        for n in range(3):
            row[k] = v[n]
            k += 1


class Recorder:
    """Preallocated per-tick matrices of a :class:`ScenarioLog`, filled in place (by
    :meth:`record`, or by the compiled ticks of :meth:`ClosedLoop.run`).

    Parameters
    ----------
    n : int
        Number of ticks.

    Attributes
    ----------
    floats : numpy.ndarray
        ``t`` and the vectors of the tick, (n, 34).
    contact : numpy.ndarray
        The contact truth while the body part touches, (n, 5), zeros otherwise.
    int_matrix : numpy.ndarray
        Flags, mode, status and contact labels, (n, 8) int64.
    """

    def __init__(self, n: int) -> None:
        names = list(log_columns())
        self.float_names = ["t"] + [f"{v}_{s}" for v in _VECTORS for s in _SUFFIXES.get(v, AXES)]
        expected = set(self.float_names) | set(_CONTACT_COLUMNS) | set(_INT_COLUMNS)
        if set(names) != expected:
            raise RuntimeError(f"the recorder misses log columns {set(names) ^ expected}")
        self.floats = np.zeros((n, len(self.float_names)))
        self.contact = np.zeros((n, len(_CONTACT_COLUMNS)))
        self.int_matrix = np.zeros((n, len(_INT_COLUMNS)), dtype=np.int64)
        self.int_matrix[:, list(_INT_COLUMNS).index("contact_geom")] = -1
        self.int_matrix[:, list(_INT_COLUMNS).index("contact_chain")] = -1
        self.names = names

    def record(
        self,
        k: int,
        m: Measurement,
        out: StackOutput,
        plant: Plant,
        limit: float,
        kind: int,
        chain: int,
    ) -> None:
        """Write tick ``k``: the measurement, the stack's output and the plant's truth.

        Parameters
        ----------
        k : int
            Tick.
        m : Measurement
            The tick's measurement.
        out : StackOutput
            The stack's output.
        plant : Plant
            The plant after the tick (its contact truth).
        limit : float
            ISO/TS 15066 limit of the body part (N), for ``iso_ratio``.
        kind : int
            1 collision, 2 clamping (logged while touching).
        chain : int
            Clamped chain (logged while touching), -1 otherwise.
        """
        _record_row(
            self.floats[k],
            m.t,
            m.qa,
            m.qp,
            m.tau_a,
            out.tau_a,
            out.x_hat,
            out.xd_hat,
            out.x_d,
            out.F_ext_hat,
            plant.x_true,
            plant.F_ext_true,
            NO_IMU if m.imu is None else m.imu,
        )
        ints = self.int_matrix[k]
        ints[:4] = out.contact, out.hard_limit, out.mode, out.model_status
        if plant.humans and plant.contact_points[0]:
            force = plant.contact_force[0]
            self.contact[k] = force, plant.contact_force_total[0], *plant.contact_point[0], 0.0
            self.contact[k, 4] = force / limit
            ints[4:] = plant.contact_points[0], plant.contact_geom[0], kind, chain

    def columns(self, n: int | None = None) -> dict[str, np.ndarray]:
        """The signals of the first ``n`` ticks (default all) by column name, in
        :func:`prcontact.data.schema.log_columns` order.

        Parameters
        ----------
        n : int, optional
            Ticks.

        Returns
        -------
        dict of str to numpy.ndarray
            Views of the float matrices, the int columns in their dtypes.
        """
        rows = slice(None) if n is None else slice(0, n)
        cols = {name: self.floats[rows, i] for i, name in enumerate(self.float_names)}
        cols.update({name: self.contact[rows, i] for i, name in enumerate(_CONTACT_COLUMNS)})
        for i, (name, kind) in enumerate(_INT_COLUMNS.items()):
            cols[name] = self.int_matrix[rows, i].astype(kind)
        return {name: cols[name] for name in self.names}


Policy = Callable[[int, StackOutput, RobotStack], None]


def react_on_detection(action: Action, chain: int = -1, delay: int = 0) -> Policy:
    """A policy that commands one fixed reaction ``delay`` ticks after the first detection.

    Parameters
    ----------
    action : Action
        The reaction.
    chain : int
        Chain of a structure opening (0-based).
    delay : int
        Ticks between the detection and the command (a classifier's decision time).

    Returns
    -------
    callable
        ``policy(k, output, stack)``, called after every step.
    """
    state = {"detected": None}

    def policy(k: int, out: StackOutput, stack: RobotStack) -> None:
        if state["detected"] is None and out.contact:
            state["detected"] = k
        if state["detected"] is not None and k == state["detected"] + delay:
            stack.command(action, chain)

    return policy


def policy_for(reaction: ReactionSpec, dt: float) -> Policy | None:
    """The policy of a fixed reaction spec (``None`` for ``Action.NONE``).

    Parameters
    ----------
    reaction : ReactionSpec
        The reaction.
    dt : float
        Sample time (s), to turn the delay into ticks.

    Returns
    -------
    callable or None
        See :func:`react_on_detection`.
    """
    if reaction.action == Action.NONE:
        return None
    return react_on_detection(reaction.action, reaction.chain, round(reaction.delay / dt))


def summarize(log: ScenarioLog) -> dict:
    """Headline figures of a run.

    Parameters
    ----------
    log : ScenarioLog
        The run.

    Returns
    -------
    dict
        First contact and detection times (s, NaN if none), detection -> release
        (``t_free_s``: the contact force below the default release level for the hold
        time, :mod:`prcontact.data.outcome`; NaN if not released before the run ends),
        peak contact-point force (N) and its ratio to the ISO/TS 15066 limit, the
        contact's duration (s), the peak true and estimated ``F_ext`` per axis, and the
        RMS observer error per axis over the contact from 0.1 s after its start.
    """
    c = log.columns
    t = c["t"]
    touching = np.flatnonzero(c["contact_points"] > 0)
    detected = np.flatnonzero(c["contact_detected"])
    true = np.column_stack([c[f"F_ext_true_{a}"] for a in AXES])
    est = np.column_stack([c[f"F_ext_hat_{a}"] for a in AXES])
    settled = touching[t[touching] >= t[touching[0]] + 0.1] if len(touching) else touching
    rms = (
        np.sqrt(np.mean((est[settled] - true[settled]) ** 2, axis=0))
        if len(settled)
        else (np.full(3, np.nan))
    )
    t_first = float(t[touching[0]]) if len(touching) else math.nan
    t_detection = float(t[detected[0]]) if len(detected) else math.nan
    # the one scorer of a force trace; no limit here (the ratio is the log's own column)
    outcome = contact_outcome(
        t, c["contact_force"], t_first, t_detection, math.nan, math.nan, RELEASE_FORCE
    )
    return {
        "scenario": log.scenario.name,
        "first_contact_s": t_first,
        "last_contact_s": float(t[touching[-1]]) if len(touching) else float("nan"),
        "detection_s": t_detection,
        "t_free_s": float(outcome.t_free),
        "peak_contact_force_N": float(c["contact_force"].max()),
        "peak_iso_ratio": float(c["iso_ratio"].max()),
        "peak_F_ext_true": np.abs(true).max(axis=0).tolist(),
        "peak_F_ext_hat": np.abs(est).max(axis=0).tolist(),
        "observer_error_rms_in_contact": rms.tolist(),
    }


@dataclass(frozen=True)
class FirstDecision:
    """The contact monitor's first decision in a closed loop (the one it latches).

    Attributes
    ----------
    t : float
        Its time stamp (s).
    action : Action
        The action.
    chain : int
        The chain (0-based) of a structure opening, else -1.
    reason : str
        Why (:class:`~prcontact.monitor.monitor.MonitorReason` name).
    evidence : float
        The policy's ``p(clamping)`` it rests on (NaN for a fault).
    """

    t: float
    action: Action
    chain: int
    reason: str
    evidence: float


def scenario_stack(
    scenario: Scenario, model_params: RobotParameters, bench: BenchConfig
) -> RobotStack:
    """The robot-side stack of a scenario: the bench's, with the scenario's stiffness,
    moving to its goal (what the closed loop runs, and a live monitor beside the bench).

    Parameters
    ----------
    scenario : Scenario
        Motion and stiffness.
    model_params : RobotParameters
        What the stack uses (the ``model`` set).
    bench : BenchConfig
        The stack's configuration.

    Returns
    -------
    RobotStack
        The stack, its motion planned.
    """
    stiffness = tuple(scenario.stiffness)
    stack_config = replace(
        bench.stack, impedance=replace(bench.stack.impedance, stiffness=stiffness)
    )
    stack = RobotStack(model_params, stack_config)
    stack.move_to(np.array(scenario.goal), scenario.motion_limits(stack_config.motion))
    return stack


class ClosedLoop:
    """Plant and stack of one scenario, stepped one tick at a time; forkable.

    Parameters
    ----------
    scenario : Scenario
        Motion, stiffness, contact.
    model_params : RobotParameters
        What the stack uses (the ``model`` set).
    plant_params : RobotParameters
        What the simulated robot is (the ``plant`` set).
    bench : BenchConfig
        Sensors, drives, contacts, the stack's configuration.

    Attributes
    ----------
    plant : Plant
        The simulated robot with the placed body part.
    stack : RobotStack
        The robot-side software.
    human : HumanBody or None
        The placed body part.
    t_contact_planned : float
        Planned contact time (s), NaN without contact.
    iso_limit : float
        The body part's ISO/TS 15066 limit for this contact (transient for a collision,
        quasi-static for a clamping), N; NaN without contact.
    k : int
        Ticks done.
    hard_limit_seen : bool
        Whether the stack's hard limit triggered on a tick so far (a branch resets it).
    first_decision : FirstDecision or None
        The attached monitor's first decision other than none.
    """

    def __init__(
        self,
        scenario: Scenario,
        model_params: RobotParameters,
        plant_params: RobotParameters,
        bench: BenchConfig,
    ) -> None:
        self.scenario = scenario
        self.human: HumanBody | None = None
        self.t_contact_planned = float("nan")
        self.iso_limit = float("nan")
        humans = []
        if scenario.contact is not None:
            self.human, self.t_contact_planned = place_body_part(
                scenario, RobotModel(plant_params), bench
            )
            humans = [self.human]
            spec = self.human.spec
            collision = scenario.contact.kind == "collision"
            self.iso_limit = spec.transient_limit if collision else spec.quasi_static_limit
        self.plant = Plant(plant_params, bench, humans, name=scenario.name, seed=scenario.seed)
        self.stack = scenario_stack(scenario, model_params, bench)
        self.plant.reset(np.array(scenario.start))
        self.n = round(scenario.duration / self.stack.config.dt)
        self.k = 0
        self.measurement: Measurement | None = None
        self.output: StackOutput | None = None
        self.monitor: ContactMonitor | None = None
        self.decision: Decision | None = None
        self.first_decision: FirstDecision | None = None
        self.hard_limit_seen = False

    def attach(self, monitor: Callable[[RobotStack], ContactMonitor]) -> ContactMonitor:
        """Put a contact monitor in the loop: from now on it steps the stack and decides.

        Parameters
        ----------
        monitor : callable
            ``monitor(stack) -> ContactMonitor``, given this loop's stack to drive.

        Returns
        -------
        ContactMonitor
            The attached monitor.
        """
        self.monitor = monitor(self.stack)
        return self.monitor

    def step(self) -> StackOutput:
        """One tick: measure, step the stack (through the monitor, if one is attached),
        drive the plant.

        Returns
        -------
        StackOutput
            The stack's output of this tick (its buffers).
        """
        self.measurement = self.plant.measure()
        if self.monitor is None:
            self.output = self.stack.step(self.measurement)
            tau = self.output.tau_a
        else:
            self.decision = d = self.monitor.step(self.measurement)
            self.output = self.stack.output
            tau = d.tau_a
            if self.first_decision is None and d.action != Action.NONE:
                self.first_decision = FirstDecision(
                    d.t, Action(d.action), d.chain, d.reason.name, d.evidence
                )
        self.plant.apply(tau)
        self.hard_limit_seen |= self.output.hard_limit
        self.k += 1
        return self.output

    def run(
        self,
        n: int,
        contact_force: np.ndarray | None = None,
        log: tuple[Recorder, int, int] | None = None,
        until_detected: bool = False,
    ) -> int:
        """``n`` ticks, as ``n`` calls of :meth:`step` run them (bit for bit), but each
        stretch of ticks that keeps the stack's mode in one compiled call. Without a
        ``log`` only the last tick's truth is kept (a what-if branch).

        Parameters
        ----------
        n : int
            Ticks.
        contact_force : numpy.ndarray, optional
            Gets the largest contact force of the body part after each tick (N), (n,).
        log : tuple, optional
            ``(recorder, contact kind, chain)``: tick :attr:`k` into the recorder's row
            ``k``, as :meth:`Recorder.record` with this loop's ISO limit writes it.
        until_detected : bool
            Stop after the first tick that detects a contact once the body part touched.

        Returns
        -------
        int
            Ticks done: ``n``, or fewer where ``until_detected`` stopped the run.

        Raises
        ------
        PlantError
            As :meth:`step`; :attr:`hard_limit_seen` includes the ticks before (the row
            of the tick that failed may be partly written: the run is void).
        ValueError
            If ``contact_force`` or the recorder has fewer rows than the ticks asked (the
            compiled ticks do not check their bounds).
        """
        forces = np.zeros(n) if contact_force is None else contact_force
        if len(forces) < n:
            raise ValueError(f"contact_force has {len(forces)} rows for {n} ticks")
        if log is not None and self.k + n > len(log[0].floats):
            raise ValueError(
                f"the recorder has {len(log[0].floats)} rows, too few for ticks {self.k} to "
                f"{self.k + n - 1}"
            )
        plant, stack = self.plant, self.stack
        stepwise = self.monitor is not None or plant.external_wrench.any()
        limit = 1.0 if math.isnan(self.iso_limit) else self.iso_limit
        k = 0
        while k < n:
            if not stepwise and stack.steady:
                rows = () if log is None else (log[0], self.k, log[1], log[2], limit)
                try:
                    done, why = plant.run_with(stack, n - k, forces[k:], rows, until_detected)
                finally:
                    self.hard_limit_seen |= plant.hard_limit_seen
                self.k += done
                k += done
                plant.raise_for(why)
                if why != NEEDS_PYTHON:
                    if done:  # the stack's flags and status of the last tick
                        self.measurement = plant.measurement()
                        self.output = stack.after_tick(self.measurement, True)
                    if why == DETECTED:
                        return k
                    continue
                # tick k is measured and ticked; the stack changes its mode in Python
                self.measurement = plant.measurement()
                self.output = stack.after_tick(self.measurement, False)
                plant.apply(self.output.tau_a)
                self.hard_limit_seen |= self.output.hard_limit
                self.k += 1
            else:
                self.step()
            if log is not None:
                log[0].record(self.k - 1, self.measurement, self.output, plant, limit, *log[1:])
            if plant.humans:
                forces[k] = plant.contact_force[0]
            k += 1
            if until_detected and plant.touched and self.output.contact:
                return k
        return k

    def fork(self) -> ClosedLoop:
        """An independent copy at this tick (plant and stack), for a what-if branch.

        Returns
        -------
        ClosedLoop
            The copy; the scenario and the placed body part are shared.
        """
        other = copy.copy(self)
        other.plant = self.plant.fork()
        other.stack = self.stack.fork()
        other.output = other.stack.output
        if self.monitor is not None:  # the copy drives the forked stack
            other.monitor = copy.deepcopy(self.monitor, {id(self.stack): other.stack})
            other.decision = other.monitor.decision
        return other


def run_scenario(
    scenario: Scenario,
    model_params: RobotParameters,
    plant_params: RobotParameters,
    bench: BenchConfig,
    policy: Policy | None = None,
    monitor: Callable[[RobotStack], ContactMonitor] | None = None,
) -> ScenarioLog:
    """Simulate one scenario in closed loop.

    Parameters
    ----------
    scenario : Scenario
        Motion, stiffness, contact.
    model_params : RobotParameters
        What the stack uses (the ``model`` set).
    plant_params : RobotParameters
        What the simulated robot is (the ``plant`` set).
    bench : BenchConfig
        Sensors, drives, contacts, the stack's configuration.
    policy : callable, optional
        ``policy(k, output, stack)`` after each step, to command reactions.
    monitor : callable, optional
        ``monitor(stack) -> ContactMonitor``: a contact monitor that steps the stack and
        chooses the reactions (its decisions go to the log's ``decisions``).

    Returns
    -------
    ScenarioLog
        Per-tick measurements, stack outputs and truth.

    Raises
    ------
    ScenarioError
        If the contact cannot be placed.
    PlantError
        If the simulation leaves its valid range (naming the scenario).
    """
    loop = ClosedLoop(scenario, model_params, plant_params, bench)
    kind = 0 if scenario.contact is None else 1 + CONTACT_KINDS.index(scenario.contact.kind)
    chain = -1 if scenario.contact is None else scenario.contact.chain
    limit = loop.iso_limit if scenario.contact is not None else 1.0
    rec = Recorder(loop.n)
    decisions = None
    if monitor is not None:
        loop.attach(monitor)
        decisions = DecisionLog(loop.n)
    if policy is None and decisions is None:
        loop.run(loop.n, log=(rec, kind, chain))
    for k in range(loop.k, loop.n):
        out = loop.step()
        if policy is not None:
            policy(k, out, loop.stack)
        if decisions is not None:
            decisions.record(loop.decision)
        rec.record(k, loop.measurement, out, loop.plant, limit, kind, chain)
    log = ScenarioLog(scenario, loop.human, loop.t_contact_planned, rec.columns())
    log.decisions = None if decisions is None else pd.DataFrame(decisions.columns())
    return log
