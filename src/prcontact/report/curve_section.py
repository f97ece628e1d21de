"""The report's section on the learning curve: how many configurations must be recorded
(:mod:`prcontact.safety.learning_curve`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pandas as pd

from prcontact.data.results import ResultFolder
from prcontact.report.blocks import _Block, _with_interval, pct
from prcontact.report.evaluation_figures import save_figure
from prcontact.safety.learning_curve import METHOD

PANELS = (
    ("E_opt", "contacts with their optimal reaction"),
    ("E_danger", "contacts with a dangerous reaction (simulated)"),
    ("E_harm", "contacts with a harmful reaction (harm)"),
    ("balanced_accuracy", "balanced accuracy per sample (p = 0.5)"),
)


def save_curve_figure(curve: pd.DataFrame, eps: float, out_dir: Path) -> list[Path]:
    """The curve's four rates against the number of training configurations, pooled
    with their bootstrap intervals and in the worst held-out unit; PNG and SVG.

    Parameters
    ----------
    curve : pandas.DataFrame
        :func:`~prcontact.safety.learning_curve.learning_curve`'s table.
    eps : float
        The danger budget (drawn on the danger panels).
    out_dir : Path
        Where ``learning_curve.png`` and ``.svg`` go.

    Returns
    -------
    list of Path
        The written files.
    """
    fig, axes = plt.subplots(1, len(PANELS), figsize=(14, 3.4))
    for ax, (metric, title) in zip(axes, PANELS, strict=True):
        rows = curve[curve["metric"] == metric].sort_values("training_configurations")
        n = rows["training_configurations"].to_numpy()
        ax.fill_between(n, 100 * rows["ci_low"], 100 * rows["ci_high"], alpha=0.25, lw=0)
        ax.plot(n, 100 * rows["value"], "o-", label="pooled (95 % interval)")
        ax.plot(n, 100 * rows["worst"], "s--", color="tab:red", label="worst held-out unit")
        if metric in ("E_danger", "E_harm"):
            ax.axhline(100 * eps, color="k", lw=0.8, ls=":", label=f"budget {pct(eps, 1)}")
        ax.set_xscale("log", base=2)
        ax.set_xticks(n, [f"{v:.0f}" for v in n])
        ax.set_xlabel("training configurations")
        ax.set_ylabel("%")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out_dir, "learning_curve")


def _learning_curve(evaluation_dir: Path, summary: dict, figure_dir: Path) -> list[_Block]:
    """How many configurations to record, where the evaluation drew a learning curve."""
    folder = ResultFolder(evaluation_dir, "evaluation")
    if not folder.has("learning_curve") or "learning_curve" not in summary:
        return []
    curve = folder.table("learning_curve")
    answer = summary["learning_curve"]
    eps = answer["eps"]
    files = save_curve_figure(curve, eps, figure_dir)
    if answer["configurations"] is None:
        verdict = (
            f"No point of the curve kept the worst held-out unit within {pct(eps, 1)} "
            f"dangerous contacts with its share of optimal reactions within "
            f"{pct(answer['tolerance'], 0)} of the last point's: record more "
            "configurations than this campaign has, or change the policy."
        )
    else:
        verdict = (
            f"How many configurations to record: {answer['configurations']:.0f}. From "
            f"there on the worst held-out unit kept its dangerous contacts within "
            f"{pct(eps, 1)} and the pooled share of optimal reactions came within "
            f"{pct(answer['tolerance'], 0)} of the {pct(answer['last_E_opt'])} reached "
            f"with all {answer['last_configurations']:.0f}."
        )
    rows = []
    for _, group in curve.groupby("point", sort=False):
        g = group.set_index("metric")
        rows.append(
            (
                f"{g['training_configurations'].iloc[0]:.0f}",
                str(int(g["events"].iloc[0])),
                *(
                    f"{_with_interval(g.loc[m, 'value'], g.loc[m, 'ci_low'], g.loc[m, 'ci_high'])}"
                    f" / {pct(g.loc[m, 'worst'])}"
                    for m, _ in PANELS
                ),
            )
        )
    return [
        _Block("h2", "How many configurations must be recorded"),
        _Block(
            "p",
            f"The time-course network with class-wise thresholds on the evidence since "
            f"detection ({METHOD}), trained on n of the training configurations of each "
            f"held-out unit (nested subsets, the hyper-parameters the evaluation chose) and "
            f"tuned on those n alone for at most {pct(eps, 1)} dangerous reactions by the "
            "simulated outcomes; one decision per contact within the deadline on the "
            "held-out units. Pooled (95 % bootstrap interval over contacts) / worst "
            f"held-out unit. {verdict}",
        ),
        _Block(
            "table",
            header=("training configurations", "contacts", *(title for _, title in PANELS)),
            rows=tuple(rows),
        ),
        _Block(
            "figure",
            text="Held-out rates against the number of training configurations.",
            path=files[0],
        ),
    ]
