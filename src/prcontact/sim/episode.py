"""One run of a campaign turned into one contact event: samples, metadata, counterfactuals."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import pandas as pd

from prcontact.control.stack import RobotStack
from prcontact.data.schema import SAMPLES
from prcontact.monitor.monitor import ContactMonitor
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.branches import BranchSchedule, branch_logs, run_with_branches
from prcontact.sim.campaign import CampaignConfig, Run
from prcontact.sim.config import BenchConfig
from prcontact.sim.event_rows import (
    COUNTERFACTUAL_COLUMNS,
    counterfactual_rows,
    event_row,
    failed_event_row,
    recorded_window,
    sample_rows,
)
from prcontact.sim.recording import Recorder
from prcontact.sim.scenario import CONTACT_KINDS


@dataclass
class EventResult:
    """What one run gives the dataset.

    Attributes
    ----------
    samples : pandas.DataFrame
        The recorded ticks of the event (see :mod:`prcontact.data.schema`).
    event : dict
        One row of the events table.
    counterfactuals : pandas.DataFrame
        One row per decision instant and reaction.
    branch_logs : dict
        With ``run_event(..., logged_decision=i)``: the 1 kHz log of every branch of
        decision instant ``i`` from the tick after it, keyed by ``(reaction, variant)`` as
        in the counterfactual rows (``("none", "")`` is the run going on).
    """

    samples: pd.DataFrame
    event: dict
    counterfactuals: pd.DataFrame
    branch_logs: dict[tuple[str, str], pd.DataFrame] = field(default_factory=dict)


def run_event(
    run: Run,
    model_params: RobotParameters,
    plant_params: RobotParameters,
    bench: BenchConfig,
    campaign: CampaignConfig,
    logged_decision: int | None = None,
    monitor: Callable[[RobotStack], ContactMonitor] | None = None,
) -> EventResult:
    """Simulate a run, cut its event out of the log and run its counterfactuals.

    The robot keeps its motion after detection (no reaction; the stack's hard limit may
    still switch it to zero-g). At each decision instant after detection, the closed
    loop is forked once per reaction of :data:`~prcontact.control.reactions.REACTIONS`
    (the structure openings once per variant of ``counterfactuals.opening_variants``), the
    reaction commanded, and the branch run for ``counterfactuals.duration``.

    Parameters
    ----------
    run : Run
        The run.
    model_params, plant_params : RobotParameters
        The stack's model and the plant.
    bench : BenchConfig
        Bench configuration.
    campaign : CampaignConfig
        Recording and counterfactual settings.
    logged_decision : int, optional
        Also log every branch of this decision instant (0: at detection) in
        :attr:`EventResult.branch_logs`, for an animation; the outcomes stay the same.
    monitor : callable, optional
        ``monitor(stack) -> ContactMonitor``: the contact monitor decides live in the loop
        (a closed-loop test), and the event row gets its decision and what it did to the
        person. The branches (if the campaign has them) are each reaction alone from
        their instant; their ``none`` row is then the run as the monitor steered it.

    Returns
    -------
    EventResult
        Samples, event row and counterfactual rows.
    """
    scenario = run.scenario
    loop = ClosedLoop(scenario, model_params, plant_params, bench)
    if monitor is not None:
        loop.attach(monitor)
    dt = loop.stack.config.dt
    schedule = BranchSchedule.of(campaign, dt)
    recorder = Recorder(loop.n)
    kind = 1 + CONTACT_KINDS.index(scenario.contact.kind)
    log = (recorder, kind, scenario.contact.chain)
    forks = run_with_branches(loop, schedule, log, logged_decision)
    columns = recorder.columns(loop.k)
    window = recorded_window(columns, forks.detection, campaign.recording, dt)
    release_force = campaign.counterfactuals.release_force
    return EventResult(
        samples=sample_rows(run, columns, window),
        event=event_row(run, loop, columns, window, release_force),
        counterfactuals=counterfactual_rows(run, forks, columns, schedule, loop.iso_limit),
        branch_logs=branch_logs(forks, columns, schedule.branch_ticks),
    )


def failed_event(run: Run, reason: str, bench: BenchConfig) -> EventResult:
    """The record of a run that the watchdogs stopped: an event row without samples.

    Parameters
    ----------
    run : Run
        The run.
    reason : str
        The error message (it names the scenario and what went wrong).
    bench : BenchConfig
        The bench: the body part's ISO/TS 15066 limit of the contact type.

    Returns
    -------
    EventResult
        Empty samples and counterfactuals; the event row carries ``failure = reason``.
    """
    event = failed_event_row(run, reason, bench)
    samples = pd.DataFrame({c.name: pd.Series(dtype=float) for c in SAMPLES})
    return EventResult(samples, event, pd.DataFrame(columns=COUNTERFACTUAL_COLUMNS))


__all__ = ["EventResult", "failed_event", "run_event"]
