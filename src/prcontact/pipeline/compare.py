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
                        decision latency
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
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from joblib import Parallel, delayed

from prcontact.control.reactions import CLASS_REACTIONS
from prcontact.data.results import ResultFolder
from prcontact.errors import PrcontactError
from prcontact.io import write_text, write_with
from prcontact.learn.outcome_model import (
    fit_outcome_model,
    held_out_outcomes,
    outcome_targets,
    save_outcome_model,
    training_rows,
)
from prcontact.monitor.config import DecisionConfig, HarmTable, MonitorConfig
from prcontact.monitor.networks import TICK_STATE
from prcontact.monitor.policy import HARM_CLASSES, OUTCOME_TARGETS, ThresholdPolicy
from prcontact.pipeline.evaluation import monitor_models
from prcontact.pipeline.progress import steps
from prcontact.safety.budgets import ADMITTING_DEFINITIONS, DEFINITIONS, TARGET_EPS
from prcontact.safety.certify import add_conformal_p_values, certified_points
from prcontact.safety.decision import CrossFittedOutcomePolicy, SequentialPolicy
from prcontact.safety.expected_harm import harm_table
from prcontact.safety.fronts import (
    comparison,
    exact_threshold_front,
    expected_harm_family,
    front,
    is_expected_harm_family,
    is_threshold_family,
    policy_points,
    reaction_outcomes,
    threshold_policy,
)
from prcontact.safety.operating_points import (
    operating_policy,
    paper_ratios,
    summarise_operating_points,
    tuned_operating_points,
)
from prcontact.safety.outcome import release_summary
from prcontact.safety.per_contact import (
    DEADLINE,
    contact_decisions,
    contact_outcomes,
    monitor_outcome_prices,
    monitor_prices,
    monitor_thresholds,
    oracle_decisions,
    oracle_summary,
    sequential_summary,
)

# the outcome model compare writes into its directory
OUTCOME_MODEL = "outcome_model.json"
# one ingredient at a time, from the paper to everything (method, what it adds)
LADDER = (
    ("baseline", "the paper: one p_th on F_ext_hat"),
    ("class_wise", "+ class-wise thresholds"),
    ("ensemble_class_wise", "+ deep ensemble"),
    ("time_course_ensemble_class_wise", "+ time-course features"),
    ("time_course_ensemble_temporal_class_wise", "+ evidence since detection"),
    ("time_course_ensemble_temporal_expected_harm", "+ least expected harm, not thresholds"),
)
# what the 1 kHz monitor classifies with by default: the time-course ensemble's mean
MONITOR_PROBABILITY = "p_clamping_time_course_ensemble"
# conformal p-values: column prefix -> probability column they calibrate
CONFORMAL_SOURCES = {
    "conformal": "p_clamping",
    "time_course_ensemble_conformal": "p_clamping_time_course_ensemble",
}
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
# the families drawn in the figure (all are in the tables)
STYLES = {
    "baseline": ("k", "-", "paper: single p_th"),
    "temperature": ("tab:gray", ":", "temperature scaled, single p_th"),
    "class_wise": ("tab:red", "-", "class-wise thresholds"),
    "temporal_class_wise": ("tab:pink", "-", "class-wise on the evidence since detection"),
    "ensemble_class_wise": ("tab:olive", "-", "deep ensemble, class-wise"),
    "ensemble_disagreement": ("tab:purple", "--", "deep ensemble, p_th + disagreement"),
    "familiarity_gate": ("tab:brown", "--", "p_th + unfamiliar-input gate"),
    "conformal": ("tab:cyan", "--", "class-conditional conformal sets"),
    "time_course_class_wise": ("tab:blue", "-", "time course, class-wise"),
    "time_course_ensemble_class_wise": ("tab:green", "-", "time course + ensemble, class-wise"),
    "time_course_ensemble_temporal_class_wise": (
        "tab:orange",
        "-",
        "time course + ensemble, class-wise on the evidence",
    ),
    "time_course_ensemble_conformal": ("tab:green", "--", "time course + ensemble, conformal"),
    "time_course_ensemble_temporal_expected_harm": (
        "tab:red",
        "-.",
        "time course + ensemble, least expected harm on the evidence",
    ),
}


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


def compare(
    evaluation_dir: str | Path,
    out: str | Path,
    n_jobs: int = -1,
    progress: bool = True,
    families: bool = True,
) -> dict:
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
    dict
        ``comparison``, ``tuned``, ``certified``, ``ladder`` (records; empty without
        ``families``), ``self_check``, ``best`` (the best tuned method at the target
        budget), the monitor's recommendations and the figure files.
    """
    evaluation, out = ResultFolder(evaluation_dir, "evaluation"), Path(out)
    results = ResultFolder(out, "compare")
    predictions = evaluation.table("predictions")
    inner = evaluation.table("inner_predictions") if evaluation.has("inner_predictions") else None
    if families and inner is not None:
        sources = {k: v for k, v in CONFORMAL_SOURCES.items() if v in inner and v in predictions}
        predictions = add_conformal_p_values(predictions, inner, sources)
    members = evaluation.json("evaluation")["training"]["ensemble_members"]
    frames = {name: [] for name in ("points", "comparison", "tuned", "certified")}
    frames.update(sequential=[], ratios=[], ladder=[])
    checks = {}
    dangers = {d: evaluation.table(f"danger_{d}").set_index("sample") for d in DEFINITIONS}
    releases = evaluation.table("release").set_index("sample")
    # the monitor's deadline is chosen among the decision instants that have branches
    instants = np.unique(releases["instant"].dropna().to_numpy())
    deadlines = tuple(float(t) for t in instants if t <= DEADLINE + 1e-9)
    # the fronts per definition of danger, the tuned and certified points per definition
    # and held-out unit, the monitor's thresholds and its expected-harm price:
    # independent tasks, enough of them to keep every core busy
    column = MONITOR_PROBABILITY if MONITOR_PROBABILITY in predictions else "p_clamping"
    # the expected-harm policy, with what the reactions did to every contact of the data:
    # harmful where any admitting definition says so: the monitor must be safe by each
    any_danger = _dangerous_by_any({d: dangers[d] for d in ADMITTING_DEFINITIONS})
    harm = harm_table(predictions, any_danger)
    units = sorted(inner["outer"].unique()) if families and inner is not None else []
    missing = [c for c in TICK_STATE if c not in predictions]
    if missing:
        raise PrcontactError(
            f"{evaluation_dir}: the predictions lack {missing}, which the outcome policy "
            "learns from; run prcontact evaluate again"
        )
    # the outcome policy's model, held out per unit: what each reaction did, per sample
    # (dangerous by any admitting definition, as the expected-harm policy's table)
    seed = int(evaluation.json("evaluation")["training"]["random_state"])
    targets = outcome_targets(predictions, any_danger, releases)
    outcome_units = sorted(predictions["configuration"].astype(str).unique())
    tasks = [
        delayed(monitor_thresholds)(predictions, dangers, column, releases, deadlines),
        delayed(monitor_prices)(predictions, dangers, column, harm, releases, deadlines),
    ]
    if families:
        tasks += [delayed(_fronts)(predictions, danger) for danger in dangers.values()]
    tasks += [
        delayed(_held_out_points)(
            inner[inner["outer"] == unit],
            predictions[predictions["configuration"] == unit],
            danger,
            releases.loc[predictions.loc[predictions["configuration"] == unit, "sample"]],
        )
        for danger in dangers.values()
        for unit in units
    ]
    tasks += [
        delayed(held_out_outcomes)(predictions, targets, column, unit, seed)
        for unit in outcome_units
    ]
    parallel = Parallel(
        n_jobs=min(n_jobs, len(tasks)) if n_jobs > 0 else n_jobs, return_as="generator"
    )
    with steps("comparison", len(tasks), progress) as step:
        done = []
        for result in parallel(tasks):
            done.append(result)
            step(f"{len(done)} of {len(tasks)} tasks")
    monitor, monitor_harm, *done = done
    held_out = _held_out_table(predictions, outcome_units, done[len(done) - len(outcome_units) :])
    done = done[: len(done) - len(outcome_units)]
    for k, (definition, danger) in enumerate(dangers.items() if families else ()):
        found, check = done[k]
        if check is not None:
            checks[definition] = check
        parts = done[len(dangers) + k * len(units) : len(dangers) + (k + 1) * len(units)]
        if parts:
            found.update(_summarised(parts, found["comparison"], predictions, danger, members))
        for name, frame in found.items():
            frame.insert(0, "definition", definition)
            frames[name].append(frame)
    tables = {k: pd.concat(v, ignore_index=True) for k, v in frames.items() if v}
    if "comparison" in tables:
        tables["comparison"]["monitor_models"] = tables["comparison"]["method"].map(
            lambda method: ", ".join(_monitor_models(method, members) or [])
        )
    models = monitor_models(column, members)
    tables["monitor"], tables["monitor_expected_harm"] = monitor, monitor_harm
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
        if evaluation.has("draw_predictions"):
            tables["draws"] = _draw_outcomes(
                predictions,
                evaluation.table("draw_predictions"),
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

    def records(name):
        return json.loads(tables[name].to_json(orient="records")) if name in tables else []

    return {
        "comparison": records("comparison"),
        "tuned": records("tuned"),
        "certified": records("certified"),
        "ladder": records("ladder"),
        "best": {
            d: _best(g, members)
            for d, g in (tables["comparison"].groupby("definition") if families else ())
        },
        "self_check": checks,
        "monitor": recommended,
        "monitor_expected_harm": recommended_harm,
        "monitor_outcome": recommended_outcome,
        "figures": [str(f) for f in figures],
    }


def _fronts(
    predictions: pd.DataFrame, danger: pd.DataFrame
) -> tuple[dict[str, pd.DataFrame], dict | None]:
    """The points and the comparison of one definition of danger, and its temperature
    self-check."""
    points = policy_points(predictions, danger)
    check = None
    if "p_clamping_temperature" in predictions:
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
    paper = ThresholdPolicy(0.01, 0.99, "p_clamping")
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


def _held_out_points(
    inner: pd.DataFrame, held_out: pd.DataFrame, danger: pd.DataFrame, releases: pd.DataFrame
) -> dict[str, pd.DataFrame]:
    """The tuned and certified points of one held-out unit (its own rows, without the
    summary), and both as one decision per contact."""
    tuned = tuned_operating_points(inner, held_out, danger)
    tuned = tuned[~tuned["configuration"].isin(["all", "worst"])]
    methods = {}
    for m in tuned["method"].unique():
        if m.endswith("class_wise"):
            methods[m] = (threshold_policy(m).probability, threshold_policy(m).evidence)
        elif is_expected_harm_family(m):
            family = expected_harm_family(m, np.zeros((4, 4)))
            methods[m] = (family.probability, family.evidence)
    certified = certified_points(inner, held_out, danger, methods)
    certified = certified[~certified["configuration"].isin(["all", "worst"])]
    sequential = pd.concat(
        [
            _sequential_rows(points, held_out, danger, releases).assign(point=point)
            for point, points in (("tuned", tuned), ("certified", certified))
        ],
        ignore_index=True,
    )
    return {"tuned": tuned, "certified": certified, "sequential": sequential}


def _summarised(
    parts: list[dict], table: pd.DataFrame, predictions, danger, members: int
) -> dict[str, pd.DataFrame]:
    """The held-out units' points together, with their summaries, the paper's ratios and
    the ladder."""
    tuned = summarise_operating_points(pd.concat([p["tuned"] for p in parts], ignore_index=True))
    certified = summarise_operating_points(
        pd.concat([p["certified"] for p in parts], ignore_index=True)
    )
    sequential = _pooled_sequential(pd.concat([p["sequential"] for p in parts], ignore_index=True))
    floor = max(
        oracle_summary(g, danger, per_contact=False)["R_danger"]
        for _, g in predictions.groupby("configuration")
    )
    return {
        "tuned": tuned,
        "certified": certified,
        "sequential": sequential,
        "ratios": _ratios(predictions, danger, tuned, _best(table, members)),
        "ladder": _ladder(table, tuned).assign(oracle_R_danger=floor),
    }


def _dangerous_by_any(dangers: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """A danger table that marks a reaction where any definition does."""
    tables = list(dangers.values())
    out = tables[0].copy()
    for table in tables[1:]:
        out = out | table.loc[out.index, out.columns]
    return out


def _monitor_models(method: str, members: int) -> list[str] | None:
    """The model files with which the monitor runs a family (None: scored offline only:
    a gate, a conformal set, temperature scaling, the paper network's ensemble)."""
    if is_threshold_family(method):
        return monitor_models(threshold_policy(method).probability, members)
    if is_expected_harm_family(method):
        return monitor_models(expected_harm_family(method, np.zeros((4, 4))).probability, members)
    return None


def _write_monitor_config(
    table: pd.DataFrame,
    column: str,
    models: list[str],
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


def _best(table: pd.DataFrame, members: int, eps: float = TARGET_EPS) -> str:
    """The family the monitor runs with the most optimal reactions in the worst
    configuration at the budget, on its front (ties: the pooled share)."""
    on_robot = table["method"].map(lambda m: _monitor_models(m, members) is not None)
    at = table[np.isclose(table["eps"], eps) & on_robot]
    wide = at.pivot_table(index="method", columns="configuration", values="R_opt")
    return str(wide.sort_values(["worst", "all"], ascending=False).index[0])


def _per_configuration(points: pd.DataFrame):
    """(method, eps, configuration, policy) of each tuned or certified held-out point."""
    rows = points[~points["configuration"].isin(["all", "worst"])]
    for _, row in rows.iterrows():
        policy = operating_policy(row["method"], row)
        yield row["method"], row["eps"], row["configuration"], policy


def _sequential_rows(
    points: pd.DataFrame, predictions: pd.DataFrame, danger: pd.DataFrame, releases: pd.DataFrame
) -> pd.DataFrame:
    """Tuned or certified points of held-out units as sequential decisions (first
    reaction within DEADLINE, the retraction at the deadline), with the person's outcome,
    one row per point and unit."""
    rows = []
    for method, eps, config, policy in _per_configuration(points):
        held_out = predictions[predictions["configuration"] == config]
        summary = sequential_summary(policy, held_out, danger, DEADLINE, releases)
        rows.append({"method": method, "eps": eps, "configuration": config, **summary})
    return pd.DataFrame(rows)


def _pooled_sequential(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`_sequential_rows` of every unit and, per point, the pooled row (``all``)."""
    rates = ["E_opt", "E_danger", "E_ldanger", "E_fb"]
    rates += ["released_130ms", "released_300ms", "never_released"]
    pooled = []
    for (point, method, eps), group in table.groupby(["point", "method", "eps"], sort=False):
        w = group["events"].to_numpy(dtype=float)
        pooled.append(
            {
                "method": method,
                "eps": eps,
                "configuration": "all",
                "events": int(w.sum()),
                **{c: float(np.average(group[c], weights=w)) for c in rates},
                # the latencies and release times of the configurations, at worst
                "latency_p50": float(group["latency_p50"].max()),
                "latency_p95": float(group["latency_p95"].max()),
                "latency_max": float(group["latency_max"].max()),
                **{c: float(group[c].max()) for c in ("t_free_p50", "t_free_p90", "t_free_max")},
                "point": point,
            }
        )
    return pd.concat([table, pd.DataFrame(pooled)], ignore_index=True).assign(deadline=DEADLINE)


def _ratios(
    predictions: pd.DataFrame, danger: pd.DataFrame, tuned: pd.DataFrame, best: str
) -> pd.DataFrame:
    """The paper's ratios, pooled over the held-out configurations: the baseline at the
    paper's p_th values, and the best tuned method at each budget."""
    rows = []
    for p_th in (0.5, 0.75, 0.99):
        ratios = paper_ratios(ThresholdPolicy(1.0 - p_th, p_th), predictions, danger)
        rows.append({"method": "baseline", "operating_point": f"p_th = {p_th}", **ratios})
    for eps in sorted(tuned["eps"].unique(), reverse=True):
        per_config = [
            (policy, predictions[predictions["configuration"] == config])
            for method, e, config, policy in _per_configuration(tuned)
            if method == best and e == eps
        ]
        rows.append(
            {
                "method": best,
                "operating_point": f"tuned for R_danger <= {eps:.1%}",
                **_pooled_ratios(per_config, danger),
            }
        )
    return pd.DataFrame(rows)


def _pooled_ratios(per_config, danger) -> dict:
    """Ratios of several (policy, samples) pairs, weighted by each group's size."""
    found = [paper_ratios(policy, samples, danger) for policy, samples in per_config]
    out = {}
    for key in found[0] if found else []:
        if key.endswith("_n"):
            out[key] = int(sum(r[key] for r in found))
            continue
        group = key.rsplit("_", 1)[0]
        weights = [r[f"{group}_n"] for r in found]
        values = [r[key] if w else 0.0 for r, w in zip(found, weights, strict=True)]
        out[key] = float(np.average(values, weights=weights)) if sum(weights) else np.nan
    return out


def _ladder(table: pd.DataFrame, tuned: pd.DataFrame) -> pd.DataFrame:
    """R_opt and R_kept at the target budget in the worst configuration, one ingredient
    at a time: in hindsight (the front) and tuned on the training configurations."""
    rows = []
    for step, (method, adds) in enumerate(LADDER):
        hindsight = table[
            (table["method"] == method)
            & (table["configuration"] == "worst")
            & np.isclose(table["eps"], TARGET_EPS)
        ]
        chosen = tuned[
            (tuned["method"] == method)
            & (tuned["configuration"] == "worst")
            & np.isclose(tuned["eps"], TARGET_EPS)
        ]
        if hindsight.empty or chosen.empty:
            continue
        rows.append(
            {
                "step": step,
                "method": method,
                "adds": adds,
                "eps": TARGET_EPS,
                "hindsight_R_opt": float(hindsight["R_opt"].iloc[0]),
                "hindsight_R_kept": float(hindsight["R_kept"].iloc[0]),
                "tuned_R_opt": float(chosen["R_opt"].iloc[0]),
                "tuned_R_kept": float(chosen["R_kept"].iloc[0]),
                "tuned_R_danger": float(chosen["R_danger"].iloc[0]),
                "tuned_held": bool(chosen["held"].iloc[0]),
            }
        )
    return pd.DataFrame(rows)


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
    fig, axes = plt.subplots(
        2, len(DEFINITIONS), figsize=(6 * len(DEFINITIONS), 10.5), sharey=True
    )
    for col, definition in enumerate(DEFINITIONS):
        for row, config in enumerate(("all", "worst")):
            ax = axes[row, col]
            sel = points[
                (points["definition"] == definition) & (points["configuration"] == config)
            ]
            for method, (colour, style, label) in STYLES.items():
                f = front(sel[sel["method"] == method])
                if f.empty:
                    continue
                ax.step(
                    100 * f["R_danger"],
                    100 * f["R_opt"],
                    where="post",
                    color=colour,
                    ls=style,
                    label=label,
                    lw=1.8 if method.startswith("time_course") else 1.2,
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
