"""The dataset's rows of one run (:mod:`prcontact.data.schema`): the recorded window of
its log as samples, its event row, its counterfactual rows."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from prcontact.control.reactions import reaction_for
from prcontact.data.outcome import contact_outcome
from prcontact.data.schema import COUNTERFACTUALS, EVENTS
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.branches import BranchOutcome, BranchSchedule, Forks
from prcontact.sim.campaign import Recording, Run
from prcontact.sim.config import BenchConfig

COUNTERFACTUAL_COLUMNS = [c.name for c in COUNTERFACTUALS]


@dataclass(frozen=True)
class RecordedWindow:
    """The ticks of a run that its samples keep, and the ticks that mark its contact.

    Attributes
    ----------
    start, end : int
        The samples are the ticks from ``start`` to before ``end`` (none if the body part
        never touched).
    first_contact, last_contact : int
        The first and the last tick with a contact point, -1 if none has one.
    detection : int
        The tick that detected the contact, -1 if none did.
    """

    start: int
    end: int
    first_contact: int
    last_contact: int
    detection: int


def recorded_window(
    columns: dict[str, np.ndarray], detection: int, recording: Recording, dt: float
) -> RecordedWindow:
    """Cut the event out of a run's log: from ``pre_contact`` before the first contact to
    ``after_release`` after the last, within the recording window after detection.

    Parameters
    ----------
    columns : dict
        The run's log (:meth:`~prcontact.sim.recording.Recorder.columns`), each tick run.
    detection : int
        The detecting tick, -1 if none.
    recording : Recording
        What a run records.
    dt : float
        The tick (s).

    Returns
    -------
    RecordedWindow
        The window and its contact.
    """
    touching = np.flatnonzero(columns["contact_points"] > 0)
    if not len(touching):
        return RecordedWindow(0, 0, -1, -1, detection)
    first, last = int(touching[0]), int(touching[-1])
    start = max(0, first - round(recording.pre_contact / dt))
    end = min(len(columns["t"]), last + round(recording.after_release / dt) + 1)
    if detection >= 0:
        end = min(end, detection + round(recording.window / dt) + 1)
    return RecordedWindow(start, end, first, last, detection)


def _time_at(t: np.ndarray, tick: int) -> float:
    """The time of a tick, NaN for none (-1)."""
    return t[tick] if tick >= 0 else np.nan


def sample_rows(run: Run, columns: dict[str, np.ndarray], window: RecordedWindow) -> pd.DataFrame:
    """The samples table of one run: its window of the log, with the event's labels.

    Parameters
    ----------
    run : Run
        The run.
    columns : dict
        Its log.
    window : RecordedWindow
        Its recorded window.

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`~prcontact.data.schema.SAMPLES`.
    """
    contact = run.scenario.contact
    kept = slice(window.start, window.end)
    samples = pd.DataFrame({name: values[kept] for name, values in columns.items()})
    samples.insert(0, "event_id", np.int32(run.event_id))
    samples["t_since_detection"] = samples["t"] - _time_at(columns["t"], window.detection)
    samples["after_detection"] = samples["t_since_detection"].to_numpy() >= 0.0
    # event labels on every sample (for grouping and training without a join)
    samples["configuration"] = run.configuration
    samples["case"] = run.case
    samples["contact_type"] = contact.kind
    samples["chain"] = np.int8(contact.chain)
    samples["target"] = contact.target
    samples["body_part"] = contact.body_part
    return samples


def run_labels(run: Run) -> dict:
    """The event row's columns that the run sets before it is simulated: which run, its
    contact, its motion and stiffness.

    Parameters
    ----------
    run : Run
        The run.

    Returns
    -------
    dict
        Column name to value.
    """
    scenario, contact = run.scenario, run.scenario.contact
    direction = np.subtract(scenario.goal, scenario.start)
    return {
        "event_id": run.event_id,
        "scenario": scenario.name,
        "configuration": run.configuration,
        "case": run.case,
        "repetition": run.repetition,
        "seed": scenario.seed,
        "contact_type": contact.kind,
        "chain": contact.chain,
        "target": contact.target,
        "body_part": contact.body_part,
        "speed": scenario.speed,
        "stiffness": scenario.stiffness[0],
        "direction_x": float(direction[0]),
        "direction_y": float(direction[1]),
    }


def event_row(
    run: Run,
    loop: ClosedLoop,
    columns: dict[str, np.ndarray],
    window: RecordedWindow,
    release_force: float,
) -> dict:
    """The events table's row of a simulated run.

    Parameters
    ----------
    run : Run
        The run.
    loop : ClosedLoop
        Its loop, run: the planned contact, the ISO/TS 15066 limit, a monitor's decision.
    columns : dict
        Its log.
    window : RecordedWindow
        Its recorded window.
    release_force : float
        Below this force the contact counts as ended (N).

    Returns
    -------
    dict
        The columns of :data:`~prcontact.data.schema.EVENTS`.
    """
    contact = run.scenario.contact
    t, force = columns["t"], columns["contact_force"]
    t_first = _time_at(t, window.first_contact)
    t_detection = _time_at(t, window.detection)
    kept = slice(window.start, window.end)
    in_contact = columns["contact_points"][kept] > 0
    return {
        **run_labels(run),
        "contact_point_s": contact.s if contact.kind == "collision" else np.nan,
        "t_contact_planned": loop.t_contact_planned,
        "t_first_contact": t_first,
        "t_detection": t_detection,
        "detected": window.detection >= 0,
        "detection_delay": t_detection - t_first,
        "t_contact_end": _time_at(t, window.last_contact),
        "peak_contact_force": float(force.max()),
        "iso_limit": loop.iso_limit,
        "peak_iso_ratio": float(force.max() / loop.iso_limit),
        "hard_limit_reached": bool(columns["hard_limit"].any()),
        "n_samples": int(window.end - window.start),
        "n_detected_samples": int(
            np.count_nonzero(columns["contact_detected"][kept] & in_contact)
        ),
        **_decision_and_outcome(loop, columns, t_first, t_detection, release_force),
        "failure": "",
    }


def _decision_and_outcome(
    loop: ClosedLoop, columns: dict, t_first: float, t_detection: float, release_force: float
) -> dict:
    """The event row's decision (a monitor's, empty without one) and the person's outcome
    over the whole run (:func:`prcontact.data.outcome.contact_outcome`)."""
    first = loop.first_decision
    t_decision = math.nan if first is None else first.t
    outcome = contact_outcome(
        columns["t"],
        columns["contact_force"],
        t_first,
        t_detection,
        t_decision,
        loop.iso_limit,
        release_force,
    )
    return {
        "decision": "" if first is None else reaction_for(first.action, first.chain).name,
        "decision_reason": "" if first is None else first.reason,
        "decision_evidence": math.nan if first is None else first.evidence,
        "t_decision": t_decision,
        "t_release": t_first + outcome.t_total,
        "t_wait": outcome.t_wait,
        "t_free": outcome.t_free,
        "t_total": outcome.t_total,
        "peak_force_after_detection": outcome.peak_after_detection,
        "peak_iso_ratio_after_detection": outcome.peak_iso_ratio,
        "impulse_after_detection": outcome.impulse,
        "recontact": outcome.recontact,
    }


def failed_event_row(run: Run, reason: str, bench: BenchConfig) -> dict:
    """The events table's row of a run that the watchdogs stopped: its labels, no samples.

    Parameters
    ----------
    run : Run
        The run.
    reason : str
        Why it stopped.
    bench : BenchConfig
        The bench: the body part's ISO/TS 15066 limit of the contact type.

    Returns
    -------
    dict
        The columns of :data:`~prcontact.data.schema.EVENTS`, NaN where nothing was
        measured; ``failure = reason``.
    """
    contact = run.scenario.contact
    part = bench.body_parts.get(contact.body_part)
    limit = part.transient_limit if contact.kind == "collision" else part.quasi_static_limit
    event = {c.name: np.nan for c in EVENTS if c.kind == "float"}
    event.update(run_labels(run))
    event.update(
        {
            "t_contact_planned": np.nan,
            "detected": False,
            "peak_contact_force": 0.0,
            "iso_limit": limit,
            "peak_iso_ratio": 0.0,
            "hard_limit_reached": False,
            "n_samples": 0,
            "n_detected_samples": 0,
            "decision": "",
            "decision_reason": "",
            "recontact": False,
            "failure": reason,
        }
    )
    return event


def counterfactual_rows(
    run: Run,
    forks: Forks,
    columns: dict[str, np.ndarray],
    schedule: BranchSchedule,
    iso_limit: float,
) -> pd.DataFrame:
    """The counterfactuals table of one run: per decision instant, the run going on
    (``none``, from its own log) and each branch.

    Parameters
    ----------
    run : Run
        The run.
    forks : Forks
        Its branches.
    columns : dict
        Its log.
    schedule : BranchSchedule
        The branches' settings.
    iso_limit : float
        The body part's ISO/TS 15066 limit (N).

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`~prcontact.data.schema.COUNTERFACTUALS`, one row per
        decision instant and branch.
    """
    cf, dt = schedule.counterfactuals, schedule.dt
    force, hard_limit = columns["contact_force"], columns["hard_limit"]
    rows = []
    for decision, (tick, outcomes) in enumerate(sorted(forks.outcomes.items())):
        horizon = slice(tick + 1, min(len(force), tick + 1 + schedule.branch_ticks))
        none = BranchOutcome.from_forces(
            float(force[tick]),
            force[horizon],
            dt,
            cf.release_force,
            bool(hard_limit[horizon].any()),
        )
        for name, variant, branch in [("none", "", none)] + [
            (r.name, v, b) for r, v, b in outcomes
        ]:
            rows.append(
                {
                    "event_id": run.event_id,
                    "decision": decision,
                    "t_after_detection": (tick - forks.detection) * dt,
                    "reaction": name,
                    "variant": variant,
                    **branch.row(cf.margin, iso_limit),
                }
            )
    # the columns from the rows themselves, so that a test sees any a row lacks or adds
    return pd.DataFrame(rows) if rows else pd.DataFrame(columns=COUNTERFACTUAL_COLUMNS)


__all__ = [
    "COUNTERFACTUAL_COLUMNS",
    "RecordedWindow",
    "counterfactual_rows",
    "event_row",
    "failed_event_row",
    "recorded_window",
    "run_labels",
    "sample_rows",
]
