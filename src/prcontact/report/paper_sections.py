"""Report sections on the paper's analysis: inputs, accuracy, hyper-parameter searches,
the dangerous-reaction ratios over ``p_th`` against the paper's, the rates and the
agreement of the danger definitions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from prcontact.report.blocks import _Block, _figure, _with_interval, pct
from prcontact.report.evaluation_figures import (
    PAPER_CHAIN_DIAGONAL,
    PAPER_CONTACT_CONFUSION,
    PAPER_RATIOS,
    Evaluation,
)
from prcontact.safety.budgets import REPORTED_DEFINITIONS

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
    if "models" in s:  # prcontact evaluate --models: scored, not trained here
        models = s["models"]
        held = "no: trained on this dataset" if models["trained_on_this_dataset"] else "yes"
        rows.append(("model files (not trained here)", str(models["directory"])))
        rows.append(("models trained on", str(models["dataset"])))
        rows.append(("held out from the models' training", held))
    reactions = s.get("reactions", {})
    if "retraction_distance" in reactions:
        rows.append(("retraction distance d_react", f"{reactions['retraction_distance']:g} m"))
    if "opening_angle_rad" in reactions:
        angle = reactions["opening_angle_rad"]
        rows.append(
            ("structure-opening angle phi_SO", f"{angle:.4g} rad ({math.degrees(angle):.1f} deg)")
        )
    seconds = s.get("seconds", {})
    for name, value in seconds.get("training", {}).items():
        rows.append((f"training: {name}, every held-out unit", f"{value:.1f} s"))
    for name, value in seconds.get("grid_searches", {}).items():  # an older evaluation.json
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
    if s.empty:  # model files trained elsewhere: no grid search here
        return []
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
    for definition in REPORTED_DEFINITIONS:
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
    for definition in REPORTED_DEFINITIONS:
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
    for definition in REPORTED_DEFINITIONS:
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
