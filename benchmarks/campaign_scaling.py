"""How a campaign's time scales with its workers.

Run: ``.venv/bin/python benchmarks/campaign_scaling.py [--events 48] [--workers 1 2]``.
Runs the same first events of the default campaign (counterfactual branches included)
into a fresh directory with each number of joblib workers and prints the wall time, the
events per second and the speed-up over one worker. The same figure decides how many
Dask workers (``prcontact simulate --scheduler``) a campaign is worth: events are
independent, so the speed-up is bounded by the cores and by the slowest event.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from pathlib import Path

from prcontact.sim.campaign import load_campaign
from prcontact.sim.runner import run_campaign

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=48)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, os.cpu_count() or 1])
    args = parser.parse_args()
    default = load_campaign(CONFIGS / "campaign.toml")
    per_configuration = (len(default.collisions) + len(default.clampings)) * default.repetitions
    count = -(-args.events // per_configuration)
    # the default campaign with its first configurations only (a workspace draw's prefix)
    text = (CONFIGS / "campaign.toml").read_text()
    text = re.sub(r"(?m)^count = \d+", f"count = {count}", text)
    text = re.sub(
        r'(?m)^(robot|bench) = "([^"]+)"', lambda m: f'{m[1]} = "{CONFIGS / m[2]}"', text
    )
    base = None
    print(f"machine: {os.cpu_count()} cores")
    for workers in args.workers:
        with tempfile.TemporaryDirectory() as tmp:
            campaign = Path(tmp) / "campaign.toml"
            campaign.write_text(text)
            t0 = time.perf_counter()
            manifest = run_campaign(campaign, Path(tmp) / "out", n_jobs=workers, progress=False)
            wall = time.perf_counter() - t0
        events = manifest["tables"]["events"]["rows"]
        base = base or wall
        print(
            f"  {workers:2d} workers: {events} events in {wall:6.1f} s, "
            f"{events / wall:5.2f} events/s, speed-up {base / wall:4.2f}x"
        )


if __name__ == "__main__":
    main()
