"""Animations of logged contacts: a log file (a simulated or monitored run), or one event
of a campaign (its samples, which carry the log's columns)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from prcontact.errors import ConfigError
from prcontact.report.animation import BodyPart, animate
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters


def animate_log(
    log: Path,
    robot: RobotParameters,
    out: Path | None = None,
    decisions: Path | None = None,
    body: BodyPart | None = None,
) -> Path:
    """Animate a 1 kHz log file, with the monitor's decisions where there are some.

    Parameters
    ----------
    log : Path
        The log (Parquet, the columns of :func:`prcontact.data.schema.log_columns`).
    robot : RobotParameters
        The robot's geometry for the drawing.
    out : Path, optional
        ``.mp4`` or ``.gif``; default the log's name with ``.mp4``.
    decisions : Path, optional
        The monitor's decisions; default ``<log>_decisions.parquet`` where it exists.
    body : BodyPart, optional
        The body part at rest.

    Returns
    -------
    Path
        The animation.

    Raises
    ------
    ConfigError
        If a file is missing.
    """
    if not log.is_file():
        raise ConfigError(f"{log}: no such log; give a run's .parquet (results/scenarios/...)")
    default = log.with_name(f"{log.stem}_decisions.parquet")
    if decisions is None and default.is_file():
        decisions = default
    if decisions is not None and not decisions.is_file():
        raise ConfigError(f"{decisions}: no such decisions file")
    frame = pd.read_parquet(log)
    chosen = None if decisions is None else pd.read_parquet(decisions)
    title = log.stem + ("" if chosen is None else ", the contact monitor deciding")
    path = out or log.with_suffix(".mp4")
    return animate(frame, RobotModel(robot), path, chosen, body, title)


def animate_event(dataset: Path, event_id: int, robot: RobotParameters, out: Path) -> Path:
    """Animate one event of a campaign from its samples.

    Parameters
    ----------
    dataset : Path
        The campaign directory.
    event_id : int
        The event.
    robot : RobotParameters
        The robot's geometry for the drawing.
    out : Path
        ``.mp4`` or ``.gif``.

    Returns
    -------
    Path
        The animation.

    Raises
    ------
    ConfigError
        If the event is not in the dataset.
    """
    from prcontact.data.store import load_dataset

    data = load_dataset(dataset)
    samples = data.samples[data.samples["event_id"] == event_id]
    if samples.empty:
        ids = data.events["event_id"]
        raise ConfigError(
            f"{dataset}: has no samples of event {event_id} (events {ids.min()}-{ids.max()}; "
            "a failed run has none)"
        )
    event = data.events.set_index("event_id").loc[event_id]
    title = f"event {event_id}: {event['case']}, {event['body_part']}, {event['configuration']}"
    return animate(samples.reset_index(drop=True), RobotModel(robot), out, title=title)
