"""Report sections on the dataset: its events per configuration and case, and what
each reaction does to the contact force (the relief table)."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from prcontact.data.store import load_dataset
from prcontact.report.blocks import _Block
from prcontact.safety.relief import relief_table
from prcontact.sim.realism import OBSERVER_ERROR_AT, observer_error


def _relief(data) -> list[_Block]:
    margin = data.manifest["campaign"]["campaign"]["counterfactuals"]["margin"]
    blocks = [
        _Block("h2", "Relief: what each reaction does to the contact force"),
        _Block(
            "p",
            "Every counterfactual branch of the dataset, by true contact type, reaction and "
            "structure-opening variant. *Freed*: the contact force fell below the release "
            "level and stayed there for 20 ms. *Final below zero-g*: the final force is below "
            "that of the zero-g fallback's branch from the same instant, or both freed. "
            f"*Harmful*: the peak force exceeds the fallback branch's by more than {margin:g} N, "
            "or the ISO/TS 15066 limit, or the branch failed. *Raised*: the peak exceeds the "
            "force at the decision instant by the margin (part of it is the impact still "
            "developing, which no reaction can undo).",
        ),
    ]
    for title, at_detection in (("Started at detection", True), ("All decision instants", False)):
        table = relief_table(data.events, data.counterfactuals, margin, at_detection)
        rows = tuple(
            (
                str(r["contact_type"]),
                str(r["reaction"]),
                str(r["variant"]) or "-",
                str(int(r["branches"])),
                *(
                    f"{100 * r[c]:.1f} %"
                    for c in ("freed_0.3s", "freed_by_end", "final_below_zero_g")
                ),
                f"{r['median_final_over_decision']:.2f}",
                f"{r['median_impulse']:.2f}",
                *(
                    f"{100 * r[c]:.1f} %"
                    for c in ("raised_vs_decision", "harmful", "exceeds_iso_limit", "shortened")
                ),
                str(int(r["failed"])),
            )
            for _, r in table.iterrows()
        )
        blocks += [
            _Block("h3", title),
            _Block(
                "table",
                header=(
                    "contact",
                    "reaction",
                    "variant",
                    "branches",
                    "freed 0.3 s",
                    "freed by end",
                    "final below zero-g",
                    "final / decision force",
                    "impulse (N s)",
                    "raised",
                    "harmful",
                    "over ISO limit",
                    "shortened",
                    "failed",
                ),
                rows=rows,
            ),
        ]
    return blocks


def _realism(data) -> list[_Block]:
    errors = observer_error(data.events, data.samples)
    lo, hi = OBSERVER_ERROR_AT
    names = {
        "free_motion": "free motion (before the first touch)",
        "collision": f"collisions, {1000 * lo:.0f}-{1000 * hi:.0f} ms after the first touch",
        "clamping": f"clampings, {1000 * lo:.0f}-{1000 * hi:.0f} ms after the first touch",
    }
    rows = tuple(
        (
            names[key],
            f"{e['force_rms_N']:.2f}",
            *(f"{v:.2f}" for v in e["rms"]),
            *(f"{v:.2f}" for v in e["p99"][:2]),
            *(f"{v:.2f}" for v in e["max"][:2]),
            str(e["samples"]),
        )
        for key, e in errors.items()
    )
    return [
        _Block("h2", "How imperfect the bench is"),
        _Block(
            "p",
            "The observer's error `F_ext_hat - F_ext_true` over the dataset. On the real "
            "robot the authors report an observer error of about 5 N and a torque constant "
            "identified with an RMSE of 1.1 N m (docs/sources.md); the bench's drives are set to "
            "that RMSE, and each run draws its own masses, friction, stiction, cogging and "
            "sensor noise around the plant (`configs/bench.toml`, `[randomization]`).",
        ),
        _Block(
            "table",
            header=(
                "samples taken in",
                "RMS |F| error (N)",
                "RMS x (N)",
                "RMS y (N)",
                "RMS phi (N m)",
                "p99 |x| (N)",
                "p99 |y| (N)",
                "max |x| (N)",
                "max |y| (N)",
                "samples",
            ),
            rows=rows,
        ),
    ]


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.0f}" if math.isfinite(seconds) else "-"


def _detection(dataset_dir: Path) -> list[_Block]:
    """How soon the contacts were detected (``detection_summary.csv`` of make reproduce:
    :mod:`prcontact.data.detection`)."""
    path = dataset_dir / "detection_summary.csv"
    if not path.is_file():
        return []
    summary = pd.read_csv(path)
    header = (
        "contacts",
        "crossed",
        "detected",
        "missed",
        "from crossing p50 (ms)",
        "p95 (ms)",
        "from first touch p50 (ms)",
        "p95 (ms)",
    )

    def rows(grouping: str, keys: list[str]) -> tuple:
        part = summary[summary["grouping"] == grouping]
        return tuple(
            (
                *(str(r[k]) for k in keys),
                *(str(int(r[c])) for c in ("contacts", "crossed", "detected", "missed")),
                _ms(r["from_crossing_p50"]),
                _ms(r["from_crossing_p95"]),
                _ms(r["from_contact_p50"]),
                _ms(r["from_contact_p95"]),
            )
            for _, r in part.iterrows()
        )

    return [
        _Block("h2", "How soon contacts are detected"),
        _Block(
            "p",
            "From the first instant the true external wrench stays above the authors' "
            "detection threshold `[10 N, 10 N, 1 N m]` for 5 ms (*crossed*: a contact the "
            "observer should see) to the "
            "robot's detection on `F_ext_hat`, and from the first touch; *missed*: crossed, "
            "never detected. With the momentum observer the real robot detected collisions "
            "and clampings at 0.4-0.9 m/s within 9-58 ms (ICRA 2023, arXiv 2308.09633).",
        ),
        _Block(
            "table",
            header=("contact", "body part", *header),
            rows=rows("contact_type x body_part", ["contact_type", "body_part"]),
        ),
        _Block("table", header=("speed (m/s)", *header), rows=rows("speed", ["speed"])),
    ]


def _events(dataset_dir: str | Path) -> list[_Block]:
    data = load_dataset(dataset_dir)
    ev = data.events
    grouped = ev.groupby(["configuration", "case"], observed=True)
    table = pd.DataFrame(
        {
            "class": grouped["contact_type"].first().astype(str),
            "events": grouped.size(),
            "detected": grouped["detected"].sum(),
            "samples after detection": grouped["n_detected_samples"].sum(),
        }
    ).reset_index()
    rows = [
        (
            str(r["configuration"]),
            str(r["case"]),
            r["class"],
            str(int(r["events"])),
            str(int(r["detected"])),
            str(int(r["samples after detection"])),
        )
        for _, r in table.iterrows()
    ]
    rows.append(
        (
            "all",
            "all",
            "",
            str(len(ev)),
            str(int(ev["detected"].sum())),
            str(int(ev["n_detected_samples"].sum())),
        )
    )
    return [
        _Block("h2", "Events in the dataset"),
        _Block("p", f"From `{dataset_dir}`: contact events per configuration and case."),
        _Block(
            "table",
            header=("configuration", "case", "class", "events", "detected", "samples"),
            rows=tuple(rows),
        ),
        *_realism(data),
        *_detection(Path(dataset_dir)),
        *_relief(data),
    ]
