"""The closed loop: plant and robot-side stack, one measurement and one command per tick.

:func:`run_scenario` builds the plant (``plant`` parameter set, body part placed from the
planned motion) and the stack (``model`` parameter set), runs the loop and returns a
:class:`~prcontact.sim.recording.ScenarioLog` of the measurements, the stack's outputs and
the ground truth. A policy (:func:`react_on_detection`) or a contact monitor
(:meth:`ClosedLoop.attach`) commands the reactions.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from prcontact.control.interface import Measurement, StackOutput
from prcontact.control.reactions import Action
from prcontact.control.stack import RobotStack
from prcontact.monitor.monitor import ContactMonitor, Decision
from prcontact.monitor.replay import DecisionLog
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.config import BenchConfig
from prcontact.sim.kernels import DETECTED, NEEDS_PYTHON
from prcontact.sim.mjcf import HumanBody
from prcontact.sim.plant import Plant
from prcontact.sim.recording import Recorder, ScenarioLog
from prcontact.sim.scenario import CONTACT_KINDS, ReactionSpec, Scenario, place_body_part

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
