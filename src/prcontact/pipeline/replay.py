"""A recorded log replayed through the contact monitor: its decisions written, compared
with the decisions the log was recorded with, and drawn.

Robot side only (numpy, pyarrow): a robot PC without the ``[report]`` extra replays a
log, without the figure.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prcontact.errors import ConfigError
from prcontact.robot import load_robot

# the stack a robot without an IMU replays with (the momentum observer)
STACK_WITHOUT_IMU = Path(__file__).resolve().parents[1] / "configs" / "stack_without_imu.toml"


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay_log` did.

    Attributes
    ----------
    decisions : dict of str to numpy.ndarray
        The replayed decision log's columns
        (:meth:`~prcontact.monitor.replay.DecisionLog.columns`).
    ticks : int
        Measurements replayed.
    seconds : float
        Wall time of the replay (s).
    written : Path
        The replayed decisions (``OUT/<name>_replay.parquet``).
    recorded : Path or None
        The decisions the log was recorded with (``<name>_decisions.parquet`` beside
        it), where there are.
    same : bool or None
        Whether the replay repeated them (None without them).
    figure : Path or None
        The decisions drawn (``OUT/<name>_replay.png``); None without the ``[report]``
        extra.
    missing : str or None
        Without a figure: the package it needs.
    """

    decisions: dict[str, np.ndarray]
    ticks: int
    seconds: float
    written: Path
    recorded: Path | None
    same: bool | None
    figure: Path | None
    missing: str | None

    @property
    def first_decision(self) -> int | None:
        """The index of the first tick that decided a reaction (None: no decision)."""
        decided = np.flatnonzero(self.decisions["action"] != 0)
        return int(decided[0]) if len(decided) else None


def replay_log(
    log: Path, models: Path, config: Path, robot: Path, stack: Path, out: Path, mapping
) -> ReplayResult:
    """Stream a recorded log through a fresh contact monitor; write its decisions and
    their figure, and compare them with the decisions the log was recorded with.

    Parameters
    ----------
    log : Path
        A 1 kHz log (``.parquet``) or a ROS 2 bag (``.mcap``).
    models : Path
        Models directory (``prcontact train --out``).
    config : Path
        The monitor's configuration.
    robot : Path
        Robot file (its ``model`` set).
    stack : Path
        The stack's settings.
    out : Path
        Output directory.
    mapping : JointMapping
        The bag's topics and joint names (:class:`~prcontact.monitor.replay.JointMapping`).

    Returns
    -------
    ReplayResult
        The decisions, the timing, the comparison and what was written.

    Raises
    ------
    ConfigError
        If the log has no IMU samples and the stack estimates the wrench with the IMU.
    """
    from prcontact.control.config import load_stack
    from prcontact.monitor.config import load_monitor_config, require_model_files
    from prcontact.monitor.monitor import ContactMonitor
    from prcontact.monitor.replay import (
        WatchdogFault,
        measurements,
        read_decisions,
        replay,
        same_decisions,
    )

    stream = measurements(log, mapping)  # the log first: the error a user meets first
    first = next(iter(stream), None)
    stack_config = load_stack(stack)
    measured = first is not None and not isinstance(first, WatchdogFault)
    if measured and first.imu is None and stack_config.observer.kind == "imu":
        raise ConfigError(
            f"{log}: the log has no IMU samples (imu_a_x, imu_a_y, imu_omega), and the "
            f"stack of {stack} estimates the wrench with the IMU ([observer] kind = "
            f"'imu'); replay it with --stack {STACK_WITHOUT_IMU} (the momentum observer, "
            "for a robot without an IMU)"
        )
    stream = itertools.chain([] if first is None else [first], stream)
    monitor_config = load_monitor_config(config)
    require_model_files(models, monitor_config)
    monitor = ContactMonitor.from_files(
        load_robot(robot, "model"), stack_config, models, monitor_config
    )
    t0 = time.perf_counter()
    decisions = replay(monitor, stream)
    seconds = time.perf_counter() - t0
    stem = log.stem
    written = decisions.write_parquet(out / f"{stem}_replay.parquet")
    columns = decisions.columns()
    recorded = log.with_name(f"{stem}_decisions.parquet")
    same = same_decisions(read_decisions(recorded), columns) if recorded.is_file() else None
    figure, missing = out / f"{stem}_replay.png", None
    try:  # the figure needs the [report] extra; a robot PC may not have it
        from prcontact.report.monitor_figure import save_decision_figure
    except ImportError as e:
        figure, missing = None, e.name
    else:
        save_decision_figure(columns, figure, monitor_config.decision, stem)
    return ReplayResult(
        columns,
        decisions.n,
        seconds,
        written,
        recorded if same is not None else None,
        same,
        figure,
        missing,
    )
