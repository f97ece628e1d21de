"""Summary of a contact dataset: counts and force distributions."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from prcontact.data.store import Dataset
from prcontact.io import write_with

CLASS_COLOURS = {"collision": "tab:blue", "clamping": "tab:red"}


def counts(dataset: Dataset) -> pd.DataFrame:
    """Events and detected samples per configuration, case and class.

    Parameters
    ----------
    dataset : Dataset
        The dataset.

    Returns
    -------
    pandas.DataFrame
        Columns ``events``, ``detected_events``, ``samples``, ``detected_samples``,
        indexed by configuration and case (with a total row).
    """
    ev = dataset.events
    grouped = ev.groupby(["configuration", "case"], observed=True)
    table = pd.DataFrame(
        {
            "class": grouped["contact_type"].first().astype(str),
            "events": grouped.size(),
            "detected_events": grouped["detected"].sum(),
            "samples": grouped["n_samples"].sum(),
            "detected_samples": grouped["n_detected_samples"].sum(),
        }
    )
    total = table[["events", "detected_events", "samples", "detected_samples"]].sum()
    table.loc[("all", "all"), :] = ["all", *total.to_numpy()]
    return table


def save_summary_figure(dataset: Dataset, path: str | Path) -> Path:
    """Force distributions of a dataset, written atomically (format by suffix).

    Top: histograms of ``F_ext_hat`` per axis over detected samples, per class. Bottom
    left: ``F_ext_hat`` in the plane per class. Bottom right: each event's peak contact
    force per body part and class against the ISO/TS 15066 limit.

    Parameters
    ----------
    dataset : Dataset
        The dataset.
    path : str or Path
        Output file.

    Returns
    -------
    Path
        The written file.
    """
    s = dataset.samples
    detected = s[s["contact_detected"] & (s["contact_points"] > 0)]
    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    for ax, (axis, label) in zip(
        axes[0], (("x", "F_x (N)"), ("y", "F_y (N)"), ("phi", "M_z (N m)")), strict=True
    ):
        values = detected[f"F_ext_hat_{axis}"]
        bins = np.linspace(values.min(), values.max(), 60) if len(values) else 10
        for kind, colour in CLASS_COLOURS.items():
            part = values[detected["contact_type"] == kind]
            ax.hist(
                part,
                bins=bins,
                alpha=0.5,
                color=colour,
                density=True,
                label=f"{kind} ({len(part)})",
            )
        ax.set_xlabel(f"F_ext_hat: {label}")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("density over detected samples")
    axes[0, 0].legend(fontsize=8)
    ax = axes[1, 0]
    for kind, colour in CLASS_COLOURS.items():
        part = detected[detected["contact_type"] == kind]
        ax.plot(
            part["F_ext_hat_x"],
            part["F_ext_hat_y"],
            ".",
            ms=1,
            alpha=0.3,
            color=colour,
            label=kind,
        )
    ax.set_xlabel("F_ext_hat,x (N)")
    ax.set_ylabel("F_ext_hat,y (N)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(markerscale=10, fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1, 1]
    ev = dataset.events
    groups = list(ev.groupby(["body_part", "contact_type"], observed=True))
    for i, ((_part, kind), group) in enumerate(groups):
        jitter = np.linspace(-0.15, 0.15, len(group)) if len(group) > 1 else [0.0]
        ax.plot(
            i + np.asarray(jitter),
            group["peak_contact_force"],
            "o",
            ms=3,
            color=CLASS_COLOURS.get(str(kind), "k"),
        )
        ax.hlines(group["iso_limit"].iloc[0], i - 0.3, i + 0.3, color="k", ls=":")
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([f"{p}\n{k}" for (p, k), _ in groups], fontsize=8)
    ax.set_ylabel("peak contact force per event (N); dotted: ISO/TS 15066 limit")
    ax.grid(alpha=0.3)
    ax = axes[1, 2]
    delays = ev["detection_delay"].dropna() * 1e3
    for kind, colour in CLASS_COLOURS.items():
        ax.hist(delays[ev["contact_type"] == kind], bins=30, alpha=0.5, color=colour, label=kind)
    ax.set_xlabel("detection delay after the first contact (ms)")
    ax.set_ylabel("events")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle(
        f"dataset {dataset.root.name}: {len(ev)} events, {len(detected)} detected "
        "samples in contact"
    )
    fig.tight_layout()
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=100))
    finally:
        plt.close(fig)
