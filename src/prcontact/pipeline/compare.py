"""Comparing decision policies on the held-out configurations: fronts, budgets, figure.

Reads an evaluation directory (``prcontact evaluate``) and writes into ``out`` the
monitor's settings (``monitor*``, ``decisions``, ``policy_outcomes``, ``outcome_*``,
``draws``, ``expected_harm.json``) and, with ``families`` (the default; ``make reproduce``
runs them with ``--analyses``), every policy family's analysis (``points``,
``comparison``, ``tuned``, ``certified``, ``sequential``, ``ratios``, ``ladder``,
``self_check.json``, ``fronts``)::

    points.parquet      every operating point of every policy family
                        (prcontact.safety.fronts), per danger definition and
                        configuration (names, all, worst)
    comparison.parquet  R_opt at R_danger <= 1 %, 0.5 % and 0.1 % per family and
                        configuration (best points in hindsight: the fronts), and the
                        model files with which the monitor runs the family
                        (``monitor_models``; empty: scored offline only)
    tuned.parquet       operating points chosen on the training configurations only,
                        scored on the held-out one (did the budget hold?)
    certified.parquet   Learn-then-Test operating points (prcontact.safety.certify),
                        certified on the training configurations: did the bound hold?
    sequential.parquet  the tuned and the certified points (``point``) as one decision
                        per contact within the deadline: outcomes per contact and the
                        decision latency (prcontact.safety.ladder, as the next two)
    ratios.parquet      the paper's ratios (DFCR, LDFCR, SFR per group) of the baseline
                        at p_th = 0.5 / 0.75 / 0.99 and of the best tuned method
    ladder.parquet      what each ingredient buys: R_opt at R_danger <= 0.5 % in the
                        worst configuration, tuned and in hindsight, step by step
    monitor.parquet     the monitor's thresholds, deadline and fallback over a grid,
                        one decision per contact, with the person's outcome
                        (prcontact.safety.per_contact.monitor_thresholds)
    monitor.toml        the recommended ones, as a monitor file's [decision] table
    decisions.parquet   what the recommended settings decide for each contact, when
                        the contact is released, and the outcome by every definition
                        of danger (``probability``: the column they decide on)
    policy_outcomes.parquet
                        the person's outcome per contact under the recommended monitor,
                        its thresholds with the zero-g fallback, the paper's rule and a
                        perfect classifier (the report's first screen)
    monitor_expected_harm.parquet, monitor_expected_harm.toml
                        the same for the expected-harm policy over a grid of prices,
                        with the harm table of every sample of the data (harmful by
                        any admitting definition)
    monitor_outcome.parquet, monitor_outcome.toml
                        the same for the outcome policy, scored with an outcome model
                        held out per unit (outcome_held_out.parquet: each sample's
                        probabilities)
    outcome_model.json  the outcome model learned from every unit, for the monitor
    draws.parquet       the recommended monitor's outcome on the held-out predictions of
                        each training draw (with the evaluation's draw_predictions)
    self_check.json     temperature scaling keeps each configuration's front (max gap)
    expected_harm.json  the harm table of the monitor's expected-harm policy and its
                        recommended price
    fronts.png, .svg    R_opt against R_danger of the families, pooled and worst
                        (prcontact.report.fronts_figure)

The analysis is in :mod:`prcontact.safety` and the figure in :mod:`prcontact.report`;
this module runs the tasks in parallel and writes what they return.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.reactions import CLASS_REACTIONS
from prcontact.data.predictions import (
    MONITOR_SOURCE,
    SOURCES,
    source_of,
    validate_predictions,
)
from prcontact.data.results import ResultFolder
from prcontact.io import write_text
from prcontact.learn.outcome_model import (
    fit_outcome_model,
    held_out_outcomes,
    outcome_targets,
    save_outcome_model,
    training_rows,
)
from prcontact.monitor.config import DecisionConfig, HarmTable, MonitorConfig
from prcontact.monitor.policy import HARM_CLASSES, OUTCOME_TARGETS, ThresholdPolicy
from prcontact.pipeline.progress import steps
from prcontact.report.fronts_figure import save_front_figure
from prcontact.safety.budgets import ADMITTING_DEFINITIONS, DEFINITIONS
from prcontact.safety.certify import add_conformal_p_values
from prcontact.safety.decision import CrossFittedOutcomePolicy, SequentialPolicy
from prcontact.safety.expected_harm import harm_table
from prcontact.safety.families import FAMILIES, Family, family
from prcontact.safety.fronts import comparison, policy_points, temperature_self_check
from prcontact.safety.ladder import best_family, held_out_points, summarise_held_out
from prcontact.safety.outcome import release_summary
from prcontact.safety.per_contact import (
    DEADLINE,
    contact_decisions,
    contact_outcomes,
    monitor_outcome_prices,
    monitor_prices,
    monitor_thresholds,
    oracle_decisions,
)

# the outcome model compare writes into its directory
OUTCOME_MODEL = "outcome_model.json"
# what the 1 kHz monitor classifies with by default: the time-course ensemble's mean
MONITOR_PROBABILITY = MONITOR_SOURCE.column
# what the families' analysis writes (compare(families=True)), beside the fronts figure
FAMILY_RESULTS = (
    "points",
    "comparison",
    "tuned",
    "certified",
    "sequential",
    "ratios",
    "ladder",
    "self_check",
)


@dataclass(frozen=True)
class CompareResult:
    """What :func:`compare` wrote: each table (``<field>.parquet``; None where it wrote
    none) and its recommendations.

    Attributes
    ----------
    monitor, monitor_expected_harm, monitor_outcome : pandas.DataFrame
        The monitor's settings over their grids (thresholds, prices of the expected-harm
        policy, prices of the outcome policy), one decision per contact.
    outcome_held_out : pandas.DataFrame
        Each sample's outcome probabilities, the outcome model held out per unit.
    decisions, policy_outcomes, draws : pandas.DataFrame or None
        The recommended monitor's decisions per contact, the person's outcome under it
        and the policies it is compared with, its outcome on each training draw (None
        without a recommendation; ``draws`` also without draw predictions).
    points, comparison, tuned, certified, sequential, ratios, ladder : pandas.DataFrame or None
        The families' analysis (None without ``families``; ``tuned`` to ``ladder`` also
        without inner predictions).
    self_check : dict
        Per definition of danger, :func:`~prcontact.safety.fronts.temperature_self_check`.
    best : dict of str to str
        Per definition of danger, the best family the monitor runs
        (:func:`~prcontact.safety.ladder.best_family`).
    recommended, recommended_expected_harm, recommended_outcome : dict or None
        The recommended thresholds, expected-harm price and outcome price with their
        deadline, fallback and outcome (None where no grid point is admissible).
    figures : tuple of Path
        The fronts figure's files.
    """

    monitor: pd.DataFrame
    monitor_expected_harm: pd.DataFrame
    monitor_outcome: pd.DataFrame
    outcome_held_out: pd.DataFrame
    self_check: dict
    best: dict[str, str]
    recommended: dict | None
    recommended_expected_harm: dict | None
    recommended_outcome: dict | None
    figures: tuple[Path, ...]
    decisions: pd.DataFrame | None = None
    policy_outcomes: pd.DataFrame | None = None
    draws: pd.DataFrame | None = None
    points: pd.DataFrame | None = None
    comparison: pd.DataFrame | None = None
    tuned: pd.DataFrame | None = None
    certified: pd.DataFrame | None = None
    sequential: pd.DataFrame | None = None
    ratios: pd.DataFrame | None = None
    ladder: pd.DataFrame | None = None


def compare(
    evaluation_dir: str | Path,
    out: str | Path,
    n_jobs: int = -1,
    progress: bool = True,
    families: bool = True,
) -> CompareResult:
    """Operating points, fronts and budgets of every policy family; writes the files above.

    Parameters
    ----------
    evaluation_dir : str or Path
        Output of ``prcontact evaluate``.
    out : str or Path
        Output directory.
    n_jobs : int
        Worker processes; -1 for every core.
    progress : bool
        Show a progress bar over the tasks.
    families : bool
        Also analyse every policy family (fronts, tuned and certified points, the
        paper's ratios, the ladder); without, only the monitor's settings are tuned.

    Returns
    -------
    CompareResult
        The tables written and the monitor's recommendations.
    """
    evaluation, out = ResultFolder(evaluation_dir, "evaluation"), Path(out)
    results = ResultFolder(out, "compare")
    predictions = _predictions(evaluation, "predictions")
    inner = _predictions(evaluation, "inner_predictions")
    if families and inner is not None:
        sources = {
            f.name: f.probability
            for f in FAMILIES
            if f.rule == "conformal" and f.probability in inner and f.probability in predictions
        }
        predictions = add_conformal_p_values(predictions, inner, sources)
    members = evaluation.json("evaluation")["training"]["ensemble_members"]
    frames = {name: [] for name in ("points", "comparison", "tuned", "certified")}
    frames.update(sequential=[], ratios=[], ladder=[])
    checks, best = {}, {}
    dangers = {d: evaluation.table(f"danger_{d}").set_index("sample") for d in DEFINITIONS}
    releases = evaluation.table("release").set_index("sample")
    # the monitor's deadline is chosen among the decision instants that have branches
    instants = np.unique(releases["instant"].dropna().to_numpy())
    deadlines = tuple(float(t) for t in instants if t <= DEADLINE + 1e-9)
    # the fronts per definition of danger, the tuned and certified points per definition
    # and held-out unit, the monitor's thresholds and its expected-harm price:
    # independent tasks, enough of them to keep every core busy
    column = MONITOR_PROBABILITY if MONITOR_PROBABILITY in predictions else SOURCES["paper"].column
    # the expected-harm policy, with what the reactions did to every contact of the data:
    # harmful where any admitting definition says so: the monitor must be safe by each
    any_danger = _dangerous_by_any({d: dangers[d] for d in ADMITTING_DEFINITIONS})
    harm = harm_table(predictions, any_danger)
    units = sorted(inner["outer"].unique()) if families and inner is not None else []
    # the outcome policy's model, held out per unit: what each reaction did, per sample
    # (dangerous by any admitting definition, as the expected-harm policy's table)
    seed = int(evaluation.json("evaluation")["training"]["random_state"])
    targets = outcome_targets(predictions, any_danger, releases)
    outcome_units = sorted(predictions["configuration"].astype(str).unique())
    tasks = {
        "monitor": delayed(monitor_thresholds)(predictions, dangers, column, releases, deadlines),
        "monitor_expected_harm": delayed(monitor_prices)(
            predictions, dangers, column, harm, releases, deadlines
        ),
    }
    if families:
        tasks |= {
            ("fronts", definition): delayed(_fronts)(predictions, danger)
            for definition, danger in dangers.items()
        }
    tasks |= {
        ("held_out", definition, unit): delayed(held_out_points)(
            inner[inner["outer"] == unit],
            predictions[predictions["configuration"] == unit],
            danger,
            releases.loc[predictions.loc[predictions["configuration"] == unit, "sample"]],
        )
        for definition, danger in dangers.items()
        for unit in units
    }
    tasks |= {
        ("outcome", unit): delayed(held_out_outcomes)(predictions, targets, column, unit, seed)
        for unit in outcome_units
    }
    parallel = Parallel(
        n_jobs=min(n_jobs, len(tasks)) if n_jobs > 0 else n_jobs, return_as="generator"
    )
    with steps("comparison", len(tasks), progress) as step:
        done = {}
        # the generator yields in the order of the tasks
        for key, result in zip(tasks, parallel(tasks.values()), strict=True):
            done[key] = result
            step(f"{len(done)} of {len(tasks)} tasks")
    held_out = _held_out_table(
        predictions, outcome_units, [done["outcome", unit] for unit in outcome_units]
    )
    on_monitor = [f.name for f in FAMILIES if _monitor_models(f, members) is not None]
    for definition, danger in dangers.items() if families else ():
        found, check = done["fronts", definition]
        if check is not None:
            checks[definition] = check
        best[definition] = best_family(found["comparison"], on_monitor)
        parts = [done["held_out", definition, unit] for unit in units]
        if parts:
            found.update(
                summarise_held_out(
                    parts, found["comparison"], predictions, danger, best[definition]
                )
            )
        for name, frame in found.items():
            frame.insert(0, "definition", definition)
            frames[name].append(frame)
    tables = {k: pd.concat(v, ignore_index=True) for k, v in frames.items() if v}
    if "comparison" in tables:
        tables["comparison"]["monitor_models"] = tables["comparison"]["method"].map(
            lambda method: ", ".join(_monitor_models(family(method), members) or [])
        )
    models = source_of(column).model_files(members)
    tables["monitor"] = done["monitor"]
    tables["monitor_expected_harm"] = done["monitor_expected_harm"]
    recommended = _write_monitor_config(tables["monitor"], column, models, out / "monitor.toml")
    if recommended is None:  # no decisions of an earlier run's recommendation either
        (out / "decisions.parquet").unlink(missing_ok=True)
    else:
        policy = ThresholdPolicy(
            recommended["t_low"], recommended["t_high"], probability=column, evidence=True
        )
        decisions = contact_decisions(
            policy,
            predictions,
            dangers,
            releases,
            recommended["deadline"],
            recommended["fallback"],
        )
        tables["decisions"] = decisions.assign(probability=column)
        tables["policy_outcomes"] = _policy_outcomes(
            predictions, dangers["harm"], releases, recommended, column
        )
        drawn = _predictions(evaluation, "draw_predictions")
        if drawn is not None:
            tables["draws"] = _draw_outcomes(
                predictions,
                drawn,
                dangers["harm"],
                releases,
                recommended,
                column,
            )
    recommended_harm = _write_monitor_config(
        tables["monitor_expected_harm"],
        column,
        models,
        out / "monitor_expected_harm.toml",
        harm,
    )
    tables["outcome_held_out"] = held_out.reset_index(names="row")
    tables["monitor_outcome"] = monitor_outcome_prices(
        predictions, dangers, column, held_out, releases, deadlines
    )
    final = fit_outcome_model(*training_rows(predictions, targets), seed)
    save_outcome_model(
        out / OUTCOME_MODEL,
        final,
        {"probability": column, "random_state": seed, "units": outcome_units},
    )
    recommended_outcome = _write_monitor_config(
        tables["monitor_outcome"], column, models, out / "monitor_outcome.toml", outcome=True
    )
    if recommended is not None and recommended_outcome is not None:
        tables["policy_outcomes"] = pd.concat(
            [
                tables["policy_outcomes"],
                _outcome_policy_outcomes(
                    predictions, dangers["harm"], releases, held_out, recommended_outcome
                ),
            ],
            ignore_index=True,
        )
    for name, frame in tables.items():
        results.write_table(name, frame)
    if families:
        results.write_json("self_check", checks)
    else:
        results.remove(*FAMILY_RESULTS)
        for suffix in (".png", ".svg"):
            (out / f"fronts{suffix}").unlink(missing_ok=True)
    results.write_json(
        "expected_harm",
        {
            "classes": list(HARM_CLASSES),
            "reactions": list(CLASS_REACTIONS),
            "harm_table": harm.tolist(),
            "recommended": recommended_harm,
        },
    )
    figures = save_front_figure(tables["points"], out / "fronts") if families else []
    return CompareResult(
        **tables,
        self_check=checks,
        best=best,
        recommended=recommended,
        recommended_expected_harm=recommended_harm,
        recommended_outcome=recommended_outcome,
        figures=tuple(figures),
    )


def _fronts(
    predictions: pd.DataFrame, danger: pd.DataFrame
) -> tuple[dict[str, pd.DataFrame], dict | None]:
    """The points and the comparison of one definition of danger, and its temperature
    self-check."""
    points = policy_points(predictions, danger)
    check = None
    if SOURCES["temperature"].column in predictions:
        check = temperature_self_check(predictions, danger)
    return {"points": points, "comparison": comparison(points)}, check


def _policy_outcomes(
    predictions: pd.DataFrame,
    harm: pd.DataFrame,
    releases: pd.DataFrame,
    recommended: dict,
    column: str,
) -> pd.DataFrame:
    """The person's outcome per contact of the policies the report's first screen
    compares (``policy`` names each)."""
    chosen = ThresholdPolicy(recommended["t_low"], recommended["t_high"], column, evidence=True)
    paper = ThresholdPolicy(0.01, 0.99, SOURCES["paper"].column)
    named = [
        (
            _recommended_label(recommended),
            SequentialPolicy(chosen, recommended["deadline"]).predict_action(predictions),
            recommended["fallback"],
        ),
        (
            "its thresholds, zero-g at 100 ms",
            SequentialPolicy(chosen, DEADLINE).predict_action(predictions),
            "zero_g",
        ),
        (
            "the paper's rule (p_th = 0.99), zero-g at 100 ms",
            SequentialPolicy(paper, DEADLINE).predict_action(predictions),
            "zero_g",
        ),
        ("a perfect classifier at detection", oracle_decisions(predictions), "zero_g"),
    ]
    return pd.concat(
        [
            contact_outcomes(decided, predictions, harm, releases, fallback)
            .reset_index()
            .assign(policy=label)
            for label, decided, fallback in named
        ],
        ignore_index=True,
    )


def _held_out_table(
    predictions: pd.DataFrame, units: list[str], parts: list[np.ndarray]
) -> pd.DataFrame:
    """The held-out outcome probabilities of each unit (:func:`held_out_outcomes`), as
    one table indexed like ``predictions``."""
    of_unit = predictions["configuration"].astype(str)
    frames = [
        pd.DataFrame(part, index=predictions.index[of_unit == unit], columns=list(OUTCOME_TARGETS))
        for unit, part in zip(units, parts, strict=True)
    ]
    return pd.concat(frames).loc[predictions.index]


def _recommended_label(recommended: dict) -> str:
    """The recommended monitor's name in the tables of the person's outcome."""
    wait = f"{1e3 * recommended['deadline']:.0f} ms"
    return f"the recommended monitor ({recommended['fallback']} at {wait})"


def _draw_outcomes(
    predictions: pd.DataFrame,
    drawn: pd.DataFrame,
    harm: pd.DataFrame,
    releases: pd.DataFrame,
    recommended: dict,
    column: str,
) -> pd.DataFrame:
    """The recommended monitor's outcome on the held-out predictions of every training
    draw (draw 0: the evaluation's own; :func:`prcontact.learn.evaluate.add_draw_fits`),
    one row per draw."""
    policy = ThresholdPolicy(recommended["t_low"], recommended["t_high"], column, evidence=True)
    rows = []
    tables = [(0, predictions), *((int(k), t) for k, t in drawn.groupby("draw"))]
    for k, table in tables:
        table = table.reset_index(drop=True)
        decided = SequentialPolicy(policy, recommended["deadline"]).predict_action(table)
        o = contact_outcomes(decided, table, harm, releases, recommended["fallback"])
        summary = release_summary(o["t_free"].to_numpy(dtype=float))
        rows.append({"draw": k, **summary, "harmed": float(o["harmed"].mean())})
    return pd.DataFrame(rows).assign(policy=_recommended_label(recommended))


def _outcome_policy_outcomes(
    predictions: pd.DataFrame,
    harm: pd.DataFrame,
    releases: pd.DataFrame,
    held_out: pd.DataFrame,
    recommended: dict,
) -> pd.DataFrame:
    """The person's outcome per contact under the recommended outcome policy (its price,
    deadline and fallback), its model held out per unit."""
    policy = CrossFittedOutcomePolicy(held_out, recommended["price"])
    deadline, fallback = recommended["deadline"], recommended["fallback"]
    decided = SequentialPolicy(policy, deadline).predict_action(predictions)
    label = (
        f"the outcome policy (price {recommended['price']:.3g}, {fallback.replace('_', '-')} "
        f"at {1000 * deadline:.0f} ms, model held out)"
    )
    return (
        contact_outcomes(decided, predictions, harm, releases, fallback)
        .reset_index()
        .assign(policy=label)
    )


def _dangerous_by_any(dangers: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """A danger table that marks a reaction where any definition does."""
    tables = list(dangers.values())
    out = tables[0].copy()
    for table in tables[1:]:
        out = out | table.loc[out.index, out.columns]
    return out


def _monitor_models(of: Family, members: int) -> tuple[str, ...] | None:
    """The model files with which the monitor runs a family (None: scored offline only:
    a gate, a conformal set, temperature scaling, the paper network's ensemble)."""
    return source_of(of.probability).model_files(members) if of.has_policy else None


def _predictions(evaluation: ResultFolder, name: str) -> pd.DataFrame | None:
    """A prediction table of the evaluation, checked against its schema (None where the
    evaluation wrote none, as it does for the optional ones)."""
    if name != "predictions" and not evaluation.has(name):
        return None
    frame = evaluation.table(name)
    validate_predictions(frame, name, str(evaluation.root / f"{name}.parquet"))
    return frame


def _write_monitor_config(
    table: pd.DataFrame,
    column: str,
    models: tuple[str, ...],
    path: Path,
    harm: np.ndarray | None = None,
    outcome: bool = False,
) -> dict | None:
    """The recommended point as a monitor file: the networks of ``column`` and the
    ``[decision]`` table (the thresholds; with ``harm`` the expected-harm policy; with
    ``outcome`` the outcome policy and its model file)."""
    chosen = table[table["recommended"]]
    if chosen.empty:
        path.unlink(missing_ok=True)
        return None
    row = chosen.iloc[0]
    danger = ", ".join(
        f"{c.removeprefix('worst_E_danger_')} {row[c]:.1%}"
        for c in table.columns
        if c.startswith("worst_E_danger_")
    )
    what = "The outcome policy" if outcome else "Thresholds"
    what = what if harm is None else "The expected-harm policy"
    header = (
        f"{what} for the contact monitor, chosen by prcontact compare on the held-out\n"
        f"predictions of {column}, one decision per contact, for the person's outcome\n"
        f"under a harm budget: {row['released_130ms']:.1%} of the contacts released within\n"
        f"130 ms of detection, {row['released_300ms']:.1%} within 300 ms; harmed "
        f"{row['harmed']:.1%} (beyond a\nperfect classifier: "
        f"{row['worst_excess_harmed']:.1%} in the worst configuration); "
        f"{row['E_opt']:.1%} optimal;\n"
        f"dangerous in the worst configuration: {danger}.\n"
        "Use with --config."
    )
    if outcome:
        header += "\nThe outcome model is read from a models directory beside this one."
    if harm is not None:
        header += (
            "\n[decision.harm]: the share of the samples of each class that retraction,\n"
            "structure_opening_1, _2, _3 harm, by any admitting definition of danger."
        )
    if outcome:
        parameters = ("price",)
        decision = {"kind": "outcome", "price": float(row["price"])}
    elif harm is None:
        parameters = ("t_low", "t_high")
        decision = {
            "kind": "threshold",
            "t_low": float(row["t_low"]),
            "t_high": float(row["t_high"]),
        }
    else:
        parameters = ("price",)
        rows = [tuple(round(float(v), 6) for v in values) for values in harm]
        decision = {
            "kind": "expected_harm",
            "price": float(row["price"]),
            "harm": HarmTable(*rows),
        }
    config = MonitorConfig(
        decision=DecisionConfig(
            **decision,
            evidence=True,
            deadline=float(row["deadline"]),
            fallback=str(row["fallback"]),
        ),
        contact_models=tuple(models),
        outcome_model=f"../{path.parent.name}/{OUTCOME_MODEL}" if outcome else "",
    )
    text = config.to_toml(header)
    write_text(path, text)
    figures = ("deadline", "E_opt", "worst_E_opt", "released_130ms", "released_300ms", "harmed")
    return {
        **{k: float(row[k]) for k in (*parameters, *figures)},
        "fallback": str(row["fallback"]),
    }
