"""The families on the held-out units, and what each ingredient buys.

Per held-out unit, each family's tuned (:func:`~prcontact.safety.operating_points.
tuned_operating_points`) and certified (:func:`~prcontact.safety.certify.certified_points`)
points, and both as one decision per contact within the deadline
(:func:`held_out_points`, one unit at a time so that the units run in parallel). Their
summary over the units (:func:`summarise_held_out`) adds the paper's ratios of the
baseline and of the best family (:func:`best_family`), and the :data:`LADDER`: from the
paper to everything, one ingredient at a time, ``R_opt`` at the target budget in the
worst configuration, in hindsight and tuned.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator

import numpy as np
import pandas as pd

from prcontact.monitor.policy import Policy, ThresholdPolicy
from prcontact.safety.budgets import TARGET_EPS
from prcontact.safety.certify import certified_points
from prcontact.safety.families import Family, family
from prcontact.safety.operating_points import (
    operating_policy,
    paper_ratios,
    summarise_operating_points,
    tuned_operating_points,
)
from prcontact.safety.per_contact import DEADLINE, oracle_summary, sequential_summary

# one ingredient at a time, from the paper to everything (family, what it adds)
LADDER: tuple[tuple[Family, str], ...] = (
    (family("baseline"), "the paper: one p_th on F_ext_hat"),
    (family("class_wise"), "+ class-wise thresholds"),
    (family("ensemble_class_wise"), "+ deep ensemble"),
    (family("time_course_ensemble_class_wise"), "+ time-course features"),
    (family("time_course_ensemble_temporal_class_wise"), "+ evidence since detection"),
    (
        family("time_course_ensemble_temporal_expected_harm"),
        "+ least expected harm, not thresholds",
    ),
)
# the paper's single thresholds whose ratios are reported beside the best family's
PAPER_THRESHOLDS = (0.5, 0.75, 0.99)


def held_out_points(
    inner: pd.DataFrame, held_out: pd.DataFrame, danger: pd.DataFrame, releases: pd.DataFrame
) -> dict[str, pd.DataFrame]:
    """The tuned and certified points of one held-out unit, and both as one decision per
    contact.

    Parameters
    ----------
    inner : pandas.DataFrame
        The out-of-fold predictions of the unit's training configurations, with ``outer``.
    held_out : pandas.DataFrame
        The unit's held-out predictions.
    danger : pandas.DataFrame
        A danger table.
    releases : pandas.DataFrame
        The release times of the unit's samples
        (:func:`~prcontact.safety.outcome.release_table`).

    Returns
    -------
    dict of str to pandas.DataFrame
        ``tuned``, ``certified`` (the unit's own rows, without the summary) and
        ``sequential`` (:func:`sequential_summary` per point, ``point`` naming which).
    """
    tuned = tuned_operating_points(inner, held_out, danger)
    tuned = tuned[~tuned["configuration"].isin(["all", "worst"])]
    certifiable = tuple(
        m for m in tuned["method"].unique() if family(m).rule in ("class_wise", "expected_harm")
    )
    certified = certified_points(inner, held_out, danger, certifiable)
    certified = certified[~certified["configuration"].isin(["all", "worst"])]
    sequential = pd.concat(
        [
            _sequential_rows(points, held_out, danger, releases).assign(point=point)
            for point, points in (("tuned", tuned), ("certified", certified))
        ],
        ignore_index=True,
    )
    return {"tuned": tuned, "certified": certified, "sequential": sequential}


def summarise_held_out(
    parts: list[dict[str, pd.DataFrame]],
    comparison: pd.DataFrame,
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    best: str,
) -> dict[str, pd.DataFrame]:
    """The held-out units' points together, with their summaries, the paper's ratios and
    the ladder.

    Parameters
    ----------
    parts : list of dict
        :func:`held_out_points` of every unit.
    comparison : pandas.DataFrame
        :func:`~prcontact.safety.fronts.comparison` of the same definition of danger.
    predictions : pandas.DataFrame
        Every unit's held-out predictions.
    danger : pandas.DataFrame
        The definition's danger table.
    best : str
        The family whose ratios are reported beside the paper's (:func:`best_family`).

    Returns
    -------
    dict of str to pandas.DataFrame
        ``tuned``, ``certified``, ``sequential`` (with the pooled and worst rows),
        ``ratios`` and ``ladder`` (with ``oracle_R_danger``: a perfect classifier's
        ``R_danger`` in the worst configuration).
    """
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
        "ratios": _ratios(predictions, danger, tuned, best),
        "ladder": _ladder(comparison, tuned).assign(oracle_R_danger=floor),
    }


def best_family(
    comparison: pd.DataFrame, candidates: Collection[str], eps: float = TARGET_EPS
) -> str:
    """The candidate family with the most optimal reactions in the worst configuration at
    the budget, on its front (ties: the pooled share).

    Parameters
    ----------
    comparison : pandas.DataFrame
        :func:`~prcontact.safety.fronts.comparison` of one definition of danger.
    candidates : collection of str
        The families to choose from (those the monitor runs).
    eps : float
        The budget.

    Returns
    -------
    str
        The family's name.
    """
    at = comparison[
        np.isclose(comparison["eps"], eps) & comparison["method"].isin(list(candidates))
    ]
    wide = at.pivot_table(index="method", columns="configuration", values="R_opt")
    return str(wide.sort_values(["worst", "all"], ascending=False).index[0])


def _per_configuration(points: pd.DataFrame) -> Iterator[tuple[str, float, str, Policy]]:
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
    for p_th in PAPER_THRESHOLDS:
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


def _ladder(comparison: pd.DataFrame, tuned: pd.DataFrame) -> pd.DataFrame:
    """R_opt and R_kept at the target budget in the worst configuration, one ingredient
    at a time: in hindsight (the front) and tuned on the training configurations."""
    rows = []
    for step, (rung, adds) in enumerate(LADDER):
        hindsight = comparison[
            (comparison["method"] == rung.name)
            & (comparison["configuration"] == "worst")
            & np.isclose(comparison["eps"], TARGET_EPS)
        ]
        chosen = tuned[
            (tuned["method"] == rung.name)
            & (tuned["configuration"] == "worst")
            & np.isclose(tuned["eps"], TARGET_EPS)
        ]
        if hindsight.empty or chosen.empty:
            continue
        rows.append(
            {
                "step": step,
                "method": rung.name,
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
