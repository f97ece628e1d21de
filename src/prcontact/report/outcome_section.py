"""The report's first screen: what happened to the people in the closed-loop test, the
trained monitor deciding live on configurations it has never seen."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from prcontact.data.outcome import REAL_ROBOT_RELEASE, RELEASE_WITHIN
from prcontact.data.store import load_dataset
from prcontact.report.blocks import _Block, pct
from prcontact.report.evaluation_figures import save_figure
from prcontact.safety.outcome import outcome_table


def save_release_figure(events: pd.DataFrame, out_dir: Path) -> list[Path]:
    """The distribution of the time from detection to release, per contact type, with
    the real robot's 130 ms; contacts never released stay below 100 %. PNG and SVG.

    Parameters
    ----------
    events : pandas.DataFrame
        A closed-loop campaign's events.
    out_dir : Path
        Where ``release_times.png`` and ``.svg`` go.

    Returns
    -------
    list of Path
        The written files.
    """
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    detected = events[events["detected"].astype(bool) & (events["failure"] == "")]
    for kind, group in detected.groupby("contact_type", sort=True):
        t = np.sort(1e3 * group["t_free"].to_numpy(dtype=float))
        t = t[np.isfinite(t)]
        share = 100 * np.arange(1, len(t) + 1) / len(group)
        ax.step(np.r_[0.0, t], np.r_[0.0, share], where="post", label=f"{kind} ({len(group)})")
    ax.axvline(1e3 * REAL_ROBOT_RELEASE, color="k", ls="--", lw=0.9)
    ax.text(1e3 * REAL_ROBOT_RELEASE, 3, " the real robot: every contact", fontsize=8)
    ax.set_xlim(0, 500)
    ax.set_ylim(0, 101)
    ax.set_xlabel("time from detection to release (ms)")
    ax.set_ylabel("detected contacts released (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return save_figure(fig, out_dir, "release_times")


def _people(closed_loop_dir: Path, figure_dir: Path) -> list[_Block]:
    events = load_dataset(closed_loop_dir).events
    table = outcome_table(events)
    paths = save_release_figure(events, figure_dir)
    within = [f"released_{round(w * 1e3)}ms" for w in RELEASE_WITHIN]
    rows = tuple(
        (
            str(r["contact_type"]),
            str(int(r["contacts"])),
            pct(r["detected"]),
            f"{1e3 * r['t_detect_p50']:.0f} ms",
            *(pct(r[c]) for c in within),
            pct(r["never_released"]),
            f"{r['peak_iso_ratio_max']:.2f}",
            str(int(r["over_iso_limit"])),
            pct(r["retraction"]) + " / " + pct(r["structure_opening"]) + " / " + pct(r["zero_g"]),
        )
        for _, r in table.iterrows()
    )
    return [
        _Block("h2", "What happened to the people: the closed-loop test"),
        _Block(
            "p",
            "The trained monitor (the recommended policy of this run) deciding live in every "
            "run of the test campaign, on configurations and draws the training campaign "
            "does not have, as a real robot is tested. *Released*: the contact force fell "
            "below the release level and stayed there for 20 ms, counted from the detection "
            "among the detected contacts; the real robot ended every contact within 130 ms "
            "(Mohammad et al., IROS 2023). The peak is the largest force after detection "
            "against the body region's ISO/TS 15066 limit (quasi-static for clampings, "
            "transient for collisions).",
        ),
        _Block(
            "table",
            header=(
                "contact",
                "contacts",
                "detected",
                "detection (median)",
                "released 130 ms",
                "released 300 ms",
                "never released",
                "peak / ISO limit (max)",
                "over the limit",
                "retracted / opened / zero-g",
            ),
            rows=rows,
        ),
        _Block("figure", "Time from detection to release per contact type.", path=paths[0]),
    ]


__all__ = ["save_release_figure"]
