"""Scenarios on the simulated bench: one run written to its folder (log, figure, summary,
the monitor's decisions), and the example scenarios with the contact monitor deciding,
each replayed from its log."""

from __future__ import annotations

import math
from pathlib import Path

from prcontact.errors import PrcontactError
from prcontact.io import write_json, write_with
from prcontact.robot import RobotModel


def simulate_and_write(
    scenario, reaction, sets: dict, bench_config, out: Path, monitor=None
) -> dict:
    """Run one scenario and write its folder: ``OUT/<name>.parquet`` (the 1 kHz log),
    ``.png``, ``.mp4`` (its animation) and ``.json`` (its summary), and the monitor's
    decisions (``OUT/<name>_decisions.parquet``) where a monitor decides.

    Parameters
    ----------
    scenario : Scenario
        Motion, stiffness, contact.
    reaction : ReactionSpec
        The scenario file's reaction (ignored where a monitor decides).
    sets : dict
        The robot's ``model`` and ``plant`` parameter sets.
    bench_config : BenchConfig
        The bench (its stack's settings too).
    out : Path
        Output directory.
    monitor : callable, optional
        ``monitor(stack) -> ContactMonitor``: the monitor decides the reaction.

    Returns
    -------
    dict
        The run's summary (:func:`prcontact.sim.recording.summarize`), with the monitor's
        first decision where one decides.
    """
    from prcontact.report.animation import BodyPart, animate
    from prcontact.report.scenario_figure import save_scenario_figure
    from prcontact.sim.bench import policy_for, run_scenario
    from prcontact.sim.recording import summarize

    policy = None if monitor is not None else policy_for(reaction, bench_config.stack.dt)
    log = run_scenario(
        scenario, sets["model"], sets["plant"], bench_config, policy, monitor=monitor
    )
    summary = summarize(log)
    log.write_parquet(out / f"{scenario.name}.parquet")
    if log.decisions is not None:
        frame = log.decisions
        write_with(
            out / f"{scenario.name}_decisions.parquet",
            lambda tmp: frame.to_parquet(tmp, index=False),
        )
        decided = frame[frame["action"] != 0]
        summary["monitor_decision"] = (
            f"{decided['action_name'].iloc[0]} ({decided['reason_name'].iloc[0]}) at "
            f"{decided['t'].iloc[0]:.3f} s"
            if len(decided)
            else "none"
        )
    save_scenario_figure(
        log,
        RobotModel(sets["plant"]),
        out / f"{scenario.name}.png",
        bench_config.stack.detection.threshold,
    )
    write_json(out / f"{scenario.name}.json", summary)
    body = None
    if log.human is not None:
        human = log.human
        body = BodyPart(human.part, tuple(human.position), human.spec.radius)
    title = scenario.name + ("" if log.decisions is None else ", the contact monitor deciding")
    animate(
        log.frame(),
        RobotModel(sets["plant"]),
        out / f"{scenario.name}.mp4",
        log.decisions,
        body,
        title,
    )
    return summary


def monitor_runs(
    paths: list[Path],
    sets: dict,
    bench_config,
    models: Path,
    config_path: Path,
    target: Path,
    echo=print,
) -> None:
    """The example scenarios with the contact monitor deciding, each replayed from its log
    through a fresh monitor: the decisions must be the same.

    Parameters
    ----------
    paths : list of Path
        Scenario files.
    sets : dict
        The robot's ``model`` and ``plant`` parameter sets.
    bench_config : BenchConfig
        The bench (its stack's settings too).
    models : Path
        Models directory (``prcontact train``).
    config_path : Path
        The monitor's configuration file.
    target : Path
        Where the logs, decisions and figures go.
    echo : callable
        Where the text goes.

    Raises
    ------
    PrcontactError
        If a replay does not repeat the recorded decisions.
    """
    from prcontact.monitor.monitor import ContactMonitor
    from prcontact.monitor.replay import (
        parquet_measurements,
        read_decisions,
        replay,
        same_decisions,
    )
    from prcontact.report.monitor_figure import save_decision_figure
    from prcontact.sim.runner import load_monitor
    from prcontact.sim.scenario import load_scenario

    spec = load_monitor(models, config_path)
    config = spec.config
    make = spec.factory(sets["model"])

    for path in paths:
        scenario, reaction = load_scenario(path)
        summary = simulate_and_write(scenario, reaction, sets, bench_config, target, make)
        recorded = read_decisions(target / f"{scenario.name}_decisions.parquet")
        monitor = ContactMonitor.from_files(sets["model"], bench_config.stack, models, config)
        replayed = replay(monitor, parquet_measurements(target / f"{scenario.name}.parquet"))
        same = same_decisions(recorded, replayed.columns())
        save_decision_figure(
            recorded, target / f"{scenario.name}_decisions.png", config.decision, scenario.name
        )
        freed = summary["t_free_s"]
        released = (
            f"released {freed * 1e3:.0f} ms after detection"
            if math.isfinite(freed)
            else "not released before the run ends"
        )
        echo(
            f"monitor, {scenario.name}: {summary['monitor_decision']}; {released}; peak "
            f"contact force {summary['peak_contact_force_N']:.1f} N; replayed from the log: "
            f"{'same decisions' if same else 'DIFFERENT decisions'}"
        )
        if not same:
            raise PrcontactError(f"{scenario.name}: the replay did not repeat the decisions")
