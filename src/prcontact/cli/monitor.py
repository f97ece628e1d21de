"""The 1 kHz contact monitor: live over DDS (``monitor live``) and on recorded logs
(``monitor replay``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from prcontact.cli.base import (
    DEFAULT_BENCH,
    DEFAULT_MONITOR,
    DEFAULT_ROBOT,
    DEFAULT_STACK,
    ActiveJointsOption,
    DdsConfigOption,
    DomainOption,
    ImuTopicOption,
    ModelRobotOption,
    ModelsOption,
    PassiveJointsOption,
    PriorityOption,
    StackOption,
    TopicOption,
    joint_mapping,
    monitor_app,
    output_directory,
)
from prcontact.robot import load_robot


@monitor_app.command("live")
def monitor_live(
    models: ModelsOption = (Path("results/models")),
    config: Annotated[Path, typer.Option(help="Monitor configuration.")] = DEFAULT_MONITOR,
    robot: ModelRobotOption = DEFAULT_ROBOT,
    stack: StackOption = DEFAULT_STACK,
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

    mapping = joint_mapping(topic, active_joints, passive_joints, imu_topic)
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


@monitor_app.command("replay")
def monitor_replay(
    log: Annotated[Path, typer.Argument(help="A 1 kHz log (.parquet) or a ROS 2 bag (.mcap).")],
    models: ModelsOption = (Path("results/models")),
    config: Annotated[Path, typer.Option(help="Monitor configuration.")] = DEFAULT_MONITOR,
    robot: ModelRobotOption = DEFAULT_ROBOT,
    stack: StackOption = DEFAULT_STACK,
    out: Annotated[Path, typer.Option(callback=output_directory, help="Output directory.")] = Path(
        "results/replay"
    ),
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

    mapping = joint_mapping(topic, active_joints, passive_joints, imu_topic)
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
