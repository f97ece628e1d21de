"""False alarms and delays of contact detection, for every observer of the stack.

Run: ``.venv/bin/python benchmarks/false_alarms.py [--minutes M] [--jobs J] [--detectors
NAMES] [--campaign FILE]`` (default 60 simulated minutes on every core, every detector of
:data:`DETECTORS`, the default campaign).

**False alarms.** Each simulated minute is one run of its own seed: the bench draws that
run's plant (masses, friction, stiction, cogging, sensor noise, drive error:
``configs/bench.toml``, ``[randomization]``) as a campaign's runs do, and the robot moves
point to point between random poses of the workspace (``|x|, |y| <= 0.15 m``, ``|phi| <=
20 deg``), a new goal every second, at a peak speed drawn per motion from 0.1 to 1.5 m/s
(SafePR's, T-RO 2026) with accelerations up to 10 m/s^2 and jerks up to 200 m/s^3 (five
times the campaign's, so that the speed is reached within the workspace), with no body in
reach. Every detector (an observer of the stack, with or without the threshold's rise
with the reference's inertial force, ``detection.inertial_relative``) sees the same
minutes.
Printed per detector: the detections per hour (each rising edge of some ``|F_ext_hat,i|``
above ``s`` times its threshold is one false alarm) for the authors' threshold ``eps =
[10 N, 10 N, 1 N m]`` scaled by ``s``, the alarms by the motion's speed, the largest
``|F_ext_hat|`` per axis, and ``s_0``: the smallest scale with no false alarm in these
minutes (the largest ``|F_ext_hat,i|`` over its threshold seen), and the smallest such
scale of each axis apart.

**Delays.** Then the campaign's runs (its contacts, without the counterfactual branches)
with each detector, at ``eps``, at ``s_0 eps`` and with each axis at its own alarm-free
scale: the delay of the stack's detection from
the true wrench's sustained crossing of the reference threshold (the authors' ``eps``,
:data:`~prcontact.data.detection.REFERENCE_THRESHOLD`, for 5 ms) and from the first touch, and the
contacts whose true wrench crossed it that the detector missed
(:func:`prcontact.data.detection.detection_table`): the trade-off between false alarms and
delay.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.config import ImuObserverConfig, MotionLimits, ObserverConfig
from prcontact.data.detection import REFERENCE_THRESHOLD, detection_summary, detection_table
from prcontact.errors import PlantError
from prcontact.robot.config import load_robot_sets
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.campaign import catalogue
from prcontact.sim.config import BenchConfig, load_bench
from prcontact.sim.episode import run_event
from prcontact.sim.runner import load_inputs
from prcontact.sim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "src" / "prcontact" / "configs"
SECONDS = 60  # simulated seconds per run
MOTION = 1.0  # s per point-to-point motion (the longest here takes about 0.6 s)
# the detection threshold scaled: what a lower or higher eps would have flagged
SCALES = (0.75, 1.0, 1.5, 2.0)
INERTIAL = 0.2  # detection.inertial_relative of the detectors that use it
# the detectors compared: (observer, inertial_relative, inertial_time_constant); the
# stack's settings of each observer (configs/stack.toml), the momentum observer three
# times faster, and the threshold's rise low-passed as the momentum observer (50 ms) or
# as fast as the Kalman filter responds (15 ms): the stack's default detector, at the
# threshold scale it finds alarm-free
DETECTORS = {
    "momentum": (ObserverConfig(kind="momentum"), 0.0, 0.05),
    "momentum+inertial": (ObserverConfig(kind="momentum"), INERTIAL, 0.05),
    "momentum K_o 60": (ObserverConfig(kind="momentum", gain=(60.0, 60.0, 60.0)), 0.0, 0.05),
    "kalman": (ObserverConfig(kind="kalman"), 0.0, 0.05),
    "kalman+inertial": (ObserverConfig(kind="kalman"), INERTIAL, 0.05),
    "kalman+inertial 15 ms": (ObserverConfig(kind="kalman"), INERTIAL, 0.015),
    "sliding_mode": (ObserverConfig(kind="sliding_mode"), 0.0, 0.05),
    # the wrench from the dynamics with the platform IMU's acceleration (RA-L 2025), at
    # the stack's settings, with the threshold's rise, and with the wrench's low-pass at
    # 15 Hz instead of 30 Hz
    "imu": (ObserverConfig(kind="imu"), 0.0, 0.05),
    "imu+inertial": (ObserverConfig(kind="imu"), INERTIAL, 0.015),
    "imu 15 Hz": (
        ObserverConfig(kind="imu", imu=ImuObserverConfig(force_cutoff_hz=15.0)),
        0.0,
        0.05,
    ),
}
SAMPLE_COLUMNS = [
    "event_id",
    "t",
    *(f"F_ext_hat_{a}" for a in ("x", "y", "phi")),
    *(f"F_ext_true_{a}" for a in ("x", "y", "phi")),
]
EVENT_COLUMNS = [
    *("event_id", "contact_type", "case", "body_part", "speed"),
    *("t_first_contact", "t_detection", "detected"),
]


def with_detector(bench: BenchConfig, detector: tuple, scale=1.0) -> BenchConfig:
    """The bench with this detector in its stack, its threshold the authors' ``eps``
    scaled (by one factor, or one per axis)."""
    observer, inertial, time_constant = detector
    scales = np.broadcast_to(scale, 3)
    detection = dataclasses.replace(
        bench.stack.detection,
        threshold=tuple(float(f * e) for f, e in zip(scales, REFERENCE_THRESHOLD, strict=True)),
        inertial_relative=inertial,
        inertial_time_constant=time_constant,
    )
    stack = dataclasses.replace(bench.stack, observer=observer, detection=detection)
    return dataclasses.replace(bench, stack=stack)


def one_minute(seed: int, detector: tuple) -> dict:
    """One run of :data:`SECONDS` of contact-free motion: ``|F_ext_hat|`` and its ratio
    to the threshold per tick, the stack's flags and the speeds reached."""
    sets = load_robot_sets(CONFIGS / "imes_3rrr.toml")
    bench = with_detector(load_bench(CONFIGS / "bench.toml"), detector)
    scenario = Scenario(f"free_{seed}", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), seed=seed)
    loop = ClosedLoop(scenario, sets["model"], sets["plant"], bench)
    rng = np.random.default_rng(seed)
    dt = bench.stack.dt
    ticks, per_motion = round(SECONDS / dt), round(MOTION / dt)
    F, ratio, axis_ratio = np.empty((ticks, 3)), np.empty(ticks), np.zeros(3)
    contact, hard = np.empty(ticks, bool), np.empty(ticks, bool)
    speed, commanded = np.empty(ticks), np.empty(ticks)
    for k in range(ticks):
        if k % per_motion == 0:
            v = rng.uniform(0.1, 1.5)
            goal = [*rng.uniform(-0.15, 0.15, 2), np.radians(rng.uniform(-20.0, 20.0))]
            # accelerations that reach the speed within the workspace
            loop.stack.move_to(
                np.array(goal),
                MotionLimits((v, v, 2.0), (10.0, 10.0, 30.0), (200.0, 200.0, 600.0)),
            )
        out = loop.step()
        F[k] = out.F_ext_hat
        each = np.abs(out.F_ext_hat) / out.threshold
        ratio[k] = each.max()
        np.maximum(axis_ratio, each, out=axis_ratio)
        contact[k], hard[k] = out.contact, out.hard_limit
        speed[k] = np.hypot(out.xd_hat[0], out.xd_hat[1])
        commanded[k] = v
    return {
        "F": np.abs(F),
        "ratio": ratio,
        "axis_ratio": axis_ratio,
        "contact": contact,
        "hard": hard,
        "speed": speed,
        "commanded": commanded,
    }


def rising_edges(flags: np.ndarray) -> int:
    """How many times ``flags`` turns on."""
    return int(np.count_nonzero(flags[1:] & ~flags[:-1]) + flags[0])


def free_motion(name: str, runs: list[dict], hours: float) -> tuple[float, np.ndarray]:
    """Print one observer's false alarms; return ``s_0``, the smallest threshold scale
    without any, and the smallest such scale of each axis."""
    F = np.concatenate([r["F"] for r in runs])
    print(f"{name}: false alarms per hour by threshold")
    for scale in SCALES:
        alarms = sum(rising_edges(r["ratio"] > scale) for r in runs)
        print(f"  eps x {scale:<4}: {alarms / hours:8.1f} per hour")
    parts = []
    for low, high in ((0.1, 0.45), (0.45, 0.9), (0.9, 1.5)):
        alarms, seconds = 0, 0.0
        for r in runs:
            flags, v = r["contact"], r["commanded"]
            starts = np.flatnonzero(flags & ~np.concatenate([[False], flags[:-1]]))
            alarms += int(np.count_nonzero((v[starts] > low) & (v[starts] <= high)))
            seconds += np.count_nonzero((v > low) & (v <= high)) * 1e-3
        parts.append(f"{low:.2f}-{high:.2f} m/s {alarms / (seconds / 3600.0):.1f}")
    print(f"  at eps, per hour of motion at: {', '.join(parts)}")
    print(f"  hard-limit ticks: {int(sum(r['hard'].sum() for r in runs))}")
    largest = F.max(axis=0)
    p999 = np.percentile(F, 99.9, axis=0)
    print(
        f"  largest |F_ext_hat|: {largest[0]:.1f} N, {largest[1]:.1f} N, {largest[2]:.2f} N m "
        f"(p99.9 {p999[0]:.1f} N, {p999[1]:.1f} N, {p999[2]:.2f} N m)"
    )
    s0 = float(max(r["ratio"].max() for r in runs))
    per_axis = np.max([r["axis_ratio"] for r in runs], axis=0)
    print(
        f"  no false alarm from eps x {s0:.2f} on, or with each axis scaled apart from eps x "
        f"{np.round(per_axis, 2).tolist()}"
    )
    return s0, per_axis


def one_contact(run, model, plant, bench, config) -> tuple[dict, pd.DataFrame] | str:
    """A campaign run without its branches: its event row and its logged estimates, or
    why the plant's watchdogs stopped it."""
    try:
        result = run_event(run, model, plant, bench, config)
    except PlantError as e:
        return str(e)
    return {k: result.event[k] for k in EVENT_COLUMNS}, result.samples[SAMPLE_COLUMNS]


def contacts(name: str, detector: tuple, campaign: Path, alarm_free: tuple, jobs: int) -> None:
    """Print one detector's delays on the campaign's contacts, at ``eps``, ``s_0 eps`` and
    with each axis at its own alarm-free scale."""
    inputs = load_inputs(campaign)
    config = dataclasses.replace(
        inputs.config,
        counterfactuals=dataclasses.replace(inputs.config.counterfactuals, enabled=False),
    )
    print(
        f"{name}: delays on {campaign.name} from the true wrench's sustained crossing of "
        f"{list(REFERENCE_THRESHOLD)} (and from the first touch), median / p95 ms, "
        "contacts crossed but missed:"
    )
    for scale in (1.0, *alarm_free):
        bench = with_detector(inputs.bench, detector, scale)
        runs = catalogue(config, inputs.plant, bench)
        t0 = time.perf_counter()
        done = Parallel(n_jobs=jobs)(
            delayed(one_contact)(run, inputs.model, inputs.plant, bench, config) for run in runs
        )
        stopped = [d for d in done if isinstance(d, str)]
        done = [d for d in done if not isinstance(d, str)]
        events = pd.DataFrame([e for e, _ in done])
        samples = pd.concat([s for _, s in done], ignore_index=True)
        table = detection_table(events, samples)
        summary = detection_summary(table, "contact_type")
        parts = [
            f"{r.contact_type} {1e3 * r.from_crossing_p50:.0f} / {1e3 * r.from_crossing_p95:.0f} "
            f"({1e3 * r.from_contact_p50:.0f} / {1e3 * r.from_contact_p95:.0f}), "
            f"missed {r.missed} of {r.crossed}"
            for r in summary[summary["contact_type"] != "all"].itertuples()
        ]
        early = int((table["from_contact"] < 0).sum())
        shown = f"{scale:.2f}" if np.ndim(scale) == 0 else f"{np.round(scale, 2).tolist()}"
        print(
            f"  eps x {shown}: " + "; ".join(parts) + f"; before the first touch {early}"
            f" ({len(runs)} runs, {time.perf_counter() - t0:.0f} s)"
        )
        for why in stopped:
            print(f"    stopped by the plant's watchdogs: {why}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=60, help="simulated minutes (runs)")
    parser.add_argument("--jobs", type=int, default=-1, help="worker processes (-1: all)")
    parser.add_argument(
        "--detectors",
        default=",".join(DETECTORS),
        help=f"comma-separated, of: {', '.join(DETECTORS)}",
    )
    parser.add_argument(
        "--campaign", type=Path, default=CONFIGS / "campaign.toml", help="its contacts' delays"
    )
    parser.add_argument("--no-contacts", action="store_true", help="false alarms only")
    args = parser.parse_args()
    names = [n.strip() for n in args.detectors.split(",")]
    unknown = [n for n in names if n not in DETECTORS]
    if unknown:
        parser.error(f"unknown detectors {unknown}; choose from {', '.join(DETECTORS)}")
    eps = np.array(REFERENCE_THRESHOLD)
    hours = args.minutes / 60.0
    print(
        f"{args.minutes} simulated minutes of contact-free motion per detector "
        f"({args.minutes} randomised plants, {os.cpu_count()} cores), eps = {eps.tolist()}"
    )
    for name in names:
        t0 = time.perf_counter()
        runs = Parallel(n_jobs=args.jobs)(
            delayed(one_minute)(seed, DETECTORS[name]) for seed in range(args.minutes)
        )
        if name == names[0]:
            speed = np.concatenate([r["speed"] for r in runs])
            print(
                f"speed of the platform (|xd_hat|): p50 {np.median(speed):.2f} m/s, p99 "
                f"{np.percentile(speed, 99):.2f} m/s, max {speed.max():.2f} m/s"
            )
        alarm_free = free_motion(f"{name} ({time.perf_counter() - t0:.0f} s)", runs, hours)
        if not args.no_contacts:
            contacts(name, DETECTORS[name], args.campaign, alarm_free, args.jobs)


if __name__ == "__main__":
    main()
