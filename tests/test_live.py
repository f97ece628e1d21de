"""The monitor live over ROS 2's DDS and the bench as a robot on the network: the message
types, the watchdog, lockstep runs bit for bit as the closed loop, recorded sessions.

Every participant here uses the loopback configuration (127.0.0.1, multicast off) on a
domain of its own, so nothing leaves this machine and parallel runs do not meet.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from prcontact.cli import main
from prcontact.control.reactions import Action
from prcontact.errors import ConfigError, RealtimePriorityError, ServeError
from prcontact.monitor.live import LiveMonitor
from prcontact.monitor.monitor import MonitorReason
from prcontact.monitor.replay import DECISION_COLUMNS, measurements, replay, same_decisions
from prcontact.monitor.ros2 import (
    ContactDecision,
    DiagnosticStatus,
    Header,
    Imu,
    JointState,
    KeyValue,
    Node,
    Time,
    Vector3,
    Wrench,
    message_definition,
    ros_name,
    set_realtime_priority,
)
from prcontact.sim.bench import run_scenario, scenario_stack
from prcontact.sim.config import load_bench
from prcontact.sim.scenario import load_scenario
from prcontact.sim.serve import BenchServer

from conftest import EAGER, ROOT, monitor_for

# the robot and the small networks of the monitor's tests
BENCH = ROOT / "configs" / "bench.toml"
SCENARIOS = ROOT / "configs" / "scenarios"
_DOMAINS = itertools.count(100 + os.getpid() % 60 * 2)


def fresh_domain() -> int:
    """A DDS domain no other test (nor a parallel run, mostly) uses."""
    return next(_DOMAINS) % 230


MESSAGES = [
    JointState(Header(Time(3, 5), "base"), ["a", "bc"], [0.1, -2.0], [], [1.5]),
    JointState(),
    Imu(Header(Time(0, 999_999_999)), linear_acceleration=Vector3(1.0, -2.0, 9.81)),
    ContactDecision(
        Header(Time(1, 2)),
        3,
        12,
        -1,
        True,
        math.nan,
        0.25,
        [0.1, 0.2, 0.7],
        Wrench(Vector3(1.0, 2.0), Vector3(z=-0.5)),
        "time stamp jumped",
    ),
    DiagnosticStatus(2, "watchdog", "late", "", [KeyValue("reason", "TIMING")]),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_the_ros2_messages_round_trip_with_their_idl_names(msg):
    cls = type(msg)
    data = msg.serialize()
    assert data == msg.__idl__.serialize(msg)  # the binding's own CDR, byte for byte
    decoded = cls.deserialize(data)
    assert decoded.serialize() == data
    package, _, name = ros_name(cls).split("/")
    assert cls.__idl_typename__ == f"{package}::msg::dds_::{name}_"
    # a ROS 2 tool decodes it from the schema a bag stores
    schema = Schema(1, message_definition(cls).encode(), "ros2msg", ros_name(cls))
    ros = DecoderFactory().decoder_for("cdr", schema)(data)
    header = getattr(ros, "header", None)
    if header is not None:
        assert (header.stamp.sec, header.stamp.nanosec) == (
            msg.header.stamp.sec,
            msg.header.stamp.nanosec,
        )
    if cls is JointState:
        assert list(ros.name) == msg.name and list(ros.position) == msg.position
    if cls is ContactDecision:
        assert (
            ros.reason == 12 and ros.wrench.torque.z == -0.5 and list(ros.p_chain) == msg.p_chain
        )


def joint_state(ns: int, names=("qa_1", "qa_2", "qa_3", "qp_1", "qp_2", "qp_3"), m=None):
    qa, qp, tau = (m.qa, m.qp, m.tau_a) if m is not None else ([0.0] * 3, [1.0] * 3, [0.0] * 3)
    return JointState(Header(Time.from_ns(ns)), list(names), [*qa, *qp][: len(names)], [], [*tau])


@pytest.fixture(scope="module")
def node():
    return Node(fresh_domain())


@pytest.fixture(scope="module")
def clamping_ticks():
    """The first measurements of the clamping scenario, from its plant."""
    from prcontact.robot.config import load_robot_sets
    from prcontact.sim.bench import ClosedLoop

    sets_ = load_robot_sets(ROOT / "configs" / "imes_3rrr.toml")
    spec, _ = load_scenario(SCENARIOS / "clamping_chain1.toml")
    loop = ClosedLoop(spec, sets_["model"], sets_["plant"], load_bench(BENCH))
    ticks = []
    for _ in range(20):
        ticks.append(loop.plant.measure())
        loop.plant.apply(np.zeros(3))
    return ticks


def live_for(sets, models, node, max_gap=0.003, record=None):
    spec, _ = load_scenario(SCENARIOS / "clamping_chain1.toml")
    stack = scenario_stack(spec, sets["model"], load_bench(BENCH))
    return LiveMonitor(
        monitor_for(sets, models, EAGER, stack), node, max_gap=max_gap, record=record
    )


def answer_all(live, messages, ticks):
    """Each (message, arrival in ns) answered after its tick's IMU sample (delivered at
    once: the reader is in this process); the decisions' reasons."""
    imu = live.node.writer("/imu", Imu)
    reasons = []
    for (msg, arrival), m in zip(messages, ticks, strict=True):
        a_x, a_y, omega = m.imu.tolist()
        header = Header(msg.header.stamp)
        imu.write(
            Imu(header, linear_acceleration=Vector3(a_x, a_y), angular_velocity=Vector3(z=omega))
        )
        reasons.append(live.answer(msg, arrival).reason)
    return reasons


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("malformed", r"malformed /joint_states: no joint \['qp_3'\]"),
        ("late", r"measurement arrived 5.000 ms after the last one \(at most 3.000 ms"),
        ("out_of_order", r"out of order: stamp 1000000 ns is not after 2000000 ns"),
    ],
)
def test_a_malformed_late_or_out_of_order_measurement_latches_the_fallback(
    sets,
    models,
    node,
    clamping_ticks,
    case,
    match,
):
    live = live_for(sets, models, node)
    ms = 1_000_000
    good = [(joint_state(k * ms, m=clamping_ticks[k]), k * ms) for k in range(3)]
    bad = {
        "malformed": (joint_state(3 * ms, ("qa_1", "qa_2", "qa_3", "qp_1", "qp_2")), 3 * ms),
        "late": (joint_state(3 * ms, m=clamping_ticks[3]), 7 * ms),
        "out_of_order": (joint_state(1 * ms, m=clamping_ticks[3]), 3 * ms),
    }[case]
    after = (joint_state(4 * ms, m=clamping_ticks[4]), 4 * ms)
    reasons = answer_all(live, [*good, bad, after], clamping_ticks[:5])
    assert all(r < 10 for r in reasons[:3])
    expected = MonitorReason.OUT_OF_RANGE if case == "malformed" else MonitorReason.TIMING
    assert reasons[3:] == [expected, expected]  # latched
    columns = live.log.columns()
    assert columns["action"][3] == Action.ZERO_G and not columns["tau_cmd_1"][3:].any()
    assert re.search(match, columns["detail"][3])


def test_no_measurement_within_the_gap_latches_the_fallback(sets, models, node, clamping_ticks):
    live = live_for(sets, models, node)
    answer_all(
        live, [(joint_state(0, m=clamping_ticks[0]), time.monotonic_ns())], clamping_ticks[:1]
    )
    log = live.run(idle=0.05).columns()  # nothing more comes
    assert list(log["reason_name"]) == ["NOMINAL", "TIMING"]
    assert log["detail"][1].startswith("no measurement for ")


def test_a_recorded_live_session_replays_with_the_same_decisions(
    sets,
    models,
    node,
    clamping_ticks,
    tmp_path,
):
    bag = tmp_path / "session.mcap"
    live = live_for(sets, models, node, record=bag)
    ms = 1_000_000
    messages = [(joint_state(k * ms, m=clamping_ticks[k]), k * ms) for k in range(10)]
    messages[6] = (messages[6][0], 12 * ms)  # late: the watchdog latches
    answer_all(live, messages, clamping_ticks[:10])
    live.close()
    recorded = live.log.columns()
    assert recorded["reason_name"][6] == "TIMING"
    replayed = replay(monitor_for(sets, models, EAGER), measurements(bag)).columns()
    assert same_decisions(recorded, replayed)
    np.testing.assert_array_equal(recorded["F_ext_hat_x"], replayed["F_ext_hat_x"])
    assert list(recorded["detail"]) == list(replayed["detail"])


def test_paced_a_command_that_misses_its_period_is_not_waited_for(node):
    from prcontact.robot.config import load_robot_sets
    from prcontact.sim.bench import ClosedLoop

    sets_ = load_robot_sets(ROOT / "configs" / "imes_3rrr.toml")
    spec, _ = load_scenario(SCENARIOS / "platform_collision.toml")
    loop = ClosedLoop(spec, sets_["model"], sets_["plant"], load_bench(BENCH))
    for _ in range(5):  # the served ticks start at 5 ms
        loop.plant.measure()
        loop.plant.apply(np.zeros(3))
    commands = node.writer("/joint_commands", JointState)
    # a stale command of an earlier tick is never applied: the drives are not switched on
    server = BenchServer(loop, node, paced=True, wait=0.05)
    commands.write(JointState(Header(Time(0, 0)), ["qa_1", "qa_2", "qa_3"], [], [], [5.0] * 3))
    with pytest.raises(ServeError, match=r"no command for the first tick within 0\.05 s"):
        server.run(ticks=20)
    # the first tick's answer switches them on; a later period without its command is not
    # waited for: zero torque from then on, with the reason
    first = loop.plant.measure().t  # tick 0 again: the plant did not step
    server = BenchServer(loop, node, paced=True)
    commands.write(
        JointState(Header(Time.from_ns(round(first * 1e9))), ["qa_1"], [], [], [1.0, 2.0, 3.0])
    )
    result = server.run(ticks=20)
    np.testing.assert_array_equal(result.tau[0], [1.0, 2.0, 3.0])
    assert result.missed == 19 and np.isnan(result.latency[1:]).all()
    assert not result.tau[1:].any()
    assert result.fallback.startswith(f"tick 1 ({first + 0.001:.3f} s): no command within its")


@pytest.mark.parametrize("scenario", ["clamping_chain1", "platform_collision"])
def test_lockstep_over_dds_decides_bit_for_bit_as_the_closed_loop(
    sets,
    models,
    scenario,
    tmp_path,
    capsys,
):
    domain = fresh_domain()
    path = SCENARIOS / f"{scenario}.toml"
    bench = subprocess.Popen(
        [sys.executable, "-m", "prcontact", "bench", "serve", str(path), "--domain", str(domain)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    spec, _ = load_scenario(path)
    bench_config = load_bench(BENCH)
    stack = scenario_stack(spec, sets["model"], bench_config)
    bag = tmp_path / f"{scenario}.mcap"
    live = LiveMonitor(
        monitor_for(sets, models, EAGER, stack), Node(domain), max_gap=None, record=bag
    )
    n = round(spec.duration / stack.config.dt)
    try:
        log = live.run(ticks=n)
    finally:
        live.close()
        out, err = bench.communicate(timeout=120)
    assert bench.returncode == 0, err
    assert f"{n} ticks (lockstep), 0 missed periods" in out
    alone = run_scenario(
        spec,
        sets["model"],
        sets["plant"],
        bench_config,
        monitor=lambda stack: monitor_for(sets, models, EAGER, stack),
    )
    live_columns = log.columns()
    assert (live_columns["action"] != Action.NONE).any()  # the monitor reacted
    for column in DECISION_COLUMNS:  # the torques included, bit for bit
        np.testing.assert_array_equal(
            live_columns[column], alone.decisions[column].to_numpy(), err_msg=column
        )
    # the recorded session replays with the same decisions
    config = tmp_path / "eager.toml"
    config.write_text("[decision]\nt_low = 0.5\nt_high = 0.5\n")
    args = ["monitor", "replay", str(bag), "--models", str(models), "--config", str(config)]
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "replay")]) == 0
    assert (
        f"same decisions as recorded in {scenario}_decisions.parquet: yes"
        in capsys.readouterr().out
    )


def test_a_node_with_a_priority_runs_its_dds_threads_one_above_the_caller():
    """Cyclone DDS's threads (started with the domain) inherit the priority the caller has
    then: one above its own, so that a sample is delivered while the caller runs."""
    code = """
import os, threading
from prcontact.monitor.ros2 import Node
node = Node({domain}, priority=20)
me = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
others = set()
for tid in os.listdir("/proc/self/task"):
    if int(tid) != threading.get_native_id():
        stat = open(f"/proc/self/task/{tid}/stat").read().rpartition(")")[2].split()
        others.add((int(stat[38]), int(stat[37])))  # policy, rt_priority
print(me == (os.SCHED_FIFO, 20), (os.SCHED_FIFO, 21) in others, len(others))
"""
    code = code.replace("{domain}", str(fresh_domain()))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if "not allowed" in done.stderr:
        pytest.skip("this user may not use real-time priorities")
    assert done.returncode == 0, done.stderr
    caller_fifo, threads_above, n_threads = done.stdout.split()
    assert caller_fifo == "True" and threads_above == "True" and int(n_threads) > 0


def test_a_priority_the_system_refuses_is_a_clear_error(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(RealtimePriorityError, match=r"run as root, or allow it .* priority 0"):
        set_realtime_priority(50)
    with pytest.raises(RealtimePriorityError, match=r"1 to 99 .* not 100"):
        set_realtime_priority(100)
    with pytest.raises(RealtimePriorityError, match=r"1 to 98 .* not 99"):
        Node(fresh_domain(), priority=99)


def test_a_missing_or_broken_dds_configuration_is_named(tmp_path, capsys):
    with pytest.raises(ConfigError, match="no such Cyclone DDS configuration file"):
        Node(fresh_domain(), tmp_path / "none.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<CycloneDDS><Domain><General><NoSuchElement/></General></Domain>")
    with pytest.raises(ConfigError, match=r"broken\.xml: Cyclone DDS cannot open domain"):
        Node(fresh_domain(), broken)
    scenario = str(SCENARIOS / "platform_collision.toml")
    assert main(["bench", "serve", scenario, "--dds-config", str(broken)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("prcontact: error: ") and err.count("\n") == 1 and "broken.xml" in err


def test_a_node_that_cannot_open_its_domain_gives_back_the_callers_scheduling():
    code = """
import os
import prcontact.monitor.ros2 as ros2
def refuse(*_):
    raise KeyboardInterrupt
ros2.Domain = refuse
try:
    ros2.Node(0, priority=20)
except KeyboardInterrupt:
    print(os.sched_getscheduler(0) == os.SCHED_OTHER)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if "not allowed" in done.stderr:
        pytest.skip("this user may not use real-time priorities")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
