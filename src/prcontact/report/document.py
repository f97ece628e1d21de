"""The evaluation report: one Markdown file and one self-contained HTML file.

:func:`write_report` reads an evaluation directory (see :mod:`prcontact.evaluation`),
draws its figures (:mod:`prcontact.report.evaluation_figures`) and writes::

    OUT/report.md        text and tables; figures linked from OUT/figures/
    OUT/report.html      the same, figures embedded as PNG data URIs (no external files)
    OUT/figures/*.png    each figure as PNG and SVG
    OUT/figures/*.svg

Percentages carry one decimal; intervals are 95 % bootstrap intervals over events.
"""

from __future__ import annotations

import base64
import html
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from prcontact.data.store import load_dataset
from prcontact.io import write_text, write_with
from prcontact.report.evaluation_figures import (
    DEFINITION_FIGURES,
    PAPER_CHAIN_DIAGONAL,
    PAPER_CONTACT_CONFUSION,
    PAPER_RATIOS,
    Evaluation,
    load_evaluation,
    save_evaluation_figures,
)
from prcontact.safety.relief import relief_table

# the stack's opening variant, then the other one where the campaign branched it
DEFINITIONS = (
    "geometric",
    "simulated",
    "harm",
    "geometric_platform_rotation",
    "simulated_platform_rotation",
    "harm_platform_rotation",
)
REPORT_P_TH = (0.50, 0.75, 0.99)
RATIO_LABELS = {
    "FCA_DFCR": "clamping called collision (FCA): dangerous reaction (DFCR)",
    "FCA_LDFCR": "FCA: less dangerous reaction (LDFCR)",
    "FCA_SFR": "FCA: zero-g fallback (SFR)",
    "FCB_DFCR": "collision called clamping (FCB): DFCR",
    "FCB_LDFCR": "FCB: LDFCR",
    "FCB_SFR": "FCB: SFR",
    "correct_clamping_SFR": "correct clamping: SFR",
    "correct_collision_SFR": "correct collision: SFR",
}
WC_LABELS = {
    "WC_DFCR": "wrong chain opened: dangerous (DFCR)",
    "WC_LDFCR": "wrong chain opened: less dangerous (LDFCR)",
    "WC_SFR": "wrong chain: zero-g fallback (SFR)",
}
RATE_LABELS = {
    "R_danger": "dangerous misreaction (R_danger)",
    "R_ldanger": "less dangerous misreaction (R_ldanger)",
    "R_opt": "optimal reaction (R_opt)",
    "R_fb": "zero-g fallback (R_fb)",
}
CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto;
       padding: 0 1em; line-height: 1.45; color: #222; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eef; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


@dataclass(frozen=True)
class _Block:
    kind: str  # "h1", "h2", "p", "table", "figure"
    text: str = ""
    header: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    path: Path | None = None


def pct(value: float | None, decimals: int = 1) -> str:
    """A fraction as a percentage, ``"12.3 %"`` (``"n/a"`` for None or NaN).

    Parameters
    ----------
    value : float or None
        The fraction.
    decimals : int
        Decimals of the percentage.

    Returns
    -------
    str
        The formatted percentage.
    """
    if value is None or not math.isfinite(float(value)):
        return "n/a"
    return f"{100.0 * float(value):.{decimals}f} %"


def _with_interval(value: float, lo: float, hi: float) -> str:
    if not math.isfinite(lo) or not math.isfinite(hi):
        return pct(value)
    return f"{pct(value)} ({100 * lo:.1f}-{100 * hi:.1f})"


def _at(sweep: pd.DataFrame, definition: str, configuration: str, metric: str, p_th: float):
    rows = sweep[
        (sweep["definition"] == definition)
        & (sweep["configuration"] == configuration)
        & (sweep["metric"] == metric)
        & np.isclose(sweep["p_th"], p_th)
    ]
    return rows.iloc[0] if len(rows) else None


def sweep_value(
    sweep: pd.DataFrame, definition: str, metric: str, p_th: float, configuration: str = "all"
) -> float:
    """One value of the sweep table.

    Parameters
    ----------
    sweep : pandas.DataFrame
        From :func:`prcontact.safety.sweep.sweep`.
    definition : str
        ``geometric`` or ``simulated``.
    metric : str
        For example ``FCA_DFCR``.
    p_th : float
        Threshold (fraction).
    configuration : str
        A configuration name, ``all`` or ``worst``.

    Returns
    -------
    float
        The value (fraction; NaN where the table has none).
    """
    row = _at(sweep, definition, configuration, metric, p_th)
    return float("nan") if row is None else float(row["value"])


def _cell(sweep: pd.DataFrame, definition: str, configuration: str, metric: str, p_th: float):
    row = _at(sweep, definition, configuration, metric, p_th)
    if row is None:
        return "n/a"
    return _with_interval(float(row["value"]), float(row["lo"]), float(row["hi"]))


def _denominator(sweep: pd.DataFrame, definition: str, metric: str) -> str:
    row = _at(sweep, definition, "all", metric, REPORT_P_TH[0])
    if row is None or not math.isfinite(float(row["denominator"])):
        return "n/a"
    return f"{int(row['denominator'])}"


def _th(p_th: float) -> str:
    return f"{100 * p_th:.0f} %"


def _inputs(ev: Evaluation) -> list[_Block]:
    s = ev.summary
    rows = [("evaluation directory", str(ev.root)), ("dataset", str(s.get("dataset", "n/a")))]
    rows += [(f"SHA-256 of {k}", f"`{v}`") for k, v in s.get("dataset_sha256", {}).items()]
    rows += [(f"training: {k}", str(v)) for k, v in s.get("training", {}).items()]
    reactions = s.get("reactions", {})
    if "retraction_distance" in reactions:
        rows.append(("retraction distance d_react", f"{reactions['retraction_distance']:g} m"))
    if "opening_angle_rad" in reactions:
        angle = reactions["opening_angle_rad"]
        rows.append(
            ("structure-opening angle phi_SO", f"{angle:.4g} rad ({math.degrees(angle):.1f} deg)")
        )
    seconds = s.get("seconds", {})
    for name, value in seconds.get("grid_searches", {}).items():
        rows.append((f"grid search and fit, {name} held out", f"{value:.1f} s"))
    for key in ("train_total", "total"):
        if key in seconds:
            label = {"train_total": "all training", "total": "whole evaluation"}[key]
            rows.append((label, f"{seconds[key]:.1f} s"))
    packages = ", ".join(f"{k} {v}" for k, v in s.get("packages", {}).items())
    rows.append(("packages", packages or "n/a"))
    return [
        _Block("h2", "What went in"),
        _Block("table", header=("item", "value"), rows=tuple(rows)),
    ]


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


def _accuracy(ev: Evaluation, figures: dict[str, list[Path]]) -> list[_Block]:
    acc = ev.summary["accuracy"]
    names = [n for n in acc if n != "all"] + (["all"] if "all" in acc else [])
    rows = []
    for name in names:
        a = acc[name]
        diag = [a["chain_confusion"][k][k] for k in range(3)]
        rows.append(
            (
                "pooled" if name == "all" else name,
                str(a["samples"]),
                pct(a["collision"]),
                pct(a["clamping"]),
                pct(a["balanced"]),
                *(pct(v) for v in diag),
            )
        )
    (cc, _), (_, kk) = PAPER_CONTACT_CONFUSION
    rows.append(
        (
            "predecessor paper (unseen configuration)",
            "",
            pct(cc),
            pct(kk),
            pct(0.5 * (cc + kk)),
            *(pct(v) for v in PAPER_CHAIN_DIAGONAL),
        )
    )
    blocks = [
        _Block("h2", "How often the classifiers are right"),
        _Block(
            "p",
            "Each configuration is predicted by models trained on the other configurations "
            "only. Shares of samples classified right (the rows of the row-normalised "
            "confusion matrices); chain k: true clampings of chain k given chain k.",
        ),
        _Block(
            "table",
            header=(
                "held-out configuration",
                "samples",
                "collision right",
                "clamping right",
                "balanced",
                "chain 1",
                "chain 2",
                "chain 3",
            ),
            rows=tuple(rows),
        ),
    ]
    blocks += _figure(figures, "confusion", "Confusion matrices, pooled over held-out runs.")
    blocks += _figure(
        figures,
        "reliability",
        "Reliability of p_clamping: predicted probability against the observed frequency "
        "of clamping; below, the samples per bin.",
    )
    blocks += _figure(
        figures,
        "risk_coverage",
        "Risk-coverage: as the threshold on the confidence rises, fewer samples get a "
        "reaction (coverage) and fewer of those are misclassified (risk).",
    )
    return blocks


def _searches(ev: Evaluation) -> list[_Block]:
    s = ev.searches
    rows = []
    for (held_out, model), group in s.groupby(["held_out", "model"], sort=True):
        chosen = group[group["chosen"]]
        if chosen.empty:
            continue
        used = chosen.iloc[0]
        ties = len(chosen) - 1
        rows.append(
            (
                str(held_out),
                str(model),
                f"{used['alpha']:g}",
                str(used["hidden"]),
                pct(used["mean_score"]),
                str(len(group)),
                str(ties) if ties else "",
            )
        )
    return [
        _Block("h2", "What the grid search chose"),
        _Block(
            "p",
            "Per held-out configuration and classifier: the chosen L2 weight and hidden "
            "layers, and their balanced accuracy in cross-validation over the training "
            "configurations (one fold per configuration). Tied candidates scored the same; "
            "the first is used.",
        ),
        _Block(
            "table",
            header=(
                "held out",
                "model",
                "alpha",
                "hidden layers",
                "CV score",
                "candidates",
                "ties",
            ),
            rows=tuple(rows),
        ),
    ]


def _paper_table(ev: Evaluation, definition: str) -> _Block:
    rows = []
    for metric, label in RATIO_LABELS.items():
        cells = [label, _denominator(ev.sweep, definition, metric)]
        for p_th in REPORT_P_TH:
            paper = PAPER_RATIOS.get(metric, {}).get(p_th)
            cells += [pct(paper) if paper is not None else "-"]
            cells += [_cell(ev.sweep, definition, "all", metric, p_th)]
        rows.append(tuple(cells))
    header = ["share of", "samples"]
    for p_th in REPORT_P_TH:
        header += [f"paper {_th(p_th)}", f"this run {_th(p_th)}"]
    return _Block("table", header=tuple(header), rows=tuple(rows))


def _comparison(ev: Evaluation, figures: dict[str, list[Path]]) -> list[_Block]:
    blocks = [
        _Block("h2", "Reactions after a misclassification: this run against the paper"),
        _Block(
            "p",
            "A sample gets the reaction of its predicted class if the classifier's "
            "probability p exceeds the threshold p_th, else the zero-g fallback (SFR). Shares "
            "of samples, pooled over the held-out configurations, with the 95 % bootstrap "
            "interval over events in brackets; '-' where the paper gives no number. The "
            "geometric definition is the paper's rule (does the reaction close the clamping "
            "angle or push against the force); the simulated one asks the simulated "
            "counterfactual reaction whether the contact force rose.",
        ),
    ]
    for definition in DEFINITIONS:
        if definition not in set(ev.sweep["definition"]):
            continue
        blocks += [_Block("h3", f"Danger by the {definition} definition")]
        blocks.append(_paper_table(ev, definition))
        for name, caption in (
            ("fig4_fca", "Figure 4 of the paper: reactions after clamping called collision"),
            ("fig5_fcb", "Figure 5 of the paper: reactions after collision called clamping"),
        ):
            blocks += _figure(figures, f"{name}_{definition}", f"{caption} ({definition}).")
    blocks += _figure(
        figures,
        "fig6_correct_geometric",
        "Figure 6 of the paper: zero-g fallback among correctly classified samples (the "
        "same for both definitions).",
    )
    return blocks


def _wrong_chain(ev: Evaluation) -> list[_Block]:
    rows = []
    for definition in DEFINITIONS:
        if definition not in set(ev.sweep["definition"]):
            continue
        for metric, label in WC_LABELS.items():
            rows.append(
                (
                    f"{label}, {definition}",
                    _denominator(ev.sweep, definition, metric),
                    *(_cell(ev.sweep, definition, "all", metric, p) for p in REPORT_P_TH),
                )
            )
    return [
        _Block("h2", "Clampings recognised but the wrong chain opened"),
        _Block(
            "p",
            "Clampings classified as clamping whose predicted chain is wrong (WC); the "
            "structure opening then opens another chain. The paper leaves this case out.",
        ),
        _Block(
            "table",
            header=("share of", "samples", *(f"this run {_th(p)}" for p in REPORT_P_TH)),
            rows=tuple(rows),
        ),
    ]


def _rates(ev: Evaluation, figures: dict[str, list[Path]]) -> list[_Block]:
    rows = []
    for definition in DEFINITIONS:
        if definition not in set(ev.sweep["definition"]):
            continue
        for metric, label in RATE_LABELS.items():
            cells = [f"{label}, {definition}"]
            for p_th in REPORT_P_TH:
                cells.append(_cell(ev.sweep, definition, "all", metric, p_th))
                cells.append(pct(sweep_value(ev.sweep, definition, metric, p_th, "worst")))
            rows.append(tuple(cells))
    header = ["share of all samples"]
    for p_th in REPORT_P_TH:
        header += [f"pooled {_th(p_th)}", f"worst {_th(p_th)}"]
    blocks = [
        _Block("h2", "How often each outcome happens overall"),
        _Block(
            "p",
            "Shares of all classified samples: a misclassification whose reaction is "
            "dangerous or less dangerous, the optimal reaction, the zero-g fallback. "
            "'worst' is the worst held-out configuration at that threshold (highest share; "
            "lowest for the optimal reaction).",
        ),
        _Block("table", header=tuple(header), rows=tuple(rows)),
    ]
    blocks += _figure(figures, "rates", "Outcome rates over p_th for both definitions.")
    return blocks


def _agreement(ev: Evaluation) -> list[_Block]:
    names = {
        "FCA": "clamping called collision",
        "FCB": "collision called clamping",
        "WC": "wrong chain",
        "all": "all misclassifications",
    }
    rows = tuple(
        (
            names.get(str(r["kind"]), str(r["kind"])),
            str(int(r["samples"])),
            pct(r["geometric_dangerous"]),
            pct(r["simulated_dangerous"]),
            pct(r["agreement"]),
        )
        for _, r in ev.agreement.iterrows()
    )
    return [
        _Block("h2", "Do the geometric rule and the simulation agree?"),
        _Block(
            "p",
            "Misclassified samples at p_th = 50 % (every misclassification reacts): the share "
            "whose reaction is dangerous by each definition, and the share on which the two "
            "definitions agree.",
        ),
        _Block(
            "table",
            header=("misclassification", "samples", "geometric", "simulated", "agree"),
            rows=rows,
        ),
    ]


def _summary(ev: Evaluation) -> list[_Block]:
    s = ev.sweep
    acc = ev.summary["accuracy"].get("all", {})
    lines = []
    if acc:
        lines.append(
            f"Pooled over the held-out configurations, {pct(acc.get('clamping'))} of the "
            f"clamping samples and {pct(acc.get('collision'))} of the collision samples are "
            f"classified right (predecessor paper: {pct(PAPER_CONTACT_CONFUSION[1][1])} and "
            f"{pct(PAPER_CONTACT_CONFUSION[0][0])})."
        )
    for kind, what in (
        ("FCA", "clampings called collision"),
        ("FCB", "collisions called clamping"),
    ):
        paper = PAPER_RATIOS[f"{kind}_DFCR"]
        for definition in DEFINITIONS:
            lo = sweep_value(s, definition, f"{kind}_DFCR", 0.50)
            hi = sweep_value(s, definition, f"{kind}_DFCR", 0.99)
            if math.isfinite(lo) or math.isfinite(hi):
                lines.append(
                    f"Of the {what}, {pct(lo)} get a dangerous reaction at p_th = 50 % and "
                    f"{pct(hi)} at 99 % by the {definition} definition (paper: "
                    f"{pct(paper[0.50])} and {pct(paper[0.99])})."
                )
    return [_Block("h2", "In short"), *(_Block("p", line) for line in lines)]


def _policies(compare_dir: Path, figure_dir: Path) -> list[_Block]:
    """Beyond the paper: the decision policies of ``prcontact compare``."""
    table = pd.read_parquet(compare_dir / "comparison.parquet")
    budgets = sorted(table["eps"].unique(), reverse=True)
    blocks = [
        _Block("h2", "Beyond the paper: other decision policies"),
        _Block(
            "p",
            "Optimal reactions (R_opt, among all samples) that each policy family keeps "
            "while its dangerous reactions (R_danger) stay within a budget, best over its "
            "parameters on the held-out configurations (the fronts, in hindsight); pooled "
            "and in the worst configuration. R_kept: the optimal reactions as a share of "
            "the samples the family classifies right.",
        ),
    ]
    header = (
        "policy",
        *(f"pooled, <= {pct(e, 1)}" for e in budgets),
        *(f"worst, <= {pct(e, 1)}" for e in budgets),
        "worst R_kept, <= 0.5 %",
    )
    for definition in DEFINITIONS:
        sel = table[table["definition"] == definition]
        if sel.empty:
            continue
        rows = []
        for method, group in sel.groupby("method"):
            opt = group.set_index(["configuration", "eps"])["R_opt"]
            kept = group.set_index(["configuration", "eps"])["R_kept"]
            rows.append(
                (
                    str(method),
                    *(
                        pct(opt.get((c, e), float("nan")))
                        for c in ("all", "worst")
                        for e in budgets
                    ),
                    pct(kept.get(("worst", 0.005), float("nan"))),
                )
            )
        blocks.append(_Block("p", f"By the {definition} definition of danger:"))
        blocks.append(_Block("table", header=header, rows=tuple(rows)))
    blocks += _ladder_blocks(compare_dir)
    blocks += _operating_point_blocks(compare_dir)
    fronts = compare_dir / "fronts.png"
    if fronts.is_file():
        target = figure_dir / "fronts.png"
        write_with(target, lambda tmp: shutil.copyfile(fronts, tmp))
        blocks.append(
            _Block("figure", text="Trade-off fronts of the decision policies.", path=target)
        )
    return blocks


def _ladder_blocks(compare_dir: Path) -> list[_Block]:
    """What each ingredient buys, and the target check."""
    path = compare_dir / "ladder.parquet"
    if not path.is_file():
        return []
    ladder = pd.read_parquet(path)
    rows = tuple(
        (
            str(r["definition"]),
            str(r["adds"]),
            pct(r["hindsight_R_opt"]),
            pct(r["hindsight_R_kept"]),
            pct(r["tuned_R_opt"]),
            pct(r["tuned_R_danger"]),
            "yes" if r["tuned_held"] else "no",
            pct(r["oracle_R_danger"]),
        )
        for _, r in ladder.iterrows()
    )
    floors = ladder.groupby("definition")["oracle_R_danger"].first()
    floor_text = " ".join(
        f"By the {d} definition even a perfect classifier's reactions are dangerous in "
        f"{pct(v)} of the worst configuration's samples (the correct reactions' own harm), "
        "so no policy that reacts can stay within a smaller budget there."
        for d, v in floors.items()
        if v > 0.005
    )
    best = ladder.groupby("definition")["hindsight_R_kept"].max()
    verdict = "; ".join(
        f"by the {d} definition the best policy keeps {pct(v)} of the optimal reactions "
        f"({'meets' if v >= 0.8 else 'misses'} the 80 % target)"
        for d, v in best.items()
    )
    held_steps = ladder[ladder["tuned_held"]]
    held = (
        "Tuned on the training configurations, the budget held in the worst configuration "
        f"for: {', '.join(sorted(set(held_steps['adds'])))}."
        if len(held_steps)
        else "Tuned on the training configurations, no step kept the budget in the worst "
        "configuration: the shift to an unseen configuration is larger than the training "
        "folds show."
    )
    return [
        _Block(
            "p",
            "One ingredient at a time, in the worst held-out configuration at R_danger <= "
            f"0.5 % (the target: <= 0.5 % dangerous reactions while >= 80 % of the correctly "
            f"classified samples keep their optimal reaction). In hindsight, {verdict}. "
            f"{held} {floor_text}",
        ),
        _Block(
            "table",
            header=(
                "danger",
                "ingredient",
                "R_opt (front)",
                "R_kept (front)",
                "R_opt (tuned)",
                "R_danger (tuned)",
                "budget held",
                "R_danger of a perfect classifier",
            ),
            rows=rows,
        ),
    ]


# the certified families shown per configuration in the report (all are in the tables)
CERTIFIED_SHOWN = (
    "class_wise",
    "time_course_ensemble_class_wise",
    "time_course_ensemble_temporal_class_wise",
)


def _operating_point_blocks(compare_dir: Path) -> list[_Block]:
    """Tuned and certified operating points, sequential decisions, the paper's ratios."""
    blocks = []
    summary_rows = ("all", "worst")
    for name, intro in (
        (
            "tuned",
            "Chosen on the training configurations only and applied to the held-out one "
            "(the honest operating points), at R_danger <= 0.5 %: did the budget hold?",
        ),
        (
            "certified",
            "Learn-then-Test (MAPIE) points certified on the training configurations' "
            "out-of-fold predictions (90 % confidence, samples treated as exchangeable), "
            "at R_danger <= 0.5 %: did the certified bound hold on the unseen "
            "configuration?",
        ),
    ):
        path = compare_dir / f"{name}.parquet"
        if not path.is_file():
            continue
        t = pd.read_parquet(path)
        t = t[np.isclose(t["eps"], 0.005)]
        if name == "certified":  # every configuration, for the families of the ladder
            t = t[t["method"].isin(CERTIFIED_SHOWN)]
        else:
            t = t[t["configuration"].isin(summary_rows)]
        rows = tuple(
            (
                str(r["definition"]),
                str(r["method"]),
                str(r["configuration"]),
                *((("yes" if r["certified"] else "no"),) if name == "certified" else ()),
                pct(r["R_opt"]),
                pct(r["R_danger"]),
                pct(r["R_fb"]),
                "yes" if r["held"] else "no",
            )
            for _, r in t.iterrows()
        )
        header = (
            "danger",
            "policy",
            "configuration",
            *(("certified",) if name == "certified" else ()),
            "R_opt",
            "R_danger",
            "R_fb",
            "held",
        )
        blocks += [_Block("p", intro), _Block("table", header=header, rows=rows)]
    path = compare_dir / "sequential.parquet"
    if path.is_file():
        t = pd.read_parquet(path)
        t = t[(t["configuration"] == "all") & np.isclose(t["eps"], 0.005)]
        deadline = t["deadline"].iloc[0] if len(t) else float("nan")
        rows = tuple(
            (
                str(r["definition"]),
                str(r["method"]),
                pct(r["E_opt"]),
                pct(r["E_danger"]),
                pct(r["E_fb"]),
                f"{1e3 * r['latency_p50']:.0f}",
                f"{1e3 * r['latency_p95']:.0f}",
                f"{1e3 * r['latency_max']:.0f}",
            )
            for _, r in t.iterrows()
        )
        blocks += [
            _Block(
                "p",
                "The tuned points (R_danger <= 0.5 %) as one decision per contact: the first "
                f"reaction within {1e3 * deadline:.0f} ms of detection, else the fallback. "
                "Shares of contacts, and the decision latency of the contacts reacted to "
                "(ms; worst configuration's percentile).",
            ),
            _Block(
                "table",
                header=(
                    "danger",
                    "policy",
                    "optimal",
                    "dangerous",
                    "fallback",
                    "latency p50",
                    "p95",
                    "max",
                ),
                rows=rows,
            ),
        ]
    path = compare_dir / "monitor.parquet"
    if path.is_file():
        t = pd.read_parquet(path)
        best = t[t["admissible"]].sort_values("E_opt", ascending=False).head(5)
        definitions = [
            c.removeprefix("worst_E_danger_") for c in t if c.startswith("worst_E_danger_")
        ]
        rows = tuple(
            (
                f"{r['t_low']:g}",
                f"{r['t_high']:g}",
                pct(r["E_opt"]),
                pct(r["worst_E_opt"]),
                *(pct(r[f"worst_E_danger_{d}"]) for d in definitions),
                "yes" if r["recommended"] else "",
            )
            for _, r in best.iterrows()
        )
        blocks += [
            _Block(
                "p",
                "Thresholds for the 1 kHz monitor (evidence since detection, one decision per "
                "contact, 100 ms deadline), chosen on these held-out predictions: the points "
                "where no configuration has more than 0.5 % of its contacts with a dangerous "
                "reaction beyond those a perfect classifier's reactions would harm there "
                "(by harm, the correct reactions harm some contacts themselves), by the most "
                "optimal contacts (compare/monitor.toml holds the recommended one). A choice "
                "in hindsight on these data.",
            ),
            _Block(
                "table",
                header=(
                    "t_low",
                    "t_high",
                    "optimal contacts",
                    "worst configuration",
                    *(f"dangerous ({d}), worst" for d in definitions),
                    "recommended",
                ),
                rows=rows,
            ),
        ]
    path = compare_dir / "ratios.parquet"
    if path.is_file():
        t = pd.read_parquet(path)
        columns = (
            ("FCA", "DFCR"),
            ("FCA", "LDFCR"),
            ("FCA", "SFR"),
            ("FCB", "DFCR"),
            ("FCB", "LDFCR"),
            ("FCB", "SFR"),
            ("correct_clamping", "SFR"),
            ("correct_collision", "SFR"),
        )
        rows = tuple(
            (
                str(r["definition"]),
                str(r["method"]),
                str(r["operating_point"]),
                *(pct(r[f"{g}_{m}"]) for g, m in columns),
            )
            for _, r in t.iterrows()
        )
        blocks += [
            _Block(
                "p",
                "The paper's ratios, pooled over the held-out configurations: the baseline at "
                "the paper's thresholds beside the best family (largest worst-configuration "
                "R_opt at 0.5 % in hindsight) at its tuned points.",
            ),
            _Block(
                "table",
                header=(
                    "danger",
                    "policy",
                    "operating point",
                    *(f"{g.replace('correct_', 'correct ')} {m}" for g, m in columns),
                ),
                rows=rows,
            ),
        ]
    return blocks


def _figure(figures: dict[str, list[Path]], stem: str, caption: str) -> list[_Block]:
    png = [p for p in figures.get(stem, []) if p.suffix == ".png"]
    return [_Block("figure", text=caption, path=png[0])] if png else []


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _markdown(blocks: list[_Block], root: Path) -> str:
    out = []
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            out.append("#" * int(b.kind[1]) + " " + b.text)
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "table":
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "|".join("---" for _ in b.header) + "|")
            out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows)
        elif b.kind == "figure" and b.path is not None:
            rel = b.path.relative_to(root).as_posix()
            svg = b.path.with_suffix(".svg").relative_to(root).as_posix()
            out.append(f"![{b.text}]({rel})\n\n*{b.text}* ([SVG]({svg}))")
        out.append("")
    return "\n".join(out)


def _inline_code(text: str) -> str:
    """Escape for HTML and turn `code` spans into <code> elements."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _html(blocks: list[_Block], title: str) -> str:
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{CSS}</style>",
        "</head>",
        "<body>",
    ]
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            out.append(f"<{b.kind}>{_inline_code(b.text)}</{b.kind}>")
        elif b.kind == "p":
            out.append(f"<p>{_inline_code(b.text)}</p>")
        elif b.kind == "table":
            out.append("<table>")
            out.append("<tr>" + "".join(f"<th>{_inline_code(h)}</th>" for h in b.header) + "</tr>")
            out.extend(
                "<tr>" + "".join(f"<td>{_inline_code(c)}</td>" for c in row) + "</tr>"
                for row in b.rows
            )
            out.append("</table>")
        elif b.kind == "figure" and b.path is not None:
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            caption = _inline_code(b.text)
            out.append(
                f'<figure><img alt="{html.escape(b.text)}" '
                f'src="data:image/png;base64,{data}">'
                f"<figcaption>{caption}</figcaption></figure>"
            )
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


def write_report(
    evaluation_dir: str | Path,
    out_dir: str | Path,
    dataset_dir: str | Path | None = None,
    compare_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write the evaluation report (Markdown and self-contained HTML) and its figures.

    Parameters
    ----------
    evaluation_dir : str or Path
        Output directory of :func:`prcontact.evaluation.evaluate`.
    out_dir : str or Path
        Where ``report.md``, ``report.html`` and ``figures/`` go.
    dataset_dir : str or Path, optional
        The dataset the evaluation ran on; if given, the report lists its events per
        configuration and case.
    compare_dir : str or Path, optional
        Output of ``prcontact compare``; if given, the report compares the decision
        policies beyond the paper's.

    Returns
    -------
    dict of str to Path
        Every written file by its path relative to ``out_dir`` (``report.md``,
        ``report.html``, ``figures/fig4_fca_geometric.png``, ...).
    """
    out = Path(out_dir)
    ev = load_evaluation(evaluation_dir)
    figure_dir = out / "figures"
    figures: dict[str, list[Path]] = {}
    available = [d for d in DEFINITIONS if d in set(ev.sweep["definition"])]
    for i, definition in enumerate(available):
        figures.update(
            save_evaluation_figures(
                ev,
                figure_dir,
                definition=definition,
                figures=None if i == 0 else DEFINITION_FIGURES,
                suffix=f"_{definition}",
            )
        )
    title = "Contact classification with a safe fallback: this run against the paper"
    blocks = [
        _Block("h1", title),
        _Block(
            "p",
            "Reproduction of 'Quantifying Uncertainties of Contact Classifications in a "
            "Human-Robot Collaboration with Parallel Robots' on simulated data, evaluated "
            "leave-one-configuration-out. Percentages are shares of classified samples "
            "(1 ms each, after detection).",
        ),
    ]
    blocks += _summary(ev)
    blocks += _inputs(ev)
    if dataset_dir is not None:
        blocks += _events(dataset_dir)
    blocks += _accuracy(ev, figures)
    blocks += _searches(ev)
    blocks += _comparison(ev, figures)
    blocks += _wrong_chain(ev)
    blocks += _rates(ev, figures)
    blocks += _agreement(ev)
    if compare_dir is not None and (Path(compare_dir) / "comparison.parquet").is_file():
        blocks += _policies(Path(compare_dir), figure_dir)
    written: dict[str, Path] = {
        "report.md": write_text(out / "report.md", _markdown(blocks, out)),
        "report.html": write_text(out / "report.html", _html(blocks, title)),
    }
    for paths in figures.values():
        for path in paths:
            written[path.relative_to(out).as_posix()] = path
    return written
