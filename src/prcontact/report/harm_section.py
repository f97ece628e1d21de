"""Report section on the expected-harm policy: what each reaction does to each class, and
how the policy that weighs it compares with class-wise thresholds on the same networks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from prcontact.data.results import ResultFolder
from prcontact.report.blocks import _Block, pct
from prcontact.safety.budgets import REPORTED_DEFINITIONS, TARGET_EPS
from prcontact.safety.families import FAMILIES, counterpart

# (class-wise thresholds, expected harm) on the same probabilities
PAIRS = tuple(
    (counterpart(f, "class_wise").name, f.name) for f in FAMILIES if f.rule == "expected_harm"
)


def _value(table, method, configuration, column, definition):
    row = table[
        (table["definition"] == definition)
        & (table["method"] == method)
        & (table["configuration"] == configuration)
        & np.isclose(table["eps"], TARGET_EPS)
    ]
    return row[column].iloc[0] if len(row) else float("nan")


def expected_harm_blocks(compare_dir: Path) -> list[_Block]:
    """The harm table, the families side by side, and the monitor's price.

    Parameters
    ----------
    compare_dir : Path
        Output of ``prcontact compare``.

    Returns
    -------
    list of _Block
        Empty for a comparison without the expected-harm policy.
    """
    results = ResultFolder(compare_dir, "compare")
    if not (Path(compare_dir) / "expected_harm.json").is_file():
        return []  # a comparison from before the policy
    found = results.json("expected_harm")
    blocks = [
        _Block("h3", "A decision that weighs harm"),
        _Block(
            "p",
            "The expected-harm policy reacts with the reaction of least expected cost under "
            "the class and chain probabilities, a harmful reaction costing 'price' optimal "
            "ones (the Bayes decision of R_opt - price x R_harm: tuning the price tunes the "
            "budget); where every reaction costs more than none, it waits, and falls back "
            "at the deadline. It learns how often each reaction harms each class from the "
            "danger labels of samples"
            + (
                ": the tuned and certified points from the training blocks' samples only "
                "(certified: half of their events learn the table, the other half certify "
                "the price), the fronts in hindsight from the held-out samples themselves"
                if results.has("comparison")
                else ""
            )
            + ". The table it runs with on the robot (compare/monitor_expected_harm.toml), "
            "learned from every sample of the data, a reaction harmful where any admitting "
            "definition of danger says so:",
        ),
        _Block(
            "table",
            header=("true class", *found["reactions"]),
            rows=tuple(
                (name, *(pct(h) for h in row))
                for name, row in zip(found["classes"], found["harm_table"], strict=True)
            ),
        ),
    ]
    if results.has("comparison"):  # the families analysed (reproduce --analyses)
        blocks += _family_table(results)
    if results.has("monitor_expected_harm"):
        t = results.table("monitor_expected_harm")
        definitions = [
            c.removeprefix("worst_E_danger_") for c in t if c.startswith("worst_E_danger_")
        ]
        shown = t[(t["E_opt"] > 0) | t["recommended"]]
        blocks += [
            _Block(
                "p",
                "The monitor's price, chosen as its thresholds are (one decision per contact, "
                "evidence since detection, no configuration over 0.5 % of its contacts "
                "dangerous beyond a perfect classifier's, the most optimal contacts), over "
                "the prices at which it reacts at all:",
            ),
            _Block(
                "table",
                header=(
                    "price",
                    "optimal contacts",
                    "worst configuration",
                    *(f"dangerous ({d}), worst" for d in definitions),
                    "admissible",
                    "recommended",
                ),
                rows=tuple(
                    (
                        f"{r['price']:.3g}",
                        pct(r["E_opt"]),
                        pct(r["worst_E_opt"]),
                        *(pct(r[f"worst_E_danger_{d}"]) for d in definitions),
                        "yes" if r["admissible"] else "no",
                        "yes" if r["recommended"] else "",
                    )
                    for _, r in shown.iterrows()
                ),
            ),
        ]
    return blocks


def _family_table(results: ResultFolder) -> list[_Block]:
    """Each threshold family beside the expected-harm policy on the same probabilities."""
    table = results.table("comparison")
    points = {k: results.table(k) for k in ("tuned", "certified") if results.has(k)}
    sequential = results.table("sequential") if results.has("sequential") else None
    rows = []
    for definition in REPORTED_DEFINITIONS:
        for pair in PAIRS:
            for method in pair:
                here = (table["method"] == method) & (table["definition"] == definition)
                if not here.any():
                    continue
                row = [
                    definition,
                    method,
                    pct(_value(table, method, "worst", "R_opt", definition)),
                ]
                for kind, t in points.items():
                    held = _value(t, method, "worst", "held", definition)
                    row += [
                        pct(_value(t, method, "worst", "R_opt", definition)),
                        pct(_value(t, method, "worst", "R_danger", definition)),
                        "" if held != held else ("yes" if held else "no"),
                    ]
                    if sequential is not None and "point" in sequential:
                        per_contact = sequential[sequential["point"] == kind]
                        row += [
                            pct(_value(per_contact, method, "all", "E_opt", definition)),
                            pct(_value(per_contact, method, "all", "E_danger", definition)),
                        ]
                rows.append(tuple(row))
    header = ["danger", "policy", "hindsight, worst R_opt"]
    for kind in points:
        header += [f"{kind}: worst R_opt", "worst R_danger", "held"]
        if sequential is not None and "point" in sequential:
            header += ["per contact: optimal", "dangerous"]
    return [
        _Block(
            "p",
            "Each threshold family beside the expected-harm policy on the same "
            "probabilities, at R_danger <= 0.5 %: the best point in hindsight in the worst "
            "held-out block; the point tuned on the training blocks (price and harm table "
            "from their samples; the budget must hold in the worst training configuration); "
            "the Learn-then-Test point certified on them (90 % confidence); and each as one "
            "decision per contact (pooled over the held-out blocks).",
        ),
        _Block("table", header=tuple(header), rows=tuple(rows)),
    ]
