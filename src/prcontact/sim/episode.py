"""One run of a campaign turned into one contact event: samples, metadata, counterfactuals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from prcontact.data.schema import COUNTERFACTUALS, EVENTS, SAMPLES
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.bench import ClosedLoop, Recorder
from prcontact.sim.campaign import REACTIONS, CampaignConfig, Run
from prcontact.sim.config import BenchConfig
from prcontact.sim.scenario import CONTACT_KINDS

COUNTERFACTUAL_COLUMNS = [c.name for c in COUNTERFACTUALS]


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
    """

    samples: pd.DataFrame
    event: dict
    counterfactuals: pd.DataFrame


@dataclass
class _Branch:
    """Outcome of a reaction run from a decision instant."""

    peak: float
    final: float
    release: float
    hard_limit: bool


def _run_branch(loop: ClosedLoop, ticks: int) -> _Branch:
    peak = float(loop.plant.contact_force[0])
    release = float("nan")
    hard = False
    dt = loop.stack.config.dt
    for j in range(ticks):
        out = loop.step()
        hard |= out.hard_limit
        force = float(loop.plant.contact_force[0])
        peak = max(peak, force)
        if np.isnan(release) and loop.plant.contact_points[0] == 0:
            release = (j + 1) * dt
    return _Branch(peak, float(loop.plant.contact_force[0]), release, hard)


def run_event(
    run: Run,
    model_params: RobotParameters,
    plant_params: RobotParameters,
    bench: BenchConfig,
    campaign: CampaignConfig,
) -> EventResult:
    """Simulate a run, cut its event out of the log and run its counterfactuals.

    The robot keeps its motion after detection (no reaction; the stack's hard limit may
    still switch it to zero-g). At each decision instant after detection, the closed
    loop is forked once per reaction of :data:`~prcontact.sim.campaign.REACTIONS`, the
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

    Returns
    -------
    EventResult
        Samples, event row and counterfactual rows.
    """
    scenario = run.scenario
    contact = scenario.contact
    rec_cfg, cf_cfg = campaign.recording, campaign.counterfactuals
    loop = ClosedLoop(scenario, model_params, plant_params, bench)
    dt = loop.stack.config.dt
    kind = 1 + CONTACT_KINDS.index(contact.kind)
    rec = Recorder(loop.n)
    offsets = np.round(cf_cfg.decision_offsets / dt).astype(int) if cf_cfg.enabled else []
    branch_ticks = round(cf_cfg.duration / dt)
    first_contact = detection = -1
    forks: dict[int, list] = {}
    stop = loop.n
    k = 0
    while k < stop:
        out = loop.step()
        rec.record(k, loop.measurement, out, loop.plant, loop.iso_limit, kind, contact.chain)
        if first_contact < 0 and loop.plant.contact_points[0] > 0:
            first_contact = k
        if detection < 0 and first_contact >= 0 and out.contact:
            detection = k
            end = detection + round(rec_cfg.window / dt)
            if len(offsets):
                end = max(end, detection + offsets[-1] + branch_ticks)
            stop = min(loop.n, end + 1)
        if detection >= 0 and (k - detection) in offsets:
            force = float(loop.plant.contact_force[0])
            outcomes = []
            for _name, action, chain in REACTIONS:
                branch = loop.fork()
                branch.stack.command(action, chain)
                outcomes.append(_run_branch(branch, branch_ticks))
            forks[k] = [force, outcomes]
        k += 1
    columns = {name: values[:k] for name, values in rec.columns().items()}
    touching = np.flatnonzero(columns["contact_points"] > 0)
    if first_contact < 0:
        start = end = 0
    else:
        start = max(0, first_contact - round(rec_cfg.pre_contact / dt))
        last = int(touching[-1]) if len(touching) else first_contact
        end = min(k, last + round(rec_cfg.after_release / dt) + 1)
        if detection >= 0:
            end = min(end, detection + round(rec_cfg.window / dt) + 1)
    t = columns["t"]
    samples = pd.DataFrame({name: values[start:end] for name, values in columns.items()})
    samples.insert(0, "event_id", np.int32(run.event_id))
    t_detection = t[detection] if detection >= 0 else np.nan
    samples["t_since_detection"] = samples["t"] - t_detection
    samples["after_detection"] = samples["t_since_detection"].to_numpy() >= 0.0
    # event labels on every sample (for grouping and training without a join)
    samples["configuration"] = run.configuration
    samples["case"] = run.case
    samples["contact_type"] = contact.kind
    samples["chain"] = np.int8(contact.chain)
    samples["target"] = contact.target
    samples["body_part"] = contact.body_part

    in_contact = columns["contact_points"][start:end] > 0
    event = {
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
        "contact_point_s": contact.s if contact.kind == "collision" else np.nan,
        "speed": scenario.speed,
        "stiffness": scenario.stiffness[0],
        "direction_x": float(np.subtract(scenario.goal, scenario.start)[0]),
        "direction_y": float(np.subtract(scenario.goal, scenario.start)[1]),
        "t_contact_planned": loop.t_contact_planned,
        "t_first_contact": t[first_contact] if first_contact >= 0 else np.nan,
        "t_detection": t_detection,
        "detected": detection >= 0,
        "detection_delay": t_detection - t[first_contact] if first_contact >= 0 else np.nan,
        "t_contact_end": t[touching[-1]] if len(touching) else np.nan,
        "peak_contact_force": float(columns["contact_force"].max()),
        "iso_limit": loop.iso_limit,
        "peak_iso_ratio": float(columns["contact_force"].max() / loop.iso_limit),
        "hard_limit_reached": bool(columns["hard_limit"].any()),
        "n_samples": int(end - start),
        "n_detected_samples": int(
            np.count_nonzero(samples["contact_detected"].to_numpy() & in_contact)
        ),
        "failure": "",
    }

    rows = []
    force_log = columns["contact_force"]
    points_log = columns["contact_points"]
    for decision, (tick, (force, outcomes)) in enumerate(sorted(forks.items())):
        horizon = slice(tick + 1, min(k, tick + 1 + branch_ticks))
        released = np.flatnonzero(points_log[horizon] == 0)
        none = _Branch(
            peak=float(max(force, force_log[horizon].max(initial=0.0))),
            final=float(force_log[horizon][-1]) if force_log[horizon].size else force,
            release=(released[0] + 1) * dt if len(released) else np.nan,
            hard_limit=bool(columns["hard_limit"][horizon].any()),
        )
        for name, branch in zip(
            ("none",) + tuple(n for n, _, _ in REACTIONS), [none, *outcomes], strict=True
        ):
            rows.append(
                {
                    "event_id": run.event_id,
                    "decision": decision,
                    "t_after_detection": (tick - detection) * dt,
                    "reaction": name,
                    "force_at_decision": force,
                    "peak_force": branch.peak,
                    "final_force": branch.final,
                    "release_time": branch.release,
                    "raised_force": branch.peak > force + cf_cfg.margin,
                    "exceeds_iso_limit": branch.peak > loop.iso_limit,
                    "hard_limit": branch.hard_limit,
                }
            )
    return EventResult(samples, event, pd.DataFrame(rows, columns=COUNTERFACTUAL_COLUMNS))


def failed_event(run: Run, reason: str) -> EventResult:
    """The record of a run that the watchdogs stopped: an event row without samples.

    Parameters
    ----------
    run : Run
        The run.
    reason : str
        The error message (it names the scenario and what went wrong).

    Returns
    -------
    EventResult
        Empty samples and counterfactuals; the event row carries ``failure = reason``.
    """
    contact = run.scenario.contact
    event = {c.name: np.nan for c in EVENTS if c.kind == "float"}
    event.update(
        {
            "event_id": run.event_id,
            "scenario": run.scenario.name,
            "configuration": run.configuration,
            "case": run.case,
            "repetition": run.repetition,
            "seed": run.scenario.seed,
            "contact_type": contact.kind,
            "chain": contact.chain,
            "target": contact.target,
            "body_part": contact.body_part,
            "speed": run.scenario.speed,
            "stiffness": run.scenario.stiffness[0],
            "direction_x": float(np.subtract(run.scenario.goal, run.scenario.start)[0]),
            "direction_y": float(np.subtract(run.scenario.goal, run.scenario.start)[1]),
            "t_contact_planned": np.nan,
            "detected": False,
            "peak_contact_force": 0.0,
            "iso_limit": np.nan,
            "peak_iso_ratio": 0.0,
            "hard_limit_reached": False,
            "n_samples": 0,
            "n_detected_samples": 0,
            "failure": reason,
        }
    )
    samples = pd.DataFrame({c.name: pd.Series(dtype=float) for c in SAMPLES})
    return EventResult(samples, event, pd.DataFrame(columns=COUNTERFACTUAL_COLUMNS))


__all__ = ["EventResult", "failed_event", "run_event"]
