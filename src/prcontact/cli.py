"""The ``prcontact`` command line.

Every subcommand has ``--help``. A bad argument or a bad input file ends with a one-line
``prcontact: error: ...`` on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from prcontact.errors import ConfigError, PrcontactError
from prcontact.pipeline.home import format_summary, pose_summary
from prcontact.pipeline.scenarios import simulate_and_write
from prcontact.robot import RobotModel, load_robot, load_robot_sets

# the default configurations ship inside the package (the repository's configs/ is a link
# to them), so the commands work from any directory
CONFIGS = Path(__file__).resolve().parent / "configs"
# the extra that brings each optional package (pyproject.toml): a command that needs one
# names it instead of a traceback
EXTRAS = {
    "mujoco": "sim",
    "scipy": "sim",
    "pandas": "sim",
    "joblib": "sim",
    "tqdm": "sim",
    "sklearn": "learn",
    "mapie": "learn",
    "matplotlib": "report",
    "imageio_ffmpeg": "report",
    "mcap": "ros",
    "mcap_ros2": "ros",
    "cyclonedds": "live",
    "dask": "dask",
    "distributed": "dask",
}
DEFAULT_ROBOT = CONFIGS / "imes_3rrr.toml"
DEFAULT_BENCH = CONFIGS / "bench.toml"
DEFAULT_STACK = CONFIGS / "stack.toml"
DEFAULT_SCENARIO = CONFIGS / "scenarios" / "platform_collision.toml"
DEFAULT_CAMPAIGN = CONFIGS / "campaign.toml"
DEFAULT_MONITOR = CONFIGS / "monitor.toml"

app = typer.Typer(
    add_completion=False,
    help="Safe physical human-robot collaboration with parallel robots (planar 3-RRR).",
)
robot_app = typer.Typer(add_completion=False, help="Inspect the robot model.")
app.add_typer(robot_app, name="robot")
dataset_app = typer.Typer(add_completion=False, help="Inspect a contact dataset.")
app.add_typer(dataset_app, name="dataset")
monitor_app = typer.Typer(add_completion=False, help="The 1 kHz contact monitor.")
app.add_typer(monitor_app, name="monitor")
bench_app = typer.Typer(add_completion=False, help="The simulated bench as a robot.")
app.add_typer(bench_app, name="bench")


def _output_directory(path: Path | None) -> Path | None:
    """Refuse, before any work, an output directory that is a file or lies under one."""
    if path is None:
        return path
    for where in (path, *path.parents):
        if where.exists():
            if not where.is_dir():
                what = "is a file" if where == path else f"lies under the file {where}"
                raise typer.BadParameter(f"{path} {what}: give a directory")
            break
    return path


def _show_help_without_subcommand(ctx: typer.Context) -> None:
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


app.callback(invoke_without_command=True)(_show_help_without_subcommand)
robot_app.callback(invoke_without_command=True)(_show_help_without_subcommand)
dataset_app.callback(invoke_without_command=True)(_show_help_without_subcommand)
monitor_app.callback(invoke_without_command=True)(_show_help_without_subcommand)
bench_app.callback(invoke_without_command=True)(_show_help_without_subcommand)

ConfigOption = Annotated[Path, typer.Option("--config", "-c", help="Robot parameter file (TOML).")]
MonitorConfigOption = Annotated[Path, typer.Option(help="Monitor configuration (with --monitor).")]
SetOption = Annotated[
    str, typer.Option("--set", "-s", help="Parameter set in the file: model or plant.")
]


@robot_app.command("pose")
def robot_pose(
    x: Annotated[float, typer.Argument(help="Platform x (m).")] = 0.0,
    y: Annotated[float, typer.Argument(help="Platform y (m).")] = 0.0,
    phi_deg: Annotated[float, typer.Argument(help="Platform angle phi (deg).")] = 0.0,
    config: ConfigOption = DEFAULT_ROBOT,
    set_name: SetOption = "model",
    png: Annotated[
        Path | None, typer.Option(help="Also draw the robot to this image (PNG or SVG).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """Print joint angles, clamping angles, J_x,qa and M_x of the robot at one pose."""
    model = RobotModel(load_robot(config, set_name))
    pose = np.array([x, y, np.deg2rad(phi_deg)])
    summary = pose_summary(model, pose)
    typer.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))
    if png is not None:
        from prcontact.report.robot_figure import save_robot_figure

        save_robot_figure(model, pose, png)
        typer.echo(f"drawn to {png}", err=True)


@robot_app.command("params")
def robot_params(config: ConfigOption = DEFAULT_ROBOT, set_name: SetOption = "model") -> None:
    """Print one parameter set of a robot file, as loaded (SI units, angles in degrees)."""
    params = load_robot(config, set_name)
    p = params.platform
    typer.echo(f"{config} [{set_name}]")
    typer.echo(f"platform  m = {p.mass:.5g} kg, com = {p.com} m, I = {p.inertia:.5g} kg m^2")
    for i, leg in enumerate(params.legs):
        typer.echo(
            f"leg {i + 1}     B = ({leg.base[0]:.5f}, {leg.base[1]:.5f}) m, "
            f"psi = {np.rad2deg(leg.psi):.4f} deg, l1 = {leg.l1:.5f} m, l2 = {leg.l2:.5f} m, "
            f"b = ({leg.coupling[0]:.5f}, {leg.coupling[1]:.5f}) m, mode {leg.working_mode:+d}"
        )
        for name, body in (("active", leg.active), ("passive", leg.passive)):
            typer.echo(
                f"  {name:8s} m = {body.mass:.5g} kg, com = ({body.com[0]:.4f}, "
                f"{body.com[1]:.4f}) m, I = {body.inertia:.5g} kg m^2"
            )
        for name, f in (
            ("active", leg.friction_active),
            ("passive", leg.friction_passive),
            ("coupling", leg.friction_coupling),
        ):
            typer.echo(
                f"  friction {name:8s} viscous {f.viscous:.5g} N m s/rad, coulomb "
                f"{f.coulomb:.5g} N m"
            )


def _bench_sets(robot: Path) -> dict:
    sets = load_robot_sets(robot)
    for name in ("model", "plant"):
        if name not in sets:
            raise ConfigError(f"{robot}: needs a '{name}' parameter set for the bench")
    return sets


@app.command("simulate-one")
def simulate_one(
    scenario: Annotated[
        Path, typer.Argument(help="Scenario file (TOML), see configs/scenarios/.")
    ] = DEFAULT_SCENARIO,
    robot: Annotated[Path, typer.Option(help="Robot file with model and plant sets.")] = (
        DEFAULT_ROBOT
    ),
    bench: Annotated[Path, typer.Option(help="Bench and stack configuration.")] = DEFAULT_BENCH,
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Output directory.")
    ] = Path("results/one"),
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
    sets = _bench_sets(robot)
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
        typer.Option(callback=_output_directory, help="Output directory (resumed if it exists)."),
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

    if n_jobs == 0 or n_jobs < -1:
        raise ConfigError(f"--n-jobs must be >= 1 or -1 (all cores), got {n_jobs}")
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


GridOption = Annotated[
    str, typer.Option(help="Hyper-parameter grid: small (12 points) or paper (200 points).")
]
DataOption = Annotated[Path, typer.Option("--data", help="Campaign (dataset) directory.")]
CvBlocksOption = Annotated[
    int,
    typer.Option(
        help="Units held out and cross-validated over: K spatial blocks of configurations "
        "where there are more than K configurations, else (and for 0) one configuration "
        "each."
    ),
]


DrawsOption = Annotated[
    int,
    typer.Option(
        help="Training draws of the monitor's networks: the trained models, and each "
        "further draw refitted with its own seeds and thinning phase into OUT/draw_<k>/ "
        "(the closed-loop test runs each)."
    ),
]


def _training(grid: str, n_jobs: int, scheduler: str | None, cv_blocks: int, draws: int = 1):
    from prcontact.learn.config import GRIDS, TrainingConfig

    if grid not in GRIDS:
        raise ConfigError(f"unknown grid '{grid}'; choose one of: {', '.join(GRIDS)}")
    if n_jobs == 0 or n_jobs < -1:
        raise ConfigError(f"--n-jobs must be >= 1 or -1 (all cores), got {n_jobs}")
    if cv_blocks < 0 or cv_blocks == 1:
        raise ConfigError(
            f"--cv-blocks must be 0 (one fold per configuration) or >= 2, got {cv_blocks}"
        )
    if draws < 1:
        raise ConfigError(f"--draws must be >= 1 (the trained models), got {draws}")
    return TrainingConfig(
        grid=grid, n_jobs=n_jobs, scheduler=scheduler, cv_blocks=cv_blocks, draws=draws
    )


@app.command()
def train(
    data: DataOption = Path("results/campaign"),
    robot: Annotated[Path, typer.Option(help="Robot file (its model set is used).")] = (
        DEFAULT_ROBOT
    ),
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Directory for the model files.")
    ] = Path("results/models"),
    grid: GridOption = "small",
    n_jobs: Annotated[int, typer.Option(help="Parallel fits; -1 for all cores.")] = -1,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address.")] = None,
    cv_blocks: CvBlocksOption = 4,
    draws: DrawsOption = 1,
) -> None:
    """Fit both classifiers on every configuration; write their model files (JSON)."""
    from prcontact.pipeline.evaluation import train as train_models

    training = _training(grid, n_jobs, scheduler, cv_blocks, draws)
    result = train_models(data, load_robot(robot, "model"), training, out)
    typer.echo(json.dumps(result, indent=1))


@app.command()
def evaluate(
    data: DataOption = Path("results/campaign"),
    robot: Annotated[Path, typer.Option(help="Robot file (its model set is used).")] = (
        DEFAULT_ROBOT
    ),
    bench: Annotated[Path, typer.Option(help="Bench file (the stack's reactions).")] = (
        DEFAULT_BENCH
    ),
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Directory for the evaluation.")
    ] = Path("results/evaluation"),
    grid: GridOption = "small",
    n_jobs: Annotated[int, typer.Option(help="Parallel fits; -1 for all cores.")] = -1,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address.")] = None,
    n_boot: Annotated[int, typer.Option(help="Bootstrap resamples of events.")] = 200,
    cv_blocks: CvBlocksOption = 4,
    models: Annotated[
        Path | None,
        typer.Option(
            help="Score these model files (prcontact train --out) instead of leaving one "
            "configuration out: no training."
        ),
    ] = None,
) -> None:
    """Hold out one configuration (or spatial block) at a time, or score trained models on
    --data; label dangerous reactions; sweep p_th."""
    from prcontact.pipeline.evaluation import evaluate as run_evaluation
    from prcontact.pipeline.summaries import accuracy_lines
    from prcontact.sim.config import load_bench

    reactions = load_bench(bench).stack.reactions
    summary = run_evaluation(
        data,
        load_robot(robot, "model"),
        _training(grid, n_jobs, scheduler, cv_blocks),
        out,
        reactions,
        n_boot,
        models,
        detection=True,
    )
    if summary.get("models", {}).get("trained_on_this_dataset"):
        typer.echo(
            f"note: the models in {models} were trained on this dataset: these figures are "
            "not held out"
        )
    for line in accuracy_lines(summary["accuracy"], "held out" if models is None else "scored"):
        typer.echo(line)
    from prcontact.data.detection import detection_line

    for row in summary["detection"]:
        typer.echo(detection_line(row))
    typer.echo(f"evaluation in {out} ({summary['seconds']['total']:.0f} s)")


@app.command()
def report(
    evaluation: Annotated[Path, typer.Option(help="Evaluation directory.")] = Path(
        "results/evaluation"
    ),
    data: Annotated[
        Path | None,
        typer.Option(help="Campaign directory (for its counts and the event browser)."),
    ] = None,
    compared: Annotated[
        Path | None, typer.Option("--compare", help="Output of prcontact compare.")
    ] = None,
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Directory for the report.")
    ] = Path("results/report"),
    robot: Annotated[
        Path, typer.Option(help="Robot file of the campaign (its plant set is drawn).")
    ] = DEFAULT_ROBOT,
    closed_loop: Annotated[
        Path | None,
        typer.Option(help="A closed-loop test campaign (simulate --monitor): the first section."),
    ] = None,
) -> None:
    """Figures and the report (Markdown and a self-contained HTML page with the event
    browser)."""
    from prcontact.report.document import write_report

    sets = load_robot_sets(robot)
    files = write_report(
        evaluation, out, data, compared, sets.get("plant", sets.get("model")), closed_loop
    )
    typer.echo(f"report: {out / 'report.html'} ({len(files)} files)")


@app.command()
def compare(
    evaluation: Annotated[Path, typer.Option(help="Evaluation directory.")] = Path(
        "results/evaluation"
    ),
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Directory for the comparison.")
    ] = Path("results/compare"),
    n_jobs: Annotated[int, typer.Option(help="Worker processes; -1 for all cores.")] = -1,
) -> None:
    """Trade-off fronts of every decision policy, tuned and certified operating points."""
    from prcontact.pipeline.compare import compare as run_compare
    from prcontact.pipeline.summaries import ladder_lines
    from prcontact.safety.budgets import TARGET_EPS

    if n_jobs == 0 or n_jobs < -1:
        raise ConfigError(f"--n-jobs must be >= 1 or -1 (all cores), got {n_jobs}")
    result = run_compare(evaluation, out, n_jobs)
    for definition, group in result.comparison.groupby("definition"):
        typer.echo(f"--- {definition} danger: R_opt (%) at R_danger <= eps, in hindsight ---")
        view = group[group["configuration"].isin(["all", "worst"])].pivot_table(
            index="method", columns=["configuration", "eps"], values="R_opt"
        )
        typer.echo((100 * view).round(1).to_string())
    for frame, title in (
        (result.tuned, "tuned on the training configurations"),
        (result.certified, "certified (Learn-then-Test)"),
    ):
        if frame is None or frame.empty:
            continue
        frame = frame[
            frame["configuration"].isin(["all", "worst"]) & np.isclose(frame["eps"], TARGET_EPS)
        ]
        for definition, group in frame.groupby("definition"):
            typer.echo(f"--- {definition} danger: {title}, R_danger <= {TARGET_EPS:.1%} ---")
            typer.echo(
                group[["method", "configuration", "R_opt", "R_danger", "held"]].to_string(
                    index=False
                )
            )
    for line in ladder_lines(result.ladder):
        typer.echo(line)
    gaps = {d: max(c["max_gap"] for c in v.values()) for d, v in result.self_check.items()}
    typer.echo(f"temperature scaling self-check, largest front gap: {gaps}")
    chosen = result.recommended
    if chosen:
        typer.echo(
            f"monitor: t_low {chosen['t_low']}, t_high {chosen['t_high']}, deadline "
            f"{1e3 * chosen['deadline']:.0f} ms, fallback {chosen['fallback']} "
            f"({chosen['released_130ms']:.1%} of the contacts released within 130 ms, "
            f"{chosen['released_300ms']:.1%} within 300 ms, harmed {chosen['harmed']:.1%}; "
            f"no configuration over 0.5 % beyond a perfect classifier): {out / 'monitor.toml'}"
        )
    else:
        typer.echo("monitor thresholds: no grid point keeps every configuration within 0.5 %")
    typer.echo(f"written to {out}")


def _joint_mapping(topic: str, active: str, passive: str, imu_topic: str):
    from prcontact.monitor.replay import JointMapping

    names = {}
    for option, value in (("--active-joints", active), ("--passive-joints", passive)):
        names[option] = tuple(n.strip() for n in value.split(","))
        if len(names[option]) != 3 or not all(names[option]):
            raise ConfigError(f"{option} needs three joint names, got {value!r}")
    return JointMapping(topic, names["--active-joints"], names["--passive-joints"], imu_topic)


TopicOption = Annotated[str, typer.Option("--topic", help="The robot's JointState topic.")]
ActiveJointsOption = Annotated[
    str, typer.Option(help="Names of the three active joints, comma-separated.")
]
PassiveJointsOption = Annotated[
    str, typer.Option(help="Names of the three passive joints, comma-separated.")
]
ImuTopicOption = Annotated[str, typer.Option(help="The platform IMU's sensor_msgs/msg/Imu topic.")]
DomainOption = Annotated[int, typer.Option(help="DDS domain (ROS_DOMAIN_ID).")]
DdsConfigOption = Annotated[
    Path | None,
    typer.Option(help="Cyclone DDS configuration file (default: this machine's loopback only)."),
]
PriorityOption = Annotated[
    int,
    typer.Option(
        min=0,
        max=98,
        help="Real-time priority (Linux SCHED_FIFO, 1-98; its DDS threads one above): the "
        "machine's other work no longer delays the loop; needs root or an rtprio limit. "
        "0: ordinary scheduling.",
    ),
]


@monitor_app.command("live")
def monitor_live(
    models: Annotated[Path, typer.Option(help="Models directory (prcontact train --out).")] = (
        Path("results/models")
    ),
    config: Annotated[Path, typer.Option(help="Monitor configuration.")] = DEFAULT_MONITOR,
    robot: Annotated[Path, typer.Option(help="Robot file (its model set is used).")] = (
        DEFAULT_ROBOT
    ),
    stack: Annotated[Path, typer.Option(help="The stack's settings.")] = DEFAULT_STACK,
    scenario: Annotated[
        Path | None,
        typer.Option(
            help="Run a bench scenario's motion (its goal, speed, stiffness; the stack of "
            "--bench), as prcontact bench serve simulates it."
        ),
    ] = None,
    bench: Annotated[Path, typer.Option(help="Bench configuration (with --scenario).")] = (
        DEFAULT_BENCH
    ),
    domain: DomainOption = 0,
    dds_config: DdsConfigOption = None,
    priority: PriorityOption = 0,
    topic: TopicOption = "/joint_states",
    active_joints: ActiveJointsOption = "qa_1,qa_2,qa_3",
    passive_joints: PassiveJointsOption = "qp_1,qp_2,qp_3",
    imu_topic: ImuTopicOption = "/imu",
    max_gap_ms: Annotated[
        float,
        typer.Option(
            help="The watchdog: longest time between two measurements (ms); 0: not checked "
            "(a bench in lockstep)."
        ),
    ] = 3.0,
    record: Annotated[
        Path | None,
        typer.Option(help="Record the session as a ROS 2 bag (.mcap), its decisions beside it."),
    ] = None,
    ticks: Annotated[int | None, typer.Option(help="Stop after this many measurements.")] = None,
    idle: Annotated[
        float | None, typer.Option(help="Stop after this long without a measurement (s).")
    ] = None,
) -> None:
    """Run the contact monitor live on a robot's ROS 2 topics over DDS.

    It answers each sensor_msgs/msg/JointState with the motor torque command
    (/joint_commands) and its decision (/contact_monitor/decision); a measurement that is
    late, out of order or malformed latches the zero-g fallback with its reason.
    """
    from prcontact.control.config import load_stack
    from prcontact.monitor.config import load_monitor_config, require_model_files
    from prcontact.monitor.live import LiveMonitor
    from prcontact.monitor.monitor import ContactMonitor
    from prcontact.monitor.ros2 import Node

    mapping = _joint_mapping(topic, active_joints, passive_joints, imu_topic)
    monitor_config = load_monitor_config(config)
    require_model_files(models, monitor_config)
    params = load_robot(robot, "model")
    robot_stack = None
    if scenario is not None:
        from prcontact.sim.bench import scenario_stack
        from prcontact.sim.config import load_bench
        from prcontact.sim.scenario import load_scenario

        robot_stack = scenario_stack(load_scenario(scenario)[0], params, load_bench(bench))
    stack_config = robot_stack.config if robot_stack is not None else load_stack(stack)
    monitor = ContactMonitor.from_files(params, stack_config, models, monitor_config, robot_stack)
    node = Node(domain, dds_config, priority)
    gap = max_gap_ms / 1e3 if max_gap_ms > 0 else None
    live = LiveMonitor(monitor, node, mapping, gap, record)
    typer.echo(f"monitor live on DDS domain {domain}: {topic} -> /joint_commands", err=True)
    try:
        log = live.run(ticks, idle)
    except KeyboardInterrupt:
        log = live.log
    finally:
        live.close()
    columns = log.columns()
    decided = np.flatnonzero(columns["action"] != 0)
    typer.echo(f"{log.n} measurements answered")
    if len(decided):
        k = decided[0]
        detail = columns["detail"][k]
        typer.echo(
            f"first decision: {columns['action_name'][k]} ({columns['reason_name'][k]}) at "
            f"{columns['t'][k]:.3f} s" + (f": {detail}" if detail else "")
        )
    if record is not None:
        typer.echo(f"recorded {record} and {record.stem}_decisions.parquet")


@bench_app.command("serve")
def bench_serve(
    scenario: Annotated[
        Path, typer.Argument(help="Scenario file (TOML), see configs/scenarios/.")
    ] = DEFAULT_SCENARIO,
    robot: Annotated[Path, typer.Option(help="Robot file with model and plant sets.")] = (
        DEFAULT_ROBOT
    ),
    bench: Annotated[Path, typer.Option(help="Bench and stack configuration.")] = DEFAULT_BENCH,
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

    sets = _bench_sets(robot)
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


@monitor_app.command("replay")
def monitor_replay(
    log: Annotated[Path, typer.Argument(help="A 1 kHz log (.parquet) or a ROS 2 bag (.mcap).")],
    models: Annotated[Path, typer.Option(help="Models directory (prcontact train --out).")] = (
        Path("results/models")
    ),
    config: Annotated[Path, typer.Option(help="Monitor configuration.")] = DEFAULT_MONITOR,
    robot: Annotated[Path, typer.Option(help="Robot file (its model set is used).")] = (
        DEFAULT_ROBOT
    ),
    stack: Annotated[Path, typer.Option(help="The stack's settings.")] = DEFAULT_STACK,
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Output directory.")
    ] = Path("results/replay"),
    topic: Annotated[str, typer.Option(help="JointState topic of an MCAP bag.")] = (
        "/joint_states"
    ),
    active_joints: Annotated[
        str, typer.Option(help="Names of the three active joints in the bag, comma-separated.")
    ] = "qa_1,qa_2,qa_3",
    passive_joints: Annotated[
        str, typer.Option(help="Names of the three passive joints in the bag, comma-separated.")
    ] = "qp_1,qp_2,qp_3",
    imu_topic: Annotated[
        str, typer.Option(help="The platform IMU's sensor_msgs/msg/Imu topic of an MCAP bag.")
    ] = "/imu",
) -> None:
    """Stream a recorded log through the contact monitor; write its decisions and a figure.

    If the log comes from prcontact simulate-one --monitor, the decisions it recorded
    (<name>_decisions.parquet beside it) are compared with the replayed ones.
    """
    from prcontact.pipeline.replay import replay_log

    mapping = _joint_mapping(topic, active_joints, passive_joints, imu_topic)
    result = replay_log(log, models, config, robot, stack, out, mapping)
    typer.echo(
        f"{result.ticks} ticks in {result.seconds:.2f} s "
        f"({1e6 * result.seconds / max(result.ticks, 1):.1f} us per tick)"
    )
    k = result.first_decision
    if k is not None:
        columns = result.decisions
        chain = columns["chain"][k]
        detail = columns["detail"][k]
        typer.echo(
            f"first decision: {columns['action_name'][k]} ({columns['reason_name'][k]}) at "
            f"{columns['t'][k]:.3f} s, chain {chain + 1 if chain >= 0 else '-'}"
            + (f": {detail}" if detail else "")
        )
    else:
        typer.echo("no decision: no contact detected")
    if result.recorded is not None:
        typer.echo(
            f"same decisions as recorded in {result.recorded.name}: "
            f"{'yes' if result.same else 'NO'}"
        )
    wrote = result.written.name
    if result.figure is None:
        typer.echo(
            f"no figure ({result.missing} is not installed: pip install 'prcontact[report]')"
        )
    else:
        wrote += " and .png"
    typer.echo(f"wrote {wrote} in {out}")


@dataset_app.command("summary")
def dataset_summary(
    directory: Annotated[Path, typer.Argument(help="Campaign output directory.")],
    figure: Annotated[
        Path | None, typer.Option(help="Figure file (default DIRECTORY/summary.png).")
    ] = None,
) -> None:
    """Counts per configuration, case and class, and figures of the force distributions."""
    from prcontact.data.store import load_dataset
    from prcontact.report.dataset_figures import counts, save_summary_figure

    data = load_dataset(directory)
    typer.echo(counts(data).to_string())
    path = save_summary_figure(data, figure or directory / "summary.png")
    typer.echo(f"figure: {path}")


@app.command()
def reproduce(
    config: ConfigOption = DEFAULT_ROBOT,
    bench: Annotated[Path, typer.Option(help="Bench and stack configuration.")] = DEFAULT_BENCH,
    scenarios: Annotated[
        Path, typer.Option(help="Directory of scenario files to run on the bench.")
    ] = DEFAULT_SCENARIO.parent,
    campaign: Annotated[Path, typer.Option(help="Campaign file (TOML).")] = DEFAULT_CAMPAIGN,
    test_campaign: Annotated[
        Path,
        typer.Option(
            help="Campaign file of the closed-loop test (configurations the campaign does "
            "not have)."
        ),
    ] = CONFIGS / "test_campaign.toml",
    out: Annotated[
        Path, typer.Option(callback=_output_directory, help="Output directory.")
    ] = Path("results"),
    n_jobs: Annotated[int, typer.Option(help="Worker processes; -1 for all cores.")] = -1,
    quick: Annotated[bool, typer.Option(help="The quick campaign (smoke runs).")] = False,
    grid: GridOption = "small",
    monitor_config: Annotated[
        Path, typer.Option(help="Contact monitor configuration.")
    ] = DEFAULT_MONITOR,
    cv_blocks: CvBlocksOption = 4,
    draws: DrawsOption = 3,
    analyses: Annotated[
        bool,
        typer.Option(
            help="Also the analyses beyond the main job (make analyses): the learning "
            "curve, the feature ablation and every decision-policy family's fronts, tuned "
            "and certified points (with the out-of-fold predictions they are tuned on)."
        ),
    ] = False,
) -> None:
    """Run the main job on the default configuration.

    So far: the robot model at its home pose (x = 0) for the model and the plant
    parameter sets, printed, written to OUT/home_pose.json and drawn to OUT/robot_home.png;
    then the example scenarios of configs/scenarios/ on the simulated bench, each with its
    log, figure and summary in OUT/scenarios/; then the campaign into the contact
    dataset in OUT/campaign/ (resumed if interrupted), with its summary figure and
    realism figures; then the classifiers (OUT/models/), their evaluation on held-out
    blocks of configurations (or configurations, for a campaign of few) with the
    dangerous-reaction analysis (OUT/evaluation/), the monitor's settings tuned on the
    person's outcome (OUT/compare/; with --analyses also the trade-off fronts of every
    decision-policy family, the learning curve and the feature ablation); then the
    closed-loop test: the test campaign with the monitor just made (OUT/models/,
    OUT/compare/monitor.toml) deciding live in every run, and what happened to the people
    (OUT/closed_loop/outcome.csv), again with the networks of each further training draw
    (OUT/closed_loop/draws.csv); then the real robot's published protocols replayed
    (OUT/real_robot/, configs/icra2023.toml and iros2023.toml); then the report
    (OUT/report/report.html); last, the example scenarios again with the contact monitor
    deciding, each replayed from its log (OUT/monitor/).
    """
    from prcontact.pipeline.reproduce import reproduce as run_reproduce

    run_reproduce(
        config,
        bench,
        scenarios,
        campaign,
        test_campaign,
        out,
        _training(grid, n_jobs, None, cv_blocks, draws),
        monitor_config,
        quick,
        typer.echo,
        analyses,
        (CONFIGS / "icra2023.toml", CONFIGS / "iros2023.toml"),
    )


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit code (2 for bad arguments or bad input files).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code.
    """
    command = typer.main.get_command(app)
    try:
        result = command.main(args=argv, prog_name="prcontact", standalone_mode=False)
    except typer.TyperException as e:  # bad usage: unknown option, bad value, missing arg
        message = e.format_message() if hasattr(e, "format_message") else str(e)
        ctx = getattr(e, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        print(f"prcontact: error: {' '.join(message.split())}{hint}", file=sys.stderr)
        return int(getattr(e, "exit_code", 2) or 2)
    except PrcontactError as e:  # bad input: config file, unreachable pose, ...
        print(f"prcontact: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:  # an optional package this command needs
        package = (e.name or "").partition(".")[0]
        extra = EXTRAS.get(package)
        if extra is None:
            raise
        print(
            f"prcontact: error: this command needs {package}, which is not installed; "
            f"pip install 'prcontact[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print("prcontact: interrupted", file=sys.stderr)
        return 130
    return result if isinstance(result, int) else 0


if __name__ == "__main__":
    sys.exit(main())
