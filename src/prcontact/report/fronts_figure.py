"""The trade-off fronts of the policy families: ``R_opt`` against ``R_danger``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pandas as pd

from prcontact.io import write_with
from prcontact.safety.budgets import DEFINITIONS
from prcontact.safety.families import Family, family
from prcontact.safety.fronts import front

# the families drawn (all are in the tables): colour, line style, legend
STYLES: dict[Family, tuple[str, str, str]] = {
    family("baseline"): ("k", "-", "paper: single p_th"),
    family("temperature"): ("tab:gray", ":", "temperature scaled, single p_th"),
    family("class_wise"): ("tab:red", "-", "class-wise thresholds"),
    family("temporal_class_wise"): (
        "tab:pink",
        "-",
        "class-wise on the evidence since detection",
    ),
    family("ensemble_class_wise"): ("tab:olive", "-", "deep ensemble, class-wise"),
    family("ensemble_disagreement"): ("tab:purple", "--", "deep ensemble, p_th + disagreement"),
    family("familiarity_gate"): ("tab:brown", "--", "p_th + unfamiliar-input gate"),
    family("conformal"): ("tab:cyan", "--", "class-conditional conformal sets"),
    family("time_course_class_wise"): ("tab:blue", "-", "time course, class-wise"),
    family("time_course_ensemble_class_wise"): (
        "tab:green",
        "-",
        "time course + ensemble, class-wise",
    ),
    family("time_course_ensemble_temporal_class_wise"): (
        "tab:orange",
        "-",
        "time course + ensemble, class-wise on the evidence",
    ),
    family("time_course_ensemble_conformal"): (
        "tab:green",
        "--",
        "time course + ensemble, conformal",
    ),
    family("time_course_ensemble_temporal_expected_harm"): (
        "tab:red",
        "-.",
        "time course + ensemble, least expected harm on the evidence",
    ),
}


def save_front_figure(points: pd.DataFrame, stem: Path) -> list[Path]:
    """``R_opt`` against ``R_danger`` of every family: definitions by column, pooled and
    worst configuration by row; written as PNG and SVG.

    Parameters
    ----------
    points : pandas.DataFrame
        :func:`~prcontact.safety.fronts.policy_points` of every definition of danger
        (with a ``definition`` column).
    stem : Path
        Output path without suffix.

    Returns
    -------
    list of Path
        The written files.
    """
    fig, axes = plt.subplots(
        2, len(DEFINITIONS), figsize=(6 * len(DEFINITIONS), 10.5), sharey=True
    )
    for col, definition in enumerate(DEFINITIONS):
        for row, config in enumerate(("all", "worst")):
            ax = axes[row, col]
            sel = points[
                (points["definition"] == definition) & (points["configuration"] == config)
            ]
            for drawn, (colour, style, label) in STYLES.items():
                f = front(sel[sel["method"] == drawn.name])
                if f.empty:
                    continue
                ax.step(
                    100 * f["R_danger"],
                    100 * f["R_opt"],
                    where="post",
                    color=colour,
                    ls=style,
                    label=label,
                    lw=1.8 if drawn.source.startswith("time_course") else 1.2,
                )
            for eps in (0.1, 0.5, 1.0):
                ax.axvline(eps, color="0.6", ls=":", lw=0.8)
            ax.set_xscale("symlog", linthresh=0.1)
            ax.set_xlim(0, 100 * max(sel["R_danger"].max(), 0.01) * 1.05)
            ax.set_title(
                f"{definition} danger, {'pooled' if config == 'all' else 'worst configuration'}"
            )
            ax.set_xlabel("R_danger: dangerous reactions among all samples (%)")
            ax.grid(alpha=0.3)
    for row in range(2):
        axes[row, 0].set_ylabel("R_opt: optimal reactions among all samples (%)")
    fig.suptitle("Trade-off fronts on the held-out configurations (dotted: 0.1 %, 0.5 % and 1 %)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    files = []
    try:
        for suffix in (".png", ".svg"):
            files.append(
                write_with(stem.with_suffix(suffix), lambda tmp: fig.savefig(tmp, dpi=100))
            )
    finally:
        plt.close(fig)
    return files
