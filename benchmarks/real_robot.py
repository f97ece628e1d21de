"""The real robot's published experiments replayed on the bench, figure beside figure.

Run: ``.venv/bin/python benchmarks/real_robot.py [--out results/real_robot] [--jobs J]
[--models results/models]``. It runs (or resumes) the campaigns of two protocols into
``OUT/<name>`` and prints each published figure (``docs/sources.md``) beside the bench's:

- ``configs/icra2023.toml`` (ICRA 2023): collisions and clampings at 0.4-0.9 m/s, the
  momentum observer, zero-g as the reaction. Detection within 9-58 ms of the first
  contact; the force estimation error about 5 N.
- ``configs/iros2023.toml`` (IROS 2023, the seed's predecessor): 0.05-0.42 m/s, the
  retraction along the estimated force and the opening by the platform's rotation, each
  started at detection for the true contact type (a classifier that is right). Every
  contact terminated within 130 ms; the peak force 70 N at 0.37 m/s; with ``--models``
  (the classifiers of ``make reproduce``, trained on the default campaign), collision vs
  clamping 80 % (80.1 / 85.1 % per class) and the clamped chain 91.8 / 95.6 / 98.7 %.

"Terminated" is the contact force falling below the release level and staying there; the
bench measures it from the detection (``release_time`` of the reaction's branch). Where
the bench differs from the real robot by more than 20 %, the issue notes say why. The
figures also go to ``OUT/real_robot.json`` (written atomically).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from prcontact.control.reactions import FALLBACK, OPENINGS, RETRACTION
from prcontact.data.store import load_dataset
from prcontact.io import write_json
from prcontact.robot import load_robot
from prcontact.sim.realism import observer_error
from prcontact.sim.runner import load_inputs, run_campaign

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "src" / "prcontact" / "configs"


def at_detection(data, reaction_of) -> pd.DataFrame:
    """Per detected contact, the branch started at detection of the reaction
    ``reaction_of(event)`` names: its release time and its peak force, with the peak
    force before the detection."""
    cf = data.counterfactuals
    cf = cf[(cf["decision"] == 0) & (cf["failure"].astype(str) == "")]
    events = data.events[data.events["detected"]].set_index("event_id")
    samples = data.samples
    before = samples[~samples["after_detection"]].groupby("event_id")["contact_force"].max()
    rows = []
    for event, e in events.iterrows():
        reaction = reaction_of(e)
        branch = cf[(cf["event_id"] == event) & (cf["reaction"] == reaction)]
        if branch.empty:
            continue
        b = branch.iloc[0]
        rows.append(
            {
                "event_id": event,
                "contact_type": e["contact_type"],
                "speed": e["speed"],
                "release": b["release_time"],
                "peak": max(float(b["peak_force"]), float(before.get(event, 0.0))),
            }
        )
    return pd.DataFrame(rows)


def icra(out: Path, jobs: int) -> dict:
    run_campaign(CONFIGS / "icra2023.toml", out / "icra2023", n_jobs=jobs, progress=False)
    data = load_dataset(out / "icra2023")
    e = data.events
    touched = e[e["t_first_contact"].notna()]
    delay = 1e3 * touched.loc[touched["detected"], "detection_delay"]
    print(f"ICRA 2023 protocol ({len(e)} runs, 0.4-0.9 m/s, zero-g):")
    print(
        f"  detection from the first contact: real 9-58 ms; bench {delay.min():.0f}-"
        f"{delay.max():.0f} ms (median {delay.median():.0f}, 5-95 % {delay.quantile(0.05):.0f}"
        f"-{delay.quantile(0.95):.0f} ms), {int((~touched['detected']).sum())} of "
        f"{len(touched)} contacts not detected"
    )
    errors = observer_error(e, data.samples)
    for kind, figures in errors.items():
        print(
            f"  force estimation error ({kind}): real about 5 N; bench RMS "
            f"{figures['force_rms_N']:.1f} N over {figures['samples']} samples"
        )
    zero_g = at_detection(data, lambda event: FALLBACK)
    shares = np.mean(zero_g["release"].fillna(np.inf) <= 0.13)
    print(f"  zero-g at detection releases {shares:.0%} of detected contacts within 130 ms")
    return {
        "runs": len(e),
        "detection_ms": {
            "real": [9, 58],
            "min": float(delay.min()),
            "median": float(delay.median()),
            "p95": float(delay.quantile(0.95)),
            "max": float(delay.max()),
            "not_detected": int((~touched["detected"]).sum()),
            "touched": len(touched),
        },
        "estimation_error_rms_N": {k: v["force_rms_N"] for k, v in errors.items()},
        "zero_g_released_130ms": float(shares),
    }


def iros_reaction(event) -> str:
    if event["contact_type"] == "collision":
        return RETRACTION
    return OPENINGS[int(event["chain"])]


def iros(out: Path, jobs: int, models: Path | None) -> dict:
    run_campaign(CONFIGS / "iros2023.toml", out / "iros2023", n_jobs=jobs, progress=False)
    data = load_dataset(out / "iros2023")
    e = data.events
    print(f"IROS 2023 protocol ({len(e)} runs, 0.05-0.42 m/s, force retraction, rotation):")
    reacted = at_detection(data, iros_reaction)
    figures: dict = {"runs": len(e), "terminated_130ms": {}}
    for kind, g in reacted.groupby("contact_type"):
        release = 1e3 * g["release"]
        figures["terminated_130ms"][kind] = float(np.mean(release.fillna(np.inf) <= 130))
        print(
            f"  {kind}: terminated within 130 ms of detection: real all; bench "
            f"{np.mean(release.fillna(np.inf) <= 130):.0%} of {len(g)} (median "
            f"{release.median():.0f} ms, max {release.max():.0f} ms, never "
            f"{int(release.isna().sum())})"
        )
    fast = reacted[(reacted["contact_type"] == "collision") & reacted["speed"].between(0.33, 0.42)]
    print(
        f"  peak force of collisions at 0.33-0.42 m/s: real 70 N at 0.37 m/s; bench median "
        f"{fast['peak'].median():.0f} N, max {fast['peak'].max():.0f} N ({len(fast)} contacts)"
    )
    figures["peak_force_N_0.33_0.42_m_s"] = {
        "real": 70.0,
        "median": float(fast["peak"].median()),
        "max": float(fast["peak"].max()),
    }
    if models is None:
        return figures
    from prcontact.learn.evaluate import TrainingConfig
    from prcontact.pipeline.evaluation import evaluate

    inputs = load_inputs(CONFIGS / "iros2023.toml")
    summary = evaluate(
        out / "iros2023",
        load_robot(CONFIGS / "imes_3rrr.toml", "model"),
        TrainingConfig(),
        out / "iros2023_evaluation",
        inputs.bench.stack.reactions,
        models=models,
        progress=False,
    )
    acc = summary["accuracy"]["all"]
    chain = [acc["chain_confusion"][j][j] for j in range(3)]
    print(
        f"  collision vs clamping: real 80 % (80.1 / 85.1 %); bench "
        f"{acc['balanced']:.1%} ({acc['collision']:.1%} / {acc['clamping']:.1%})"
    )
    print(
        "  clamped chain: real 91.8 / 95.6 / 98.7 %; bench "
        + " / ".join(f"{c:.1%}" for c in chain)
    )
    figures["collision_vs_clamping"] = {
        "real": [0.801, 0.851],
        "collision": acc["collision"],
        "clamping": acc["clamping"],
    }
    figures["clamped_chain"] = {"real": [0.918, 0.956, 0.987], "bench": chain}
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "real_robot")
    parser.add_argument("--jobs", type=int, default=-1, help="worker processes (-1: all)")
    parser.add_argument("--models", type=Path, default=None, help="classifiers to score")
    args = parser.parse_args()
    models = args.models
    if models is None and (ROOT / "results" / "models" / "contact_type.json").is_file():
        models = ROOT / "results" / "models"
    figures = {"icra2023": icra(args.out, args.jobs)}
    figures["iros2023"] = iros(args.out, args.jobs, models)
    write_json(args.out / "real_robot.json", figures)


if __name__ == "__main__":
    main()
