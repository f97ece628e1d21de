"""What the commands share: the default configurations, the command groups, the
options and the checks of their values."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from prcontact.errors import ConfigError
from prcontact.robot import load_robot_sets

if TYPE_CHECKING:
    from prcontact.learn.config import TrainingConfig
    from prcontact.monitor.replay import JointMapping

# the default configurations ship inside the package (the repository's configs/ is a link
# to them), so the commands work from any directory
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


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


def output_directory(path: Path | None) -> Path | None:
    """The check of an output directory option: refuse, before any work, one that is a
    file or lies under one.

    Parameters
    ----------
    path : Path or None
        The option's value.

    Returns
    -------
    Path or None
        ``path``.

    Raises
    ------
    typer.BadParameter
        Naming the file in the way.
    """
    if path is None:
        return path
    for where in (path, *path.parents):
        try:
            if not where.exists():
                continue
        except OSError as e:  # a directory on the way this user may not enter
            raise typer.BadParameter(f"{path}: {e.strerror} at {where}") from None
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


# the options several commands share, declared once
ScenarioArgument = Annotated[
    Path, typer.Argument(help="Scenario file (TOML), see configs/scenarios/.")
]
BenchRobotOption = Annotated[Path, typer.Option(help="Robot file with model and plant sets.")]
ModelRobotOption = Annotated[Path, typer.Option(help="Robot file (its model set is used).")]
BenchOption = Annotated[Path, typer.Option(help="Bench and stack configuration.")]
StackOption = Annotated[Path, typer.Option(help="The stack's settings.")]
ModelsOption = Annotated[Path, typer.Option(help="Models directory (prcontact train --out).")]
FitsOption = Annotated[int, typer.Option(help="Parallel fits; -1 for all cores.")]
SchedulerOption = Annotated[str | None, typer.Option(help="Dask scheduler address.")]
ConfigOption = Annotated[Path, typer.Option("--config", "-c", help="Robot parameter file (TOML).")]


MonitorConfigOption = Annotated[Path, typer.Option(help="Monitor configuration (with --monitor).")]


SetOption = Annotated[
    str, typer.Option("--set", "-s", help="Parameter set in the file: model or plant.")
]


def bench_sets(robot: Path) -> dict:
    """The robot file's parameter sets, which the bench needs both of.

    Parameters
    ----------
    robot : Path
        The robot file.

    Returns
    -------
    dict
        Its ``model`` and ``plant`` sets (and any other).

    Raises
    ------
    ConfigError
        If one of the two is missing.
    """
    sets = load_robot_sets(robot)
    for name in ("model", "plant"):
        if name not in sets:
            raise ConfigError(f"{robot}: needs a '{name}' parameter set for the bench")
    return sets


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


def check_n_jobs(n_jobs: int) -> None:
    """Check ``--n-jobs``.

    Parameters
    ----------
    n_jobs : int
        Worker processes.

    Raises
    ------
    ConfigError
        Unless it is >= 1 or -1 (all cores).
    """
    if n_jobs == 0 or n_jobs < -1:
        raise ConfigError(f"--n-jobs must be >= 1 or -1 (all cores), got {n_jobs}")


def training_config(
    grid: str, n_jobs: int, scheduler: str | None, cv_blocks: int, draws: int = 1
) -> TrainingConfig:
    """The training's configuration from the commands' options, each checked.

    Parameters
    ----------
    grid : str
        ``--grid``.
    n_jobs : int
        ``--n-jobs``.
    scheduler : str or None
        ``--scheduler``.
    cv_blocks : int
        ``--cv-blocks``.
    draws : int
        ``--draws``.

    Returns
    -------
    TrainingConfig
        The configuration.

    Raises
    ------
    ConfigError
        Naming the option out of its range.
    """
    from prcontact.learn.config import GRIDS, TrainingConfig

    if grid not in GRIDS:
        raise ConfigError(f"unknown grid '{grid}'; choose one of: {', '.join(GRIDS)}")
    check_n_jobs(n_jobs)
    if cv_blocks < 0 or cv_blocks == 1:
        raise ConfigError(
            f"--cv-blocks must be 0 (one fold per configuration) or >= 2, got {cv_blocks}"
        )
    if draws < 1:
        raise ConfigError(f"--draws must be >= 1 (the trained models), got {draws}")
    return TrainingConfig(
        grid=grid, n_jobs=n_jobs, scheduler=scheduler, cv_blocks=cv_blocks, draws=draws
    )


def joint_mapping(topic: str, active: str, passive: str, imu_topic: str) -> JointMapping:
    """Where the robot's measurements are, from the commands' options.

    Parameters
    ----------
    topic : str
        ``--topic``.
    active, passive : str
        ``--active-joints``, ``--passive-joints``: three comma-separated names each.
    imu_topic : str
        ``--imu-topic``.

    Returns
    -------
    JointMapping
        The mapping.

    Raises
    ------
    ConfigError
        If a joint list does not hold three names.
    """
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
