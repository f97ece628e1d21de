"""Report sections on the decision policies beyond the paper: fronts, what each
ingredient buys, tuned and certified operating points, one decision per contact and the
monitor's thresholds."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from prcontact.data.results import ResultFolder
from prcontact.io import write_with
from prcontact.report.blocks import _Block, pct
from prcontact.report.harm_section import expected_harm_blocks
from prcontact.safety.budgets import REPORTED_DEFINITIONS, TARGET_EPS
from prcontact.safety.families import family
from prcontact.safety.per_contact import RANKING


def _policies(compare_dir: Path, figure_dir: Path) -> list[_Block]:
    """The decision policies of ``prcontact compare``: every family beside the paper's,
    where the comparison analysed them (``prcontact reproduce --analyses``), and the
    monitor's settings."""
    blocks = []
    if ResultFolder(compare_dir, "compare").has("comparison"):
        blocks += _family_blocks(compare_dir, figure_dir)
    return blocks + _monitor_blocks(compare_dir)


def _family_blocks(compare_dir: Path, figure_dir: Path) -> list[_Block]:
    """Beyond the paper: the policy families, their fronts and operating points."""
    table = ResultFolder(compare_dir, "compare").table("comparison")
    budgets = sorted(table["eps"].unique(), reverse=True)
    blocks = [
        _Block("h2", "Beyond the paper: other decision policies"),
        _Block(
            "p",
            "Optimal reactions (R_opt, among all samples) that each policy family keeps "
            "while its dangerous reactions (R_danger) stay within a budget, best over its "
            "parameters on the held-out configurations (the fronts, in hindsight); pooled "
            "and in the worst configuration. R_kept: the optimal reactions as a share of "
            "the samples the family classifies right. On the robot: whether the 1 kHz "
            "monitor runs the family with the trained model files (a gate, a conformal "
            "set, temperature scaling and the paper network's ensemble are scored "
            "offline only).",
        ),
    ]
    header = (
        "policy",
        *(f"pooled, <= {pct(e, 1)}" for e in budgets),
        *(f"worst, <= {pct(e, 1)}" for e in budgets),
        "worst R_kept, <= 0.5 %",
        "on the robot",
    )
    for definition in REPORTED_DEFINITIONS:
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
                    pct(kept.get(("worst", TARGET_EPS), float("nan"))),
                    _on_robot(group),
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


def _on_robot(group) -> str:
    """'yes' where the monitor runs a family (its model files), 'offline only' else."""
    return "yes" if group["monitor_models"].iloc[0] else "offline only"


def _ladder_blocks(compare_dir: Path) -> list[_Block]:
    """What each ingredient buys, and the target check."""
    results = ResultFolder(compare_dir, "compare")
    if not results.has("ladder"):
        return []
    ladder = results.table("ladder")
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
        if v > TARGET_EPS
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
CERTIFIED_SHOWN = tuple(
    family(name)
    for name in (
        "class_wise",
        "time_course_ensemble_class_wise",
        "time_course_ensemble_temporal_class_wise",
        "time_course_ensemble_temporal_expected_harm",
    )
)


def _operating_point_blocks(compare_dir: Path) -> list[_Block]:
    """Tuned and certified operating points, sequential decisions, the paper's ratios."""
    results = ResultFolder(compare_dir, "compare")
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
        if not results.has(name):
            continue
        t = results.table(name)
        t = t[np.isclose(t["eps"], TARGET_EPS)]
        if name == "certified":  # every configuration, for the families of the ladder
            t = t[t["method"].isin([f.name for f in CERTIFIED_SHOWN])]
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
    if results.has("sequential"):
        t = results.table("sequential")
        t = t[(t["configuration"] == "all") & np.isclose(t["eps"], TARGET_EPS)]
        if "point" in t:
            t = t[t["point"] == "tuned"]
        deadline = t["deadline"].iloc[0] if len(t) else float("nan")
        rows = tuple(
            (
                str(r["definition"]),
                str(r["method"]),
                pct(r["E_opt"]),
                pct(r["E_danger"]),
                pct(r["E_fb"]),
                f"{1e3 * r['latency_p50']:.0f}",
                f"{1e3 * r['latency_max']:.0f}",
                pct(r["released_130ms"]),
                pct(r["released_300ms"]),
                pct(r["never_released"]),
            )
            for _, r in t.iterrows()
        )
        blocks += [
            _Block(
                "p",
                "The tuned points (R_danger <= 0.5 %) as one decision per contact: the first "
                f"reaction within {1e3 * deadline:.0f} ms of detection, else the retraction "
                "(the monitor's fallback). Shares of contacts, the decision latency of the "
                "contacts reacted to (ms; worst configuration's percentile), and the person's "
                "outcome: the contacts released within 130 ms and 300 ms of detection, and "
                "never within the 0.5 s branch of the decided reaction.",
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
                    "max",
                    "released 130 ms",
                    "300 ms",
                    "never",
                ),
                rows=rows,
            ),
        ]
    if results.has("ratios"):
        t = results.table("ratios")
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


def _monitor_blocks(compare_dir: Path) -> list[_Block]:
    """The 1 kHz monitor's settings as ``prcontact compare`` tuned them: its thresholds,
    deadline and fallback, and the expected-harm policy's price."""
    results = ResultFolder(compare_dir, "compare")
    blocks = [_Block("h2", "The monitor's settings, tuned on the person's outcome")]
    if results.has("monitor"):
        t = results.table("monitor")
        ranking = [c for c, _ in RANKING]
        best = (
            t[t["admissible"]]
            .sort_values(ranking, ascending=[a for _, a in RANKING], kind="stable")
            .head(8)
        )
        rows = tuple(
            (
                f"{r['t_low']:g}",
                f"{r['t_high']:g}",
                f"{1e3 * r['deadline']:.0f}",
                str(r["fallback"]),
                pct(r["released_130ms"]),
                pct(r["worst_released_130ms"]),
                pct(r["released_300ms"]),
                pct(r["never_released"]),
                pct(r["harmed"]),
                pct(r["E_opt"]),
                "yes" if r["recommended"] else "",
            )
            for _, r in best.iterrows()
        )
        blocks += [
            _Block(
                "p",
                "Settings of the 1 kHz monitor (thresholds on the evidence since detection, "
                "deadline, fallback), one decision per contact, chosen on these held-out "
                "predictions for the person: among the points where no configuration has "
                "more than 0.5 % of its contacts harmed beyond what a perfect classifier's "
                "reactions harm there (a wrong class's reaction by the paper's definitions; "
                "the reaction the robot runs, its fallback included, by harm), the most "
                "contacts released within 130 ms of detection, then within 300 ms, then the "
                "fewest harmed and the most optimal (compare/monitor.toml holds the "
                "recommended one). A choice in hindsight on these data: the closed-loop test "
                "on new configurations is the held-out figure.",
            ),
            _Block(
                "table",
                header=(
                    "t_low",
                    "t_high",
                    "deadline (ms)",
                    "fallback",
                    "released 130 ms",
                    "worst configuration",
                    "300 ms",
                    "never",
                    "harmed",
                    "optimal",
                    "recommended",
                ),
                rows=rows,
            ),
        ]
    blocks += expected_harm_blocks(compare_dir)
    return blocks if len(blocks) > 1 else []
