"""False alarms of contact detection: contact-free motion on the randomised bench.

Run: ``.venv/bin/python benchmarks/false_alarms.py [--minutes M] [--jobs J]`` (default
60 simulated minutes on every core). Each simulated minute is one run of its own seed:
the bench draws that run's plant (masses, friction, stiction, cogging, sensor noise,
drive error: ``configs/bench.toml``, ``[randomization]``) as a campaign's runs do, and
the robot moves point to point between random poses of the workspace (``|x|, |y| <=
0.15 m``, ``|phi| <= 20 deg``), a new goal every second, at a peak speed drawn per motion from
0.1 to 1.5 m/s (SafePR's, T-RO 2026) with accelerations up to 10 m/s^2 and jerks up to
200 m/s^3 (five times the campaign's, so that the speed is reached within the
workspace), with no body in reach. Prints, for the stack's detector (the momentum
observer and the threshold ``eps`` of ``configs/stack.toml``) and for that threshold
scaled, the detections per hour (each rising edge of ``|F_ext_hat,i| > eps_i`` is one
false alarm), the share of ticks flagged, the hard-limit ticks, and the largest
``|F_ext_hat|`` per axis seen in free motion; and the speeds the motions reached.

With a campaign (``--campaign DIR``, default ``results/campaign`` where it exists), each
scaled threshold's price in delay too: when the robot would have detected the campaign's
contacts on its logged ``F_ext_hat`` (:func:`prcontact.data.detection.delays_at_threshold`;
the stack's own threshold reproduces the campaign's detections), from the true wrench's
sustained crossing of the stack's ``eps`` and from the first touch, and the contacts
missed within the log: the trade-off between false alarms and delay.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from prcontact.control.config import MotionLimits
from prcontact.robot.config import load_robot_sets
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.config import load_bench
from prcontact.sim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "src" / "prcontact" / "configs"
SECONDS = 60  # simulated seconds per run
MOTION = 1.0  # s per point-to-point motion (the longest here takes about 0.6 s)
# the detection threshold scaled: what a lower or higher eps would have flagged
SCALES = (0.5, 0.75, 1.0, 1.5, 2.0)


def one_minute(seed: int) -> dict:
    """One run of :data:`SECONDS` of contact-free motion: the largest ``|F_ext_hat|`` per
    axis over time, the stack's flags and the speeds reached."""
    sets = load_robot_sets(CONFIGS / "imes_3rrr.toml")
    bench = load_bench(CONFIGS / "bench.toml")
    scenario = Scenario(f"free_{seed}", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), seed=seed)
    loop = ClosedLoop(scenario, sets["model"], sets["plant"], bench)
    rng = np.random.default_rng(seed)
    dt = bench.stack.dt
    ticks, per_motion = round(SECONDS / dt), round(MOTION / dt)
    F = np.empty((ticks, 3))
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
        contact[k], hard[k] = out.contact, out.hard_limit
        speed[k] = np.hypot(out.xd_hat[0], out.xd_hat[1])
        commanded[k] = v
    return {
        "F": np.abs(F),
        "contact": contact,
        "hard": hard,
        "speed": speed,
        "commanded": commanded,
    }


def rising_edges(flags: np.ndarray) -> int:
    """How many times ``flags`` turns on."""
    return int(np.count_nonzero(flags[1:] & ~flags[:-1]) + flags[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=60, help="simulated minutes (runs)")
    parser.add_argument("--jobs", type=int, default=-1, help="worker processes (-1: all)")
    parser.add_argument(
        "--campaign", type=Path, default=ROOT / "results" / "campaign", help="its delays"
    )
    args = parser.parse_args()
    eps = np.array(load_bench(CONFIGS / "bench.toml").stack.detection.threshold)
    t0 = time.perf_counter()
    runs = Parallel(n_jobs=args.jobs)(delayed(one_minute)(seed) for seed in range(args.minutes))
    wall = time.perf_counter() - t0
    hours = args.minutes / 60.0
    contact = np.concatenate([r["contact"] for r in runs])
    F = np.concatenate([r["F"] for r in runs])
    speed = np.concatenate([r["speed"] for r in runs])
    print(
        f"{args.minutes} simulated minutes of contact-free motion ({len(contact)} ticks, "
        f"{args.minutes} randomised plants) in {wall:.0f} s on {os.cpu_count()} cores"
    )
    print(
        f"speed of the platform (|xd_hat|): p50 {np.median(speed):.2f} m/s, p99 "
        f"{np.percentile(speed, 99):.2f} m/s, max {speed.max():.2f} m/s"
    )
    print("momentum observer (the stack's), detections per hour by threshold:")
    for scale in SCALES:
        flagged = [(r["F"] > scale * eps).any(axis=1) for r in runs]
        alarms = sum(rising_edges(f) for f in flagged)
        share = np.mean(np.concatenate(flagged))
        print(
            f"  eps x {scale:<4} = [{', '.join(f'{e:.1f}' for e in scale * eps)}]: "
            f"{alarms / hours:8.1f} per hour, {100 * share:.3f} % of ticks flagged"
        )
    # where the stack's alarms start, by the peak speed of the motion under way
    print("  the stack's alarms (eps x 1) by the motion's peak speed:")
    for low, high in ((0.1, 0.45), (0.45, 0.9), (0.9, 1.5)):
        alarms, seconds = 0, 0.0
        for r in runs:
            flags, v = r["contact"], r["commanded"]
            starts = np.flatnonzero(flags & ~np.concatenate([[False], flags[:-1]]))
            alarms += int(np.count_nonzero((v[starts] > low) & (v[starts] <= high)))
            seconds += np.count_nonzero((v > low) & (v <= high)) * 1e-3
        rate = alarms / (seconds / 3600.0)
        print(f"    {low:.2f}-{high:.2f} m/s: {rate:7.1f} per hour of such motion")
    stack_alarms = sum(rising_edges(r["contact"]) for r in runs)
    print(f"  the stack's own flag (eps x 1): {stack_alarms / hours:.1f} per hour")
    print(f"  hard-limit ticks: {int(sum(r['hard'].sum() for r in runs))}")
    largest = F.max(axis=0)
    p999 = np.percentile(F, 99.9, axis=0)
    print(
        f"  largest |F_ext_hat| in free motion: {largest[0]:.1f} N, {largest[1]:.1f} N, "
        f"{largest[2]:.2f} N m (p99.9 {p999[0]:.1f} N, {p999[1]:.1f} N, {p999[2]:.2f} N m)"
    )
    if (args.campaign / "manifest.json").is_file():
        delays(args.campaign, eps)


def delays(campaign: Path, eps: np.ndarray) -> None:
    """Each scaled threshold's detection delays on a campaign's logs."""
    from prcontact.data.detection import delays_at_threshold
    from prcontact.data.store import load_dataset

    data = load_dataset(campaign)
    events = data.events
    tables = {s: delays_at_threshold(events, data.samples, s * eps, eps) for s in SCALES}
    own = tables[1.0]["t_detection"]
    logged = events.set_index("event_id")
    logged = logged["t_detection"].where(logged["detected"])
    same = np.isclose(own, logged, rtol=0, atol=1e-9) | (own.isna() & logged.isna())
    print(
        f"detection delays on {campaign} ({len(events)} runs), from the logged F_ext_hat; "
        f"the stack's threshold reproduces {int(same.sum())} of {len(events)} logged "
        "detections; delays from the true wrench's sustained crossing of eps (and from "
        "the first touch), median / p95, ms:"
    )
    for scale, table in tables.items():
        parts = []
        for kind, g in table.groupby("contact_type"):
            crossed = g["from_crossing"].dropna()
            touched = g["from_contact"].dropna()
            parts.append(
                f"{kind} {1e3 * crossed.median():.0f} / {1e3 * crossed.quantile(0.95):.0f} "
                f"({1e3 * touched.median():.0f}), missed {int(g['missed'].sum())}"
            )
        print(
            f"  eps x {scale:<4}: "
            + "; ".join(parts)
            + f"; before the first touch {int(table['before_touch'].sum())}"
        )


if __name__ == "__main__":
    main()
