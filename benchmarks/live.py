"""The monitor live over DDS beside the bench as a robot, paced at wall-clock 1 kHz.

Run: ``.venv/bin/python benchmarks/live.py [MODELS_DIR] [--ticks N] [--pin]
[--priority P]`` after ``make reproduce`` (default ``results/models``, 10^5 ticks). The
bench serves a motion without contact (``prcontact.sim.serve``, paced) in this process;
``prcontact monitor live`` answers in a second one; both on the loopback configuration
(``configs/dds_loopback.xml``: 127.0.0.1, multicast off), so nothing leaves this machine.
Prints the measurement-to-command latency (the joint state published to its command
taken, on the bench's clock) p50, p99 and max, the periods without their command per
10^5 ticks, the drives' fallback, and what the monitor's watchdog decided; then the
machine's floor: how late a bare timer loop at the same scheduling wakes (measured first).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from prcontact.monitor.ros2 import Node, set_realtime_priority
from prcontact.robot.config import load_robot_sets
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.config import load_bench
from prcontact.sim.scenario import load_scenario
from prcontact.sim.serve import BenchServer, sleep_until

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def timer_floor(ticks: int, priority: int) -> str:
    """The machine's own floor: how late a bare 1 kHz loop (the bench's sleep, no work,
    no DDS) wakes, at the same scheduling."""
    if priority:
        set_realtime_priority(priority)
    late = np.empty(ticks)
    start = time.monotonic_ns()
    for k in range(ticks):
        target = start + (k + 1) * 1_000_000
        sleep_until(target)
        late[k] = (time.monotonic_ns() - target) / 1e3
    if priority:
        set_realtime_priority(0)
    p50, p99 = np.percentile(late, [50, 99])
    return (
        f"the machine's floor, a bare 1 kHz timer loop ({ticks} ticks): late p50 {p50:.1f} us,"
        f" p99 {p99:.1f} us, max {late.max():.0f} us; late over 500 us: "
        f"{np.sum(late > 500) * 1e5 / ticks:.1f} per 10^5 ticks"
    )


def start_monitor(core: int | None) -> None:
    """The monitor process's start: ordinary scheduling, pinned to ``core`` if given."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if core is not None:
        os.sched_setaffinity(0, {core})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="?", default="results/models")
    parser.add_argument("--ticks", type=int, default=100_000)
    parser.add_argument("--domain", type=int, default=90 + os.getpid() % 100)
    parser.add_argument(
        "--pin", action="store_true", help="the bench on the first core, the monitor on the last"
    )
    parser.add_argument(
        "--floor", type=int, default=30_000, help="ticks of the bare timer loop first (0: none)"
    )
    parser.add_argument(
        "--priority",
        type=int,
        default=0,
        help="both sides' real-time priority (SCHED_FIFO; prcontact monitor live --priority)",
    )
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0))
    floor = timer_floor(args.floor, args.priority) if args.floor else None
    with tempfile.TemporaryDirectory() as tmp:
        # back and forth over 5 cm, long enough for the ticks, no contact
        scenario = Path(tmp) / "live.toml"
        scenario.write_text(
            'name = "live"\nstart_xy = [0.0, 0.0]\nstart_phi_deg = 0.0\n'
            "goal_xy = [0.05, 0.0]\ngoal_phi_deg = 0.0\nspeed = 0.1\n"
            f"duration = {args.ticks / 1000 + 1.0}\nseed = 1\n"
        )
        sets = load_robot_sets(CONFIGS / "imes_3rrr.toml")
        spec, _ = load_scenario(scenario)
        loop = ClosedLoop(spec, sets["model"], sets["plant"], load_bench(CONFIGS / "bench.toml"))
        server = BenchServer(loop, Node(args.domain, priority=args.priority), paced=True)
        monitor = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "prcontact",
                "monitor",
                "live",
                "--models",
                args.models,
                "--scenario",
                str(scenario),
                "--domain",
                str(args.domain),
                "--idle",
                "2",
                "--priority",
                str(args.priority),
            ],
            stdout=subprocess.PIPE,
            text=True,
            # ordinary scheduling until its own --priority (not this thread's, inherited);
            # pinned from its start, so the DDS threads it makes stay on its core too
            preexec_fn=lambda: start_monitor(cores[-1] if args.pin else None),
        )
        if args.pin:
            os.sched_setaffinity(0, {cores[0]})
        server.wait_for_monitor(60.0)
        result = server.run(args.ticks)
        out, _ = monitor.communicate(timeout=120)
    latency = result.latency[np.isfinite(result.latency)] * 1e6
    p50, p99 = np.percentile(latency, [50, 99])
    pinned = f", bench on core {cores[0]}, monitor on core {cores[-1]}" if args.pin else ""
    if args.priority:
        pinned += f", real-time priority {args.priority}"
    print(f"paced 1 kHz over DDS (loopback), {result.ticks} ticks, {len(cores)} cores{pinned}")
    print(
        f"measurement to command: p50 {p50:.0f} us, p99 {p99:.0f} us, max {latency.max():.0f} us"
        f" (aim p99 <= 500 us); over 500 us: {np.mean(latency > 500) * 100:.2f} %"
    )
    print(f"missed periods: {result.missed * 1e5 / result.ticks:.1f} per 10^5 ticks")
    print(f"drives: {result.fallback or 'no fallback'}")
    print("monitor: " + " | ".join(out.strip().splitlines()))
    if floor:
        print(floor)


if __name__ == "__main__":
    main()
