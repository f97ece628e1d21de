"""The cost of a classified tick's decision: the outcome policy against the thresholds.

Run: ``.venv/bin/python benchmarks/outcome_policy.py [OUTCOME_MODEL]`` after
``make reproduce`` (default ``results/compare/outcome_model.json``). Prints the latency
of ``update`` (p50, p99, max over 10^4 ticks of random probabilities and states, one
core) of the outcome policy (its model on the four classes' rows, numpy) and of the
threshold and expected-harm policies; the monitor calls it on each classified tick until
it decides (with the default deadline of 0, on one tick per contact).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from prcontact.monitor.networks import TICK_STATE, load_model
from prcontact.monitor.policy import ExpectedHarmPolicy, OutcomePolicy, ThresholdPolicy

ROOT = Path(__file__).resolve().parents[1]
TICKS = 10_000


def timed(policy, rng: np.random.Generator) -> np.ndarray:
    """Latency of each ``update`` (us), a new contact every 100 ticks."""
    p = rng.uniform(0.0, 1.0, TICKS)
    chains = rng.dirichlet(np.ones(3), TICKS)
    states = rng.normal(0.0, 1.0, (TICKS, len(TICK_STATE)))
    states[:, 0] = np.abs(states[:, 0]) * 0.05
    out = np.empty(TICKS)
    for k in range(TICKS):
        if k % 100 == 0:
            policy.reset()
        t0 = time.perf_counter_ns()
        policy.update(p[k], chains[k], states[k])
        out[k] = (time.perf_counter_ns() - t0) / 1e3
    return out


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "results/compare/outcome_model.json"
    if not path.is_file():
        sys.exit(f"{path}: no outcome model; run make reproduce (or prcontact compare) first")
    rng = np.random.default_rng(0)
    harm = np.full((4, 4), 0.1)
    policies = {
        "threshold": ThresholdPolicy(0.5, 0.95, evidence=True),
        "expected harm": ExpectedHarmPolicy(harm, 10.0, evidence=True),
        "outcome": OutcomePolicy(load_model(path), 10.0, evidence=True),
    }
    print(f"update() latency over {TICKS} ticks, us (p50 / p99 / max)")
    for name, policy in policies.items():
        timed(policy, rng)  # warm up
        us = timed(policy, rng)
        p50, p99 = np.percentile(us, [50, 99])
        print(f"  {name:14s} {p50:7.1f} {p99:7.1f} {us.max():7.1f}")


if __name__ == "__main__":
    main()
