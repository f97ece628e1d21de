"""Figures of an evaluation directory: the paper's Figures 4-6 and what stands behind them.

Reads the files that :func:`prcontact.pipeline.evaluation.evaluate` writes
(``predictions.parquet``, ``sweep.parquet``, ``evaluation.json``, ...) and draws:

- ``fig4_fca``, ``fig5_fcb``, ``fig6_correct``: the seed paper's Figures 4, 5 and 6,
  the shares of the reaction outcomes over ``p_th`` (pooled over the held-out
  configurations, with 95 % bootstrap intervals) and the paper's published points;
- ``confusion``: the row-normalised confusion matrices of both classifiers;
- ``reliability``: the reliability diagram of ``p_clamping``;
- ``risk_coverage``: misclassification rate against the share of samples that still get
  a reaction, as the confidence threshold rises;
- ``rates``: the unconditional outcome rates over ``p_th`` for both definitions of danger.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display is needed or assumed

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import PercentFormatter

from prcontact.data.results import ResultFolder
from prcontact.errors import ConfigError, DatasetError
from prcontact.io import write_with
from prcontact.safety.sweep import decisions

# The seed paper's published shares (fractions) at p_th = 0.50, 0.75, 0.99; missing
# where the paper does not give the number.
PAPER_RATIOS: dict[str, dict[float, float]] = {
    "FCA_DFCR": {0.50: 0.15, 0.75: 0.13, 0.99: 0.03},
    "FCA_LDFCR": {0.50: 0.85, 0.99: 0.20},
    "FCA_SFR": {0.50: 0.00, 0.99: 0.77},
    "FCB_DFCR": {0.50: 0.78, 0.99: 0.21},
    "FCB_LDFCR": {0.50: 0.22, 0.99: 0.11},
    "FCB_SFR": {0.50: 0.00, 0.99: 0.68},
    "correct_clamping_SFR": {0.50: 0.00, 0.99: 0.28},
    "correct_collision_SFR": {0.50: 0.00, 0.99: 0.16},
}
# The predecessor paper, in an unseen configuration: row-normalised contact-type
# confusion [[coll->coll, coll->clamp], [clamp->coll, clamp->clamp]] and the diagonal of
# the chain confusion.
PAPER_CONTACT_CONFUSION = ((0.851, 0.149), (0.199, 0.801))
PAPER_CHAIN_DIAGONAL = (0.918, 0.956, 0.987)

OUTCOME_COLOURS = {"DFCR": "tab:red", "LDFCR": "tab:orange", "SFR": "tab:green"}
OUTCOME_LABELS = {
    "DFCR": "dangerous reaction (DFCR)",
    "LDFCR": "less dangerous reaction (LDFCR)",
    "SFR": "zero-g fallback (SFR)",
}
RATE_COLOURS = {
    "R_danger": "tab:red",
    "R_ldanger": "tab:orange",
    "R_opt": "tab:blue",
    "R_fb": "tab:green",
}
RATE_LABELS = {
    "R_danger": "dangerous misreaction",
    "R_ldanger": "less dangerous misreaction",
    "R_opt": "optimal reaction",
    "R_fb": "zero-g fallback",
}
FIGURES = (
    "fig4_fca",
    "fig5_fcb",
    "fig6_correct",
    "confusion",
    "reliability",
    "risk_coverage",
    "rates",
)
# figures that depend on the definition of danger
DEFINITION_FIGURES = ("fig4_fca", "fig5_fcb", "fig6_correct")
FORMATS = ("png", "svg")


@dataclass(frozen=True)
class Evaluation:
    """The content of an evaluation directory.

    Attributes
    ----------
    predictions : pandas.DataFrame
        Held-out predictions, one row per classified sample.
    sweep : pandas.DataFrame
        Ratios and rates over ``p_th`` (see :func:`prcontact.safety.sweep.sweep`).
    agreement : pandas.DataFrame
        Geometric rule against simulated outcome.
    searches : pandas.DataFrame
        Grid-search results per held-out configuration and model.
    summary : dict
        The content of ``evaluation.json``.
    root : Path
        The directory.
    """

    predictions: pd.DataFrame
    sweep: pd.DataFrame
    agreement: pd.DataFrame
    searches: pd.DataFrame
    summary: dict
    root: Path


def load_evaluation(evaluation_dir: str | Path) -> Evaluation:
    """Read the files of an evaluation directory.

    Parameters
    ----------
    evaluation_dir : str or Path
        Output directory of :func:`prcontact.pipeline.evaluation.evaluate`.

    Returns
    -------
    Evaluation
        Its tables and ``evaluation.json``.
    """
    folder = ResultFolder(evaluation_dir, "evaluation")
    tables = {
        name: folder.table(name) for name in ("predictions", "sweep", "agreement", "searches")
    }
    return Evaluation(**tables, summary=folder.json("evaluation"), root=folder.root)


def reliability_table(
    p_clamping: np.ndarray, is_clamping: np.ndarray, bins: int = 10
) -> pd.DataFrame:
    """Observed frequency of clamping per bin of the predicted probability.

    Parameters
    ----------
    p_clamping : numpy.ndarray
        Predicted probability of clamping per sample.
    is_clamping : numpy.ndarray
        Whether each sample is truly a clamping.
    bins : int
        Equal-width bins on [0, 1].

    Returns
    -------
    pandas.DataFrame
        Per bin: ``lower``, ``upper``, ``samples``, ``mean_predicted`` and ``observed``
        (NaN for an empty bin).
    """
    p = np.asarray(p_clamping, dtype=float)
    y = np.asarray(is_clamping, dtype=bool)
    edges = np.linspace(0.0, 1.0, bins + 1)
    index = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    n = np.bincount(index, minlength=bins).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(index, weights=p, minlength=bins) / n
        observed = np.bincount(index, weights=y.astype(float), minlength=bins) / n
    return pd.DataFrame(
        {
            "lower": edges[:-1],
            "upper": edges[1:],
            "samples": n.astype(int),
            "mean_predicted": mean_p,
            "observed": observed,
        }
    )


def risk_coverage(
    confidence: np.ndarray, correct: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Risk-coverage curve of a confidence score and its area (AURC).

    For each threshold, coverage is the fraction of samples whose confidence exceeds it
    and risk the misclassification rate among those samples. Tied confidences enter
    together.

    Parameters
    ----------
    confidence : numpy.ndarray
        Confidence per sample (higher is more confident).
    correct : numpy.ndarray
        Whether each sample was classified correctly.

    Returns
    -------
    coverage : numpy.ndarray
        Coverage (fraction), increasing.
    risk : numpy.ndarray
        Risk (fraction) at each coverage.
    aurc : float
        Area under the curve, the mean risk over the sample-wise coverages (fraction;
        NaN without samples).
    """
    c = np.asarray(confidence, dtype=float)
    wrong = ~np.asarray(correct, dtype=bool)
    if len(c) == 0:
        return np.zeros(0), np.zeros(0), float("nan")
    order = np.argsort(-c, kind="stable")
    c, wrong = c[order], wrong[order]
    errors = np.cumsum(wrong)
    # the last sample of each group of tied confidences
    ends = np.flatnonzero(np.r_[c[1:] != c[:-1], True])
    k = ends + 1
    coverage = k / len(c)
    risk = errors[ends] / k
    sizes = np.diff(np.r_[0, k])
    aurc = float(np.sum(sizes * risk) / len(c))
    return coverage, risk, aurc


def _pct_axis(ax: Axes, x: bool = False, y: bool = True) -> None:
    if y:
        ax.yaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
    if x:
        ax.xaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
    ax.grid(alpha=0.3)


def _curve(sweep: pd.DataFrame, definition: str, configuration: str, metric: str):
    rows = sweep[
        (sweep["definition"] == definition)
        & (sweep["configuration"] == configuration)
        & (sweep["metric"] == metric)
    ].sort_values("p_th")
    return rows


def _draw_outcomes(
    ax: Axes,
    sweep: pd.DataFrame,
    definition: str,
    series: list[tuple[str, str, str]],
) -> None:
    """Curves of ``series`` (metric, label, colour) with intervals and the paper's points."""
    for metric, label, colour in series:
        rows = _curve(sweep, definition, "all", metric)
        if rows.empty:
            continue
        ax.plot(rows["p_th"], rows["value"], color=colour, lw=2, label=label)
        ax.fill_between(rows["p_th"], rows["lo"], rows["hi"], color=colour, alpha=0.2, lw=0)
        paper = PAPER_RATIOS.get(metric, {})
        if paper:
            ax.plot(
                list(paper),
                list(paper.values()),
                ls="none",
                marker="D",
                ms=8,
                mfc="white",
                mec=colour,
                mew=2,
            )
    ax.plot([], [], ls="none", marker="D", mfc="white", mec="k", mew=2, label="seed paper")
    ax.plot([], [], color="0.5", lw=8, alpha=0.3, label="95 % bootstrap interval")
    ax.set_xlim(0.49, 1.0)  # room for the paper's markers at 50 % and 99 %
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("threshold p_th (%)")
    _pct_axis(ax, x=True)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, fontsize=8)


def _denominator(sweep: pd.DataFrame, definition: str, metric: str) -> int:
    rows = _curve(sweep, definition, "all", metric)
    return int(rows["denominator"].iloc[0]) if len(rows) else 0


def _fig_ratios(ev: Evaluation, definition: str, kind: str) -> Figure:
    fig, ax = plt.subplots(figsize=(7, 5.2))
    series = [
        (f"{kind}_{o}", OUTCOME_LABELS[o], OUTCOME_COLOURS[o]) for o in ("DFCR", "LDFCR", "SFR")
    ]
    _draw_outcomes(ax, ev.sweep, definition, series)
    what = {
        "FCA": "clamping classified as collision (FCA)",
        "FCB": "collision classified as clamping (FCB)",
    }[kind]
    n = _denominator(ev.sweep, definition, f"{kind}_DFCR")
    ax.set_ylabel(f"share of {kind} samples (%)")
    ax.set_title(f"Reactions after {what}\n{definition} danger, n = {n} samples, pooled")
    return fig


def _fig_correct(ev: Evaluation, definition: str) -> Figure:
    fig, ax = plt.subplots(figsize=(7, 5.2))
    series = [
        ("correct_clamping_SFR", "correctly classified clamping", "tab:red"),
        ("correct_collision_SFR", "correctly classified collision", "tab:blue"),
    ]
    _draw_outcomes(ax, ev.sweep, definition, series)
    n_cl = _denominator(ev.sweep, definition, "correct_clamping_SFR")
    n_co = _denominator(ev.sweep, definition, "correct_collision_SFR")
    ax.set_ylabel("share with zero-g fallback (SFR) (%)")
    ax.set_title(
        "Zero-g fallback among correct classifications (any danger definition)\n"
        f"n = {n_cl} clamping / {n_co} collision samples, pooled"
    )
    return fig


def _matrix(ax: Axes, matrix, rows: list[str], cols: list[str], paper, title: str) -> None:
    m = np.array([[np.nan if v is None else v for v in row] for row in matrix], dtype=float)
    ax.imshow(np.nan_to_num(m, nan=0.0), cmap="Blues", vmin=0.0, vmax=1.0)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            v = m[i, j]
            text = "n/a" if np.isnan(v) else f"{100 * v:.1f} %"
            ref = paper(i, j)
            if ref is not None:
                text += f"\n(paper {100 * ref:.1f} %)"
            colour = "white" if np.isfinite(v) and v > 0.6 else "black"
            ax.text(j, i, text, ha="center", va="center", color=colour, fontsize=9)
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=10)


def _fig_confusion(ev: Evaluation) -> Figure:
    acc = ev.summary["accuracy"]["all"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), gridspec_kw={"width_ratios": [2, 3]})
    _matrix(
        axes[0],
        acc["contact_type_confusion"],
        ["collision", "clamping"],
        ["collision", "clamping"],
        lambda i, j: PAPER_CONTACT_CONFUSION[i][j],
        f"Collision or clamping (rows sum to 100 %)\n{acc['samples']} samples",
    )
    chains = [f"chain {k + 1}" for k in range(3)]
    _matrix(
        axes[1],
        acc["chain_confusion"],
        chains,
        chains,
        lambda i, j: PAPER_CHAIN_DIAGONAL[i] if i == j else None,
        "Clamped chain, true clampings (rows sum to 100 %)",
    )
    fig.suptitle("Held-out configurations pooled; the predecessor paper in brackets")
    return fig


def _fig_reliability(ev: Evaluation) -> Figure:
    p = ev.predictions
    fig, (ax, ax_n) = plt.subplots(
        2, 1, figsize=(6.5, 7), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]}
    )
    ax.plot([0, 1], [0, 1], color="0.5", ls=":", label="perfectly calibrated")
    for config, group in p.groupby("configuration"):
        t = reliability_table(group["p_clamping"], group["contact_type"] == "clamping")
        ax.plot(t["mean_predicted"], t["observed"], lw=1, marker=".", alpha=0.7, label=str(config))
    t = reliability_table(p["p_clamping"], p["contact_type"] == "clamping")
    filled = t["samples"] > 0
    ece = (
        float(np.nansum(t["samples"] * np.abs(t["mean_predicted"] - t["observed"])) / len(p))
        if len(p)
        else float("nan")
    )
    ax.plot(t["mean_predicted"], t["observed"], color="k", lw=2, marker="o", label="pooled")
    ax.set_ylabel("observed frequency of clamping (%)")
    ax.set_title(f"Reliability of p_clamping (pooled ECE = {100 * ece:.1f} %)")
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8, loc="upper left")
    _pct_axis(ax, x=True)
    width = t["upper"] - t["lower"]
    ax_n.bar(t["lower"], t["samples"], width=width, align="edge", color="0.7", ec="k")
    for _, row in t[filled].iterrows():
        ax_n.text(
            0.5 * (row["lower"] + row["upper"]),
            row["samples"],
            f"{int(row['samples'])}",
            ha="center",
            va="bottom",
            fontsize=7,
        )
    ax_n.set_yscale("log")
    ax_n.set_ylim(0.8, max(2.0, float(t["samples"].max())) * 4)
    ax_n.set_ylabel("samples")
    ax_n.set_xlabel("predicted probability of clamping (%)")
    _pct_axis(ax_n, x=True, y=False)
    return fig


def _thin(x: np.ndarray, y: np.ndarray, points: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """At most about ``points`` points of a curve, first and last kept (smaller SVGs)."""
    if len(x) <= points:
        return x, y
    keep = np.unique(np.linspace(0, len(x) - 1, points).round().astype(int))
    return x[keep], y[keep]


def _fig_risk_coverage(ev: Evaluation) -> Figure:
    p = ev.predictions
    d = decisions(p)
    correct = d["predicted_clamping"].to_numpy() == (p["contact_type"] == "clamping").to_numpy()
    confidence = d["confidence"].to_numpy()
    configs = p["configuration"].to_numpy()
    fig, ax = plt.subplots(figsize=(7, 4.8))
    for config in sorted(set(configs)):
        m = configs == config
        cov, risk, aurc = risk_coverage(confidence[m], correct[m])
        ax.plot(*_thin(cov, risk), lw=1.2, alpha=0.8, label=f"{config} (AURC {100 * aurc:.1f} %)")
    cov, risk, aurc = risk_coverage(confidence, correct)
    ax.plot(*_thin(cov, risk), color="k", lw=2.2, label=f"pooled (AURC {100 * aurc:.1f} %)")
    for th, marker in ((0.75, "s"), (0.99, "^")):
        covered = confidence > th
        if covered.any():
            ax.plot(
                covered.mean(),
                1.0 - correct[covered].mean(),
                marker=marker,
                color="k",
                ls="none",
                ms=8,
                label=f"pooled at p_th = {100 * th:.0f} %",
            )
    ax.set_xlim(0, 1.0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("coverage: samples reacted to, confidence > threshold (%)")
    ax.set_ylabel("risk: contact type misclassified (%)")
    ax.set_title("Risk against coverage of the contact-type confidence max(p, 1 - p)")
    ax.legend(fontsize=8, loc="upper left")
    _pct_axis(ax, x=True)
    return fig


def _fig_rates(ev: Evaluation) -> Figure:
    definitions = [d for d in ("geometric", "simulated") if d in set(ev.sweep["definition"])]
    fig, axes = plt.subplots(
        1,
        max(len(definitions), 1),
        figsize=(12, 5.2),
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    for ax, definition in zip(axes[0], definitions, strict=False):
        for metric, colour in RATE_COLOURS.items():
            rows = _curve(ev.sweep, definition, "all", metric)
            if rows.empty:
                continue
            ax.plot(rows["p_th"], rows["value"], color=colour, lw=2, label=RATE_LABELS[metric])
            ax.fill_between(rows["p_th"], rows["lo"], rows["hi"], color=colour, alpha=0.2, lw=0)
            worst = _curve(ev.sweep, definition, "worst", metric)
            if len(worst):
                ax.plot(worst["p_th"], worst["value"], color=colour, lw=1.3, ls="--")
        ax.plot([], [], color="0.3", ls="--", label="worst held-out configuration")
        ax.set_xlim(0.5, 0.99)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("threshold p_th (%)")
        ax.set_title(f"{definition} danger")
        _pct_axis(ax, x=True)
    axes[0][0].set_ylabel("share of all classified samples (%)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=8)
    fig.suptitle(
        "Outcomes over all classified samples: pooled with 95 % interval, worst configuration "
        "dashed"
    )
    return fig


def _builders(ev: Evaluation, definition: str) -> dict[str, Callable[[], Figure]]:
    return {
        "fig4_fca": lambda: _fig_ratios(ev, definition, "FCA"),
        "fig5_fcb": lambda: _fig_ratios(ev, definition, "FCB"),
        "fig6_correct": lambda: _fig_correct(ev, definition),
        "confusion": lambda: _fig_confusion(ev),
        "reliability": lambda: _fig_reliability(ev),
        "risk_coverage": lambda: _fig_risk_coverage(ev),
        "rates": lambda: _fig_rates(ev),
    }


def save_evaluation_figures(
    evaluation_dir: str | Path | Evaluation,
    out_dir: str | Path,
    definition: str = "geometric",
    figures: Collection[str] | None = None,
    suffix: str = "",
) -> dict[str, list[Path]]:
    """Draw the figures of an evaluation and write each atomically as PNG and SVG.

    Parameters
    ----------
    evaluation_dir : str, Path or Evaluation
        Output directory of :func:`prcontact.pipeline.evaluation.evaluate` (or its loaded content).
    out_dir : str or Path
        Where the figures go (created if missing).
    definition : str
        Definition of danger of the outcome figures: ``geometric`` or ``simulated``.
    figures : collection of str, optional
        Names to draw (default: all of ``FIGURES``).
    suffix : str
        Appended to the file names of the figures that depend on ``definition``
        (``fig4_fca``, ``fig5_fcb``, ``fig6_correct``), for example ``"_simulated"``.

    Returns
    -------
    dict of str to list of Path
        Figure name (with ``suffix`` where it applies) to its PNG and SVG files.

    Raises
    ------
    DatasetError
        For a definition the sweep does not hold.
    ConfigError
        For an unknown figure name.
    """
    ev = (
        evaluation_dir
        if isinstance(evaluation_dir, Evaluation)
        else load_evaluation(evaluation_dir)
    )
    if definition not in set(ev.sweep["definition"]):
        raise DatasetError(f"no sweep for definition '{definition}' in {ev.root}")
    names = FIGURES if figures is None else tuple(figures)
    unknown = sorted(set(names) - set(FIGURES))
    if unknown:
        raise ConfigError(f"unknown figures {unknown}; known: {list(FIGURES)}")
    out = Path(out_dir)
    builders = _builders(ev, definition)
    written: dict[str, list[Path]] = {}
    for name in names:
        stem = name + suffix if name in DEFINITION_FIGURES else name
        fig = builders[name]()
        if fig.get_layout_engine() is None:
            fig.tight_layout()
        written[stem] = save_figure(fig, out, stem)
    return written


def save_figure(fig, out_dir: Path, stem: str) -> list[Path]:
    """Write a report figure in every format of the report (PNG, SVG), then close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    out_dir : Path
        The directory.
    stem : str
        The file name without suffix.

    Returns
    -------
    list of Path
        The written files, in the order of the formats.
    """
    try:
        return [
            write_with(
                Path(out_dir) / f"{stem}.{fmt}",
                lambda tmp: fig.savefig(tmp, dpi=120, metadata=_metadata(tmp)),
            )
            for fmt in FORMATS
        ]
    finally:
        plt.close(fig)


def _metadata(path: Path) -> dict:
    """No creation date in SVGs, so that the same data gives the same file."""
    return {"Date": None} if path.suffix == ".svg" else {}
