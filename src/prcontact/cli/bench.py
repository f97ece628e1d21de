"""The bench: one scenario (``simulate-one``), its animation, a campaign (``simulate``)
and the bench as a robot on DDS (``bench serve``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from prcontact.cli.base import (
    CONFIGS,
    DEFAULT_BENCH,
    DEFAULT_CAMPAIGN,
    DEFAULT_MONITOR,
    DEFAULT_ROBOT,
    DEFAULT_SCENARIO,
    BenchOption,
    BenchRobotOption,
    DataOption,
    DdsConfigOption,
    DomainOption,
    MonitorConfigOption,
    PriorityOption,
    ScenarioArgument,
    app,
    bench_app,
    bench_sets,
    check_n_jobs,
    output_directory,
)
from prcontact.pipeline.scenarios import simulate_and_write
from prcontact.robot import load_robot_sets


@app.command("simulate-one")
def simulate_one(
    scenario: ScenarioArgument = DEFAULT_SCENARIO,
    robot: BenchRobotOption = DEFAULT_ROBOT,
    bench: BenchOption = DEFAULT_BENCH,
    out: Annotated[Path, typer.Option(callback=output_directory, help="Output directory.")] = Path(
        "results/one"
    ),
    reaction: Annotated[
        str | None,
        typer.Option(
            help="Override the file's reaction: none, retraction, structure_opening, zero_g."
        ),
    ] = None,
    chain: Annotated[
        int, typer.Option(min=1, max=3, help="Chain (1-3) of a structure opening.")
    ] = 1,
    delay_ms: Annotated[float, typer.Option(help="Reaction delay after detection (ms).")] = 0.0,
    monitor: Annotated[
        Path | None,
        typer.Option(
            help="Models directory (prcontact train --out): the contact monitor decides the "
            "reaction instead of the file's."
        ),
    ] = None,
    monitor_config: MonitorConfigOption = DEFAULT_MONITOR,
) -> None:
    """Simulate one scenario; write its 1 kHz log (Parquet) and a figure (PNG)."""
    from prcontact.sim.config import load_bench
    from prcontact.sim.scenario import ReactionSpec, load_scenario, parse_action

    spec, reaction_spec = load_scenario(scenario)
    if reaction is not None:
        reaction_spec = ReactionSpec(parse_action(reaction), chain - 1, delay_ms / 1e3)
    sets = bench_sets(robot)
    make = None
    if monitor is not None:
        from prcontact.sim.runner import load_monitor

        make = load_monitor(monitor, monitor_config).factory(sets["model"])

    summary = simulate_and_write(spec, reaction_spec, sets, load_bench(bench), out, make)
    for key, value in summary.items():
        typer.echo(f"{key:32s} {value}")
    typer.echo(f"wrote {spec.name}.parquet, .png and .json in {out}")


@app.command()
def animate(
    log: Annotated[
        Path | None,
        typer.Argument(help="A 1 kHz log (Parquet) of simulate-one or reproduce."),
    ] = None,
    out: Annotated[
        Path | None, typer.Option(help="The animation, .mp4 or .gif (default: LOG as .mp4).")
    ] = None,
    decisions: Annotated[
        Path | None,
        typer.Option(help="The monitor's decisions (default: LOG_decisions.parquet if there)."),
    ] = None,
    event: Annotated[
        int | None, typer.Option(help="Animate this campaign event (of --data) instead.")
    ] = None,
    data: DataOption = Path("results/campaign"),
    robot: Annotated[Path, typer.Option(help="Robot file (its plant set is drawn).")] = (
        DEFAULT_ROBOT
    ),
    branches: Annotated[
        bool,
        typer.Option(
            help="With --event: simulate it again and show every reaction's branch side by side."
        ),
    ] = False,
    decision: Annotated[
        int | None,
        typer.Option(help="With --branches: the decision instant (default 0: at detection)."),
    ] = None,
    campaign: Annotated[
        Path | None,
        typer.Option(
            help="With --branches: the campaign file --data was made with (default: the "
            "packaged campaign.toml)."
        ),
    ] = None,
) -> None:
    """Animate a contact: the robot, the forces, the contact force against its limit and
    the monitor's decision, tick by tick (MP4 or GIF); or a campaign event's
    counterfactual branches side by side."""
    from prcontact.pipeline.animation import animate_event, animate_event_branches, animate_log

    sets = load_robot_sets(robot)
    params = sets.get("plant", sets.get("model"))
    if branches:
        if event is None:
            raise typer.BadParameter("--branches animates a campaign event: give --event ID")
        default = Path(f"event_{event}_branches.mp4")
        path = animate_event_branches(
            data, event, campaign or CONFIGS / "campaign.toml", out or default, decision or 0
        )
    elif decision is not None or campaign is not None:
        raise typer.BadParameter("--decision and --campaign go with --branches")
    elif event is not None:
        path = animate_event(data, event, params, out or Path(f"event_{event}.mp4"))
    elif log is not None:
        path = animate_log(log, params, out, decisions)
    else:
        raise typer.BadParameter("give a LOG file or --event ID")
    typer.echo(f"wrote {path}")


@app.command()
def simulate(
    config: Annotated[Path, typer.Option("--config", "-c", help="Campaign file (TOML).")] = (
        DEFAULT_CAMPAIGN
    ),
    out: Annotated[
        Path,
        typer.Option(callback=output_directory, help="Output directory (resumed if it exists)."),
    ] = Path("results/campaign"),
    n_jobs: Annotated[int, typer.Option(help="Worker processes; -1 for all cores.")] = -1,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address, e.g. tcp://host:8786.")
    ] = None,
    quick: Annotated[bool, typer.Option(help="First configuration, one repetition.")] = False,
    monitor: Annotated[
        Path | None,
        typer.Option(
            help="Models directory (prcontact train --out): a closed-loop test, the contact "
            "monitor deciding live in every run."
        ),
    ] = None,
    monitor_config: MonitorConfigOption = DEFAULT_MONITOR,
) -> None:
    """Run a campaign of scenarios into a contact dataset (resumable, loss-free); with
    --monitor, a closed-loop test of the contact monitor."""
    from prcontact.pipeline.campaign import simulate_campaign

    check_n_jobs(n_jobs)
    result = simulate_campaign(config, out, monitor, monitor_config, n_jobs, scheduler, quick)
    timing = result.manifest["timing"]
    tables = result.manifest["tables"]
    typer.echo(
        f"{timing['runs_now']} runs simulated now, {timing['runs_before']} before, in "
        f"{timing['seconds']:.1f} s; {tables['events']['rows']} events, "
        f"{tables['samples']['rows']} samples ({result.detected} detected in contact), "
        f"{tables['counterfactuals']['rows']} counterfactual outcomes in {out}"
    )
    for warning in result.manifest.get("warnings", []):
        typer.echo(f"warning: {warning}")
    if result.outcome is not None:
        typer.echo(result.outcome.to_string(index=False))
    else:
        typer.echo(json.dumps(result.realism, indent=1))


@bench_app.command("serve")
def bench_serve(
    scenario: ScenarioArgument = DEFAULT_SCENARIO,
    robot: BenchRobotOption = DEFAULT_ROBOT,
    bench: BenchOption = DEFAULT_BENCH,
    paced: Annotated[
        bool,
        typer.Option(
            "--paced/--lockstep",
            help="Wall-clock 1 kHz (a late command is not waited for), or each tick waits "
            "for its command (deterministic).",
        ),
    ] = False,
    domain: DomainOption = 0,
    dds_config: DdsConfigOption = None,
    priority: PriorityOption = 0,
    ticks: Annotated[int | None, typer.Option(help="Ticks to run (default: the scenario's).")] = (
        None
    ),
    wait: Annotated[
        float, typer.Option(help="Seconds to wait for the monitor, and lockstep for a command.")
    ] = 30.0,
) -> None:
    """Run the MuJoCo bench as a robot on DDS: sensor_msgs/msg/JointState and Imu out at
    each tick, torque commands (/joint_commands) in.
    """
    from prcontact.monitor.ros2 import Node
    from prcontact.sim.bench import ClosedLoop
    from prcontact.sim.config import load_bench
    from prcontact.sim.scenario import load_scenario
    from prcontact.sim.serve import BenchServer

    sets = bench_sets(robot)
    loop = ClosedLoop(load_scenario(scenario)[0], sets["model"], sets["plant"], load_bench(bench))
    server = BenchServer(loop, Node(domain, dds_config, priority), paced=paced, wait=wait)
    mode = "paced" if paced else "lockstep"
    typer.echo(f"bench serve ({mode}) on DDS domain {domain}: waiting for a monitor", err=True)
    server.wait_for_monitor(wait)
    result = server.run(ticks)
    latency = result.latency[np.isfinite(result.latency)] * 1e6
    typer.echo(f"{result.ticks} ticks ({mode}), {result.missed} missed periods")
    if len(latency):
        p50, p99 = np.percentile(latency, [50, 99])
        typer.echo(
            f"measurement to command: p50 {p50:.0f} us, p99 {p99:.0f} us, max "
            f"{latency.max():.0f} us"
        )
    if result.fallback:
        typer.echo(f"fallback: {result.fallback}")
