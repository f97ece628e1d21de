"""Comparing decision policies on the held-out configurations: fronts, budgets, figure.

Reads an evaluation directory (``prcontact evaluate``) and writes into ``out``:

    points.parquet      every operating point of every policy family
                        (prcontact.safety.policies), per danger definition and
                        configuration (names, all, worst)
    comparison.parquet  R_opt at R_danger <= 1 % and <= 0.1 % per family and
                        configuration (best points in hindsight: the fronts)
    tuned.parquet       operating points chosen on the training configurations only,
                        scored on the held-out one (did the budget hold?)
    self_check.json     temperature scaling keeps each configuration's front (max gap)
    fronts.png, .svg    R_opt against R_danger of every family, pooled and worst
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from prcontact.data.schema import DatasetError
from prcontact.io import write_json, write_with
from prcontact.safety.policies import (
    comparison,
    exact_threshold_front,
    front,
    policy_points,
    reaction_outcomes,
    tuned_operating_points,
)

DEFINITIONS = ("geometric", "simulated")
STYLES = {
    "baseline": ("k", "paper: single p_th"),
    "temperature": ("tab:gray", "temperature scaled, single p_th"),
    "class_wise": ("tab:red", "class-wise thresholds"),
    "temporal": ("tab:cyan", "evidence since detection, single p_th"),
    "temporal_class_wise": ("tab:blue", "evidence since detection, class-wise"),
    "ensemble": ("tab:olive", "deep ensemble, single p_th"),
    "ensemble_class_wise": ("tab:green", "deep ensemble, class-wise"),
    "ensemble_disagreement": ("tab:purple", "deep ensemble, p_th + disagreement"),
    "familiarity_gate": ("tab:brown", "p_th + unfamiliar-input gate"),
    "ensemble_temporal_class_wise": (
        "tab:orange",
        "ensemble evidence since detection, class-wise",
    ),
}


def _read(evaluation_dir: Path, name: str) -> pd.DataFrame:
    path = evaluation_dir / f"{name}.parquet"
    if not path.is_file():
        raise DatasetError(f"{path}: missing; run prcontact evaluate --out {evaluation_dir}")
    return pd.read_parquet(path)


def temperature_self_check(predictions: pd.DataFrame, danger: pd.DataFrame) -> dict:
    """Largest gap between each configuration's single-threshold fronts before and after
    temperature scaling (zero up to rounding: a monotone rescaling cannot move them).

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions with ``p_clamping`` and ``p_clamping_temperature``.
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    dict
        Per configuration: the largest ``|R_opt|`` gap between the two fronts at the same
        ``R_danger`` and the number of front points.
    """
    out = {}
    predictions = predictions.reset_index(drop=True)
    outcomes = reaction_outcomes(predictions, danger)
    for config, group in predictions.groupby("configuration"):
        o = outcomes.loc[group.index]
        fronts = [
            exact_threshold_front(np.maximum(group[c], 1.0 - group[c]).to_numpy(), o)
            for c in ("p_clamping", "p_clamping_temperature")
        ]
        a, b = fronts
        gap = np.abs(np.interp(b[:, 0], a[:, 0], a[:, 1]) - b[:, 1]).max()
        out[str(config)] = {"max_gap": float(gap), "points": [len(a), len(b)]}
    return out


def compare(evaluation_dir: str | Path, out: str | Path) -> dict:
    """Operating points, fronts and budgets of every policy family; writes the files above.

    Parameters
    ----------
    evaluation_dir : str or Path
        Output of ``prcontact evaluate``.
    out : str or Path
        Output directory.

    Returns
    -------
    dict
        ``comparison`` and ``tuned`` (records), ``self_check`` and the file names.
    """
    evaluation_dir, out = Path(evaluation_dir), Path(out)
    predictions = _read(evaluation_dir, "predictions")
    inner_path = evaluation_dir / "inner_predictions.parquet"
    inner = pd.read_parquet(inner_path) if inner_path.is_file() else None
    points, tables, checks, tuned = [], [], {}, []
    for definition in DEFINITIONS:
        danger = _read(evaluation_dir, f"danger_{definition}").set_index("sample")
        p = policy_points(predictions, danger)
        p.insert(0, "definition", definition)
        points.append(p)
        c = comparison(p.drop(columns="definition"))
        c.insert(0, "definition", definition)
        tables.append(c)
        if "p_clamping_temperature" in predictions:
            checks[definition] = temperature_self_check(predictions, danger)
        if inner is not None:
            t = tuned_operating_points(inner, predictions, danger)
            t.insert(0, "definition", definition)
            tuned.append(t)
    points = pd.concat(points, ignore_index=True)
    table = pd.concat(tables, ignore_index=True)
    frames = [("points", points), ("comparison", table)]
    if tuned:
        frames.append(("tuned", pd.concat(tuned, ignore_index=True)))
    for name, frame in frames:
        write_with(out / f"{name}.parquet", lambda tmp, f=frame: f.to_parquet(tmp, index=False))
    write_json(out / "self_check.json", checks)
    figures = save_front_figure(points, out / "fronts")
    return {
        "comparison": json.loads(table.to_json(orient="records")),
        "tuned": json.loads(frames[-1][1].to_json(orient="records")) if tuned else [],
        "self_check": checks,
        "figures": [str(f) for f in figures],
    }


def save_front_figure(points: pd.DataFrame, stem: Path) -> list[Path]:
    """``R_opt`` against ``R_danger`` of every family: definitions by column, pooled and
    worst configuration by row; written as PNG and SVG.

    Parameters
    ----------
    points : pandas.DataFrame
        From :func:`compare` (with a ``definition`` column).
    stem : Path
        Output path without suffix.

    Returns
    -------
    list of Path
        The written files.
    """
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), sharey=True)
    for col, definition in enumerate(DEFINITIONS):
        for row, config in enumerate(("all", "worst")):
            ax = axes[row, col]
            sel = points[
                (points["definition"] == definition) & (points["configuration"] == config)
            ]
            for method, (colour, label) in STYLES.items():
                f = front(sel[sel["method"] == method])
                if f.empty:
                    continue
                ax.step(
                    100 * f["R_danger"],
                    100 * f["R_opt"],
                    where="post",
                    color=colour,
                    label=label,
                    lw=1.8 if method.endswith("class_wise") else 1.2,
                )
            for eps in (0.1, 1.0):
                ax.axvline(eps, color="0.6", ls=":", lw=0.8)
            ax.set_xscale("symlog", linthresh=0.1)
            ax.set_xlim(0, 100 * max(sel["R_danger"].max(), 0.01) * 1.05)
            ax.set_title(
                f"{definition} danger, {'pooled' if config == 'all' else 'worst configuration'}"
            )
            ax.set_xlabel("R_danger: dangerous reactions among all samples (%)")
            ax.grid(alpha=0.3)
        axes[0, col].legend(fontsize=8, loc="lower right")
    for row in range(2):
        axes[row, 0].set_ylabel("R_opt: optimal reactions among all samples (%)")
    fig.suptitle("Trade-off fronts on the held-out configurations (dotted: 0.1 % and 1 %)")
    fig.tight_layout()
    files = []
    try:
        for suffix in (".png", ".svg"):
            files.append(
                write_with(stem.with_suffix(suffix), lambda tmp: fig.savefig(tmp, dpi=100))
            )
    finally:
        plt.close(fig)
    return files
