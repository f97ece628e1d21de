"""Animations of logged contacts: a log file (a simulated or monitored run), or one event
of a campaign (its samples, which carry the log's columns)."""

from __future__ import annotations

from pathlib import Path

from prcontact.data.parquet import read_parquet
from prcontact.errors import ConfigError, DatasetError
from prcontact.io import read_json
from prcontact.pipeline.progress import steps
from prcontact.report.animation import BodyPart, animate
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters


def animate_log(
    log: Path,
    robot: RobotParameters,
    out: Path | None = None,
    decisions: Path | None = None,
    body: BodyPart | None = None,
    progress: bool = True,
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
    progress : bool
        Show the frames drawn on the terminal.

    Returns
    -------
    Path
        The animation.

    Raises
    ------
    DatasetError
        If a file is missing or not a Parquet file.
    """
    frame = read_parquet(log, DatasetError, "give a run's .parquet (results/scenarios/...)")
    default = log.with_name(f"{log.stem}_decisions.parquet")
    if decisions is None and default.is_file():
        decisions = default
    chosen = None
    if decisions is not None:
        fix = f"give the decisions written with {log} (simulate-one --monitor writes them)"
        chosen = read_parquet(decisions, DatasetError, fix)
    title = log.stem + ("" if chosen is None else ", the contact monitor deciding")
    path = out or log.with_suffix(".mp4")
    with steps("animation", None, progress) as step:
        return animate(frame, RobotModel(robot), path, chosen, body, title, progress=_frames(step))


def animate_event(
    dataset: Path, event_id: int, robot: RobotParameters, out: Path, progress: bool = True
) -> Path:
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
    progress : bool
        Show the frames drawn on the terminal.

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
    frame = samples.reset_index(drop=True)
    with steps("animation", None, progress) as step:
        return animate(frame, RobotModel(robot), out, title=title, progress=_frames(step))


def animate_event_branches(
    dataset: Path,
    event_id: int,
    campaign: Path,
    out: Path,
    decision: int = 0,
    progress: bool = True,
) -> Path:
    """Animate the counterfactual branches of one event side by side: the event is
    simulated again from its campaign file (the same run, bit for bit), with every
    reaction's branch of one decision instant logged.

    Parameters
    ----------
    dataset : Path
        The campaign directory.
    event_id : int
        The event.
    campaign : Path
        The campaign file the dataset was made with (its ``campaign.json`` must match it,
        in full or as ``--quick``).
    out : Path
        ``.mp4`` or ``.gif``.
    decision : int
        The decision instant: 0 at detection, then every ``counterfactuals.step``.
    progress : bool
        Show the frames drawn on the terminal.

    Returns
    -------
    Path
        The animation.

    Raises
    ------
    ConfigError
        If the dataset was made by another campaign, or the event has no such decision
        instant (not detected, or fewer instants).
    DatasetError
        If ``dataset`` has no readable ``campaign.json``.
    """
    from prcontact.report.animation import animate_branches
    from prcontact.sim.campaign import catalogue
    from prcontact.sim.episode import run_event
    from prcontact.sim.runner import load_inputs

    recorded = read_json(
        Path(dataset) / "campaign.json",
        DatasetError,
        "give --data a campaign directory (prcontact simulate --out DIR)",
    )
    inputs = next(
        (
            found
            for quick in (False, True)
            if (found := load_inputs(campaign, quick)).definition == recorded
        ),
        None,
    )
    if inputs is None:
        raise ConfigError(
            f"{dataset} was not made by {campaign} (its campaign.json differs, or the robot "
            "or bench files changed since): give the campaign file it was made with"
        )
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    if not 0 <= event_id < len(runs):
        raise ConfigError(f"{campaign}: has events 0-{len(runs) - 1}, not {event_id}")
    run = runs[event_id]
    result = run_event(run, inputs.model, inputs.plant, inputs.bench, inputs.config, decision)
    if not result.branch_logs:
        instants = result.counterfactuals["decision"].nunique()
        why = f"choose --decision below {instants}" if instants else "it was not detected"
        raise ConfigError(f"event {event_id} has {instants} decision instants: {why}")
    rows = result.counterfactuals[result.counterfactuals["decision"] == decision]
    after = float(rows["t_after_detection"].iloc[0])
    samples = result.samples
    fork = float(result.event["t_detection"]) + after
    before = samples[samples["t"] <= fork + 1e-9].reset_index(drop=True)
    branches = {}
    for row in rows.itertuples():
        name = row.reaction + (f" ({row.variant})" if row.variant else "")
        freed = f", freed {1000 * row.release_time:.0f} ms" if row.release_time > 0 else ""
        title = f"{name}\npeak {row.peak_force:.0f} N, final {row.final_force:.0f} N{freed}"
        branches[title] = result.branch_logs[(row.reaction, row.variant)]
    event = result.event
    title = (
        f"event {event_id}: {event['case']}, {event['body_part']}, {event['configuration']}; "
        f"every reaction from {1000 * after:.0f} ms after detection"
    )
    model = RobotModel(inputs.plant)
    with steps("animation", None, progress) as step:
        return animate_branches(before, branches, model, out, title, progress=_frames(step))


def _frames(step):
    """A renderer's ``progress(done, total)`` as a step of a progress bar."""
    return lambda done, total: step(f"frame {done} of {total}", total)
