"""Report sections on the dataset: its events per configuration and case, and what
each reaction does to the contact force (the relief table)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from prcontact.data.store import load_dataset
from prcontact.report.blocks import _Block
from prcontact.safety.relief import relief_table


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
        *_relief(data),
    ]
