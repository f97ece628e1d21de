"""Operating points of the policy families: one parameter value, chosen on the training
configurations and scored on the held-out one, and the paper's ratios at a point."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import pandas as pd

from prcontact.monitor.policy import ExpectedHarmPolicy, Policy
from prcontact.safety.decision import (
    decision_outcomes,
    outcome_rates,
    predict_action,
)
from prcontact.safety.expected_harm import (
    decode_harm_table,
    encode_harm_table,
    harm_table,
)
from prcontact.safety.families import FAMILIES, family
from prcontact.safety.fronts import BUDGETS, best_at, policy_points, reaction_outcomes
from prcontact.safety.per_contact import oracle_summary
from prcontact.safety.sweep import decisions


def operating_policy(method: str, point: Mapping) -> Policy:
    """The policy object of a family's operating point (a row of the tuned tables).

    Parameters
    ----------
    method : str
        A family with a policy object
        (:attr:`~prcontact.safety.families.Family.has_policy`).
    point : mapping
        ``t_low`` and ``t_high``; for an expected-harm family ``price`` and
        ``harm_table`` (:func:`~prcontact.safety.expected_harm.encode_harm_table`).

    Returns
    -------
    Policy
        Ready for ``predict_action`` or the monitor.
    """
    of = family(method)
    if of.rule == "expected_harm":
        policy = of.policy(decode_harm_table(point["harm_table"]))
        return replace(policy, price=float(point["price"]))
    return replace(of.policy(), t_low=point["t_low"], t_high=point["t_high"])


def optimal_available(policy: Policy, X: pd.DataFrame, danger) -> float:
    """The most ``R_opt`` the policy can reach on these samples.

    A threshold policy reacts as its classification says, so at most the samples that
    classification gets right (class and chain) are optimal; an expected-harm policy may
    take any reaction, so at most the samples whose true reaction is not dangerous.

    Parameters
    ----------
    policy : Policy
        The policy (its column and evidence choose the class).
    X : pandas.DataFrame
        The samples it decided on.
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    float
        In [0, 1].
    """
    if len(X) == 0:
        return 0.0
    if isinstance(policy, ExpectedHarmPolicy):  # a perfect classifier's optimal share
        return oracle_summary(X, danger, per_contact=False)["R_opt"]
    optimal = reaction_outcomes(X.assign(_score=policy.score(X)), danger, "_score")["optimal"]
    return float(optimal.mean())


def score_operating_point(
    policy: Policy,
    X: pd.DataFrame,
    danger: pd.DataFrame,
    available: float | None = None,
) -> dict[str, float]:
    """Rates of one operating point on samples, through the policy's ``predict_action``.

    Parameters
    ----------
    policy : Policy
        The operating point.
    X : pandas.DataFrame
        Predictions.
    danger : pandas.DataFrame
        A danger table.
    available : float, optional
        :func:`optimal_available` of the policy's family on ``X``, where the caller has it
        (it does not depend on the thresholds).

    Returns
    -------
    dict
        ``R_opt``, ``R_danger``, ``R_ldanger``, ``R_fb``, ``R_kept`` and ``R_available``
        (the most ``R_opt`` could be).
    """
    rates = outcome_rates(predict_action(policy, X), X, danger)
    if available is None:
        available = optimal_available(policy, X, danger)
    kept = rates["R_opt"] / available if available > 0 else 0.0
    return {**rates, "R_kept": kept, "R_available": available}


def summarise_operating_points(table: pd.DataFrame) -> pd.DataFrame:
    """Add the pooled (``all``) and ``worst`` rows to per-configuration operating points.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per ``method``, ``eps`` and held-out configuration, with the rates,
        ``samples`` and ``held``.

    Returns
    -------
    pandas.DataFrame
        ``table`` and, per method and budget, ``all`` (sample-weighted rates; ``held`` if
        the pooled danger is within ``eps``) and ``worst`` (the smallest ``R_opt`` and
        ``R_kept``, the largest other rates; ``held`` if it held everywhere).
    """
    rates = [
        c
        for c in ("R_opt", "R_danger", "R_ldanger", "R_fb", "R_kept", "R_available")
        if c in table
    ]
    summary = []
    for (method, e), group in table.groupby(["method", "eps"], sort=False):
        w = group["samples"].to_numpy(dtype=float)
        base = {c: group[c].iloc[0] for c in table.columns if c not in rates}
        base.update(method=method, eps=e, t_low=np.nan, t_high=np.nan, samples=int(w.sum()))
        if "price" in table:  # per configuration only: each learned its own
            base.update(price=np.nan, harm_table="")
        for flag in ("certified",):
            if flag in group:
                base[flag] = bool(group[flag].all())
        if "calibration_samples" in group:
            base["calibration_samples"] = int(group["calibration_samples"].sum())
        pooled = {c: float(np.average(group[c], weights=w)) for c in rates}
        if "R_available" in group:  # pooled optimal over pooled available, not a mean
            available = float(np.average(group["R_available"], weights=w))
            pooled["R_kept"] = pooled["R_opt"] / available if available > 0 else 0.0
        summary.append({**base, "configuration": "all", **pooled, "held": pooled["R_danger"] <= e})
        worst = {
            c: float(group[c].min() if c in ("R_opt", "R_kept", "R_available") else group[c].max())
            for c in rates
        }
        summary.append(
            {**base, "configuration": "worst", **worst, "held": bool(group["held"].all())}
        )
    return pd.concat([table, pd.DataFrame(summary, columns=table.columns)], ignore_index=True)


def tuned_operating_points(
    inner_predictions: pd.DataFrame,
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    eps: tuple[float, ...] = BUDGETS,
    methods: tuple[str, ...] | None = None,
) -> pd.DataFrame:
    """Operating points chosen on the training configurations, scored on the held-out one.

    For each held-out configuration, each family's parameters (thresholds, or the price
    of an expected-harm family with the harm table of the training samples) are chosen on the
    out-of-fold predictions of its training configurations: the most optimal reactions
    with ``R_danger <= eps`` in the worst training configuration (each configuration's
    own, ``pose_configuration``, where the held-out units are blocks of them). Those parameters are
    then applied to the held-out configuration through
    :func:`~prcontact.safety.decision.predict_action`; ``held`` says whether its ``R_danger``
    stayed within ``eps``.

    Parameters
    ----------
    inner_predictions : pandas.DataFrame
        Out-of-fold predictions inside the training configurations, with ``outer``.
    predictions : pandas.DataFrame
        Held-out predictions.
    danger : pandas.DataFrame
        A danger table covering both.
    eps : tuple of float
        Danger budgets.
    methods : tuple of str, optional
        Families with a policy object to tune; by default every one the inner
        predictions have.

    Returns
    -------
    pandas.DataFrame
        ``method``, ``eps``, ``configuration`` (the held-out one, ``all``, ``worst``),
        ``t_low``, ``t_high``, ``price``, ``harm_table``, ``R_opt``, ``R_danger``,
        ``R_ldanger``, ``R_fb``, ``R_kept``, ``samples``, ``held``.
    """
    if methods is None:
        families = tuple(f for f in FAMILIES if f.has_policy)
    else:
        families = tuple(family(m) for m in methods)
    rows = []
    for outer, inner in inner_predictions.groupby("outer"):
        if "pose_configuration" in inner:
            # the budget must hold in the worst training configuration, not in the worst
            # block of them: a few confident errors at one pose are what breaks it at
            # poses never recorded
            inner = inner.assign(configuration=inner["pose_configuration"])
        chosen_on = policy_points(inner.drop(columns="outer"), danger, families=families)
        chosen_on = chosen_on[chosen_on["configuration"] == "worst"]
        held_out = predictions[predictions["configuration"] == outer]
        # what the training samples say each reaction does to each class
        harm = encode_harm_table(harm_table(inner, danger))
        for method in methods or chosen_on["method"].unique():
            available = None  # the family's, whatever its parameters: once
            for e in eps:
                best = best_at(chosen_on[chosen_on["method"] == method], e)
                # nothing safe enough in training: always fall back
                point = {"t_low": 0.0, "t_high": 1.0, "price": np.inf, "harm_table": harm}
                if best is not None:
                    point.update(t_low=best["t_low"], t_high=best["t_high"], price=best["price"])
                if family(method).rule == "expected_harm":
                    point.update(t_low=np.nan, t_high=np.nan)
                else:
                    point.update(price=np.nan, harm_table="")
                policy = operating_policy(method, point)
                rates = score_operating_point(policy, held_out, danger, available)
                available = rates["R_available"]
                rows.append(
                    {
                        "method": method,
                        "eps": e,
                        "configuration": str(outer),
                        **point,
                        **rates,
                        "samples": len(held_out),
                        "held": rates["R_danger"] <= e,
                    }
                )
    return summarise_operating_points(pd.DataFrame(rows))


def paper_ratios(
    policy: Policy, predictions: pd.DataFrame, danger: pd.DataFrame
) -> dict[str, float]:
    """The paper's ratios at one operating point: per group of (mis)classification, the
    shares of dangerous (DFCR) and less dangerous (LDFCR) reactions and of fallbacks (SFR).

    The groups follow the policy's score (its class: ``p(clamping) > 0.5``, its chain:
    the most probable); the outcomes are those of the reactions the policy took (an
    expected-harm policy may retract from a contact it classifies as a clamping).

    Parameters
    ----------
    policy : Policy
        The operating point.
    predictions : pandas.DataFrame
        Predictions.
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    dict
        ``{group}_{ratio}`` for the groups ``FCA``, ``FCB``, ``WC``, ``correct_clamping``,
        ``correct_collision`` (NaN for an empty group), and ``{group}_n``, its samples.
    """
    X = predictions.reset_index(drop=True)
    X = X.assign(_score=policy.score(X))
    group = decisions(X, "_score")["group"].to_numpy()
    outcome = decision_outcomes(predict_action(policy, X), X, danger)
    out = {}
    for name in ("FCA", "FCB", "WC", "correct_clamping", "correct_collision"):
        here = group == name
        n = int(here.sum())
        out[f"{name}_n"] = n
        for ratio, hit in (
            ("DFCR", outcome.dangerous),
            ("LDFCR", outcome.less_dangerous),
            ("SFR", outcome.fallback),
        ):
            out[f"{name}_{ratio}"] = float(hit[here].mean()) if n else np.nan
    return out
