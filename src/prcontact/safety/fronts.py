"""Decision policies and their trade-off fronts: optimal reactions against dangerous ones.

A policy decides, per classified sample, to react (retraction for a predicted
collision, structure opening of the most probable chain for a predicted clamping) or to
fall back to zero-g. What a reaction does to a sample is fixed by the classifiers'
predictions and the danger labels (:mod:`prcontact.safety.labels`): *optimal* (right
class and chain), *dangerous* or *less dangerous*. A policy family
(:mod:`prcontact.safety.families`) only chooses which samples react; each parameter
value gives a point (``R_danger``, ``R_opt``), and the non-dominated points are its
front. Temperature scaling alone (``docs/sources.md``, how safety is measured) leaves a
binary front unchanged (:func:`temperature_self_check`). The parameters:

- single thresholds: ``p_th`` over :data:`THRESHOLDS` (``t_low = 1 - p_th``);
- class-wise thresholds: every pair of ``t_low`` and ``t_high`` of that grid;
- gates: the ensemble's disagreement at :data:`DISAGREEMENT_QUANTILES` of its standard
  deviation, the unfamiliarity at :data:`UNFAMILIARITY_LEVELS`;
- conformal sets: every pair of :data:`CONFORMAL_LEVELS`, ``t_low`` holding the
  collision's and ``t_high`` the clamping's;
- expected harm: the prices of :data:`~prcontact.safety.expected_harm.PRICES`, with the
  harm table learned from the same samples
  (:func:`~prcontact.safety.expected_harm.harm_table`).

:mod:`prcontact.safety.decision` holds the same policies as objects, for one operating
point at a time; :mod:`prcontact.safety.operating_points` tunes them on training
configurations, :mod:`prcontact.safety.per_contact` scores one decision per contact.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from prcontact.control.reactions import OPENINGS, RETRACTION
from prcontact.data.predictions import SOURCES
from prcontact.monitor.policy import P_CHAIN, least_cost_reactions, running_evidence
from prcontact.safety.budgets import BUDGETS
from prcontact.safety.expected_harm import (
    PRICES,
    harm_table,
    outcome_codes,
    reaction_outcome_matrix,
)
from prcontact.safety.families import FAMILIES, GATE_COLUMNS, Family
from prcontact.safety.labels import judge, true_choice
from prcontact.safety.sweep import decisions

DISAGREEMENT_QUANTILES = (0.5, 0.75, 0.9, 0.95, 0.99)
# react only on samples at most this unfamiliar (share of training samples more typical)
UNFAMILIARITY_LEVELS = (0.5, 0.75, 0.9, 0.95, 0.99, 1.0)
# miscoverage levels of the conformal family (per class)
CONFORMAL_LEVELS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7)
# 1.0 never reacts: every family holds the always-fallback point, so a budget always has
# an answer
THRESHOLDS = np.unique(np.concatenate([np.linspace(0.5, 0.99, 50), [0.995, 0.999, 0.9999, 1.0]]))
OUTCOMES = ("optimal", "dangerous", "less_dangerous")


def reaction_outcomes(
    predictions: pd.DataFrame, danger: pd.DataFrame, probability: str = "p_clamping"
) -> pd.DataFrame:
    """What reacting would do to each sample: optimal, dangerous or less dangerous.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions (``sample`` indexes ``danger``).
    danger : pandas.DataFrame
        A danger table (columns ``retraction``, ``structure_opening_1`` .. ``_3``).
    probability : str
        The column holding ``p(clamping)`` that decides the class.

    Returns
    -------
    pandas.DataFrame
        Boolean ``optimal``, ``dangerous``, ``less_dangerous`` (one true per row) and
        the ``configuration``, in the order of ``predictions``.
    """
    predictions = predictions.reset_index(drop=True)
    d = decisions(predictions, probability)
    table = danger.loc[predictions["sample"].to_numpy()].reset_index(drop=True)
    o = judge(predictions, table, d["reaction"].to_numpy())
    return pd.DataFrame(
        {
            "optimal": o.optimal,
            "dangerous": o.dangerous,
            "less_dangerous": o.less_dangerous,
            "configuration": predictions["configuration"].astype(str).to_numpy(),
        }
    )


def _side_rates(p: np.ndarray, outcome: np.ndarray, thresholds: np.ndarray, upper: bool):
    """Count of each outcome among samples with p > t (upper) or p < 1 - t (lower), per t
    (by cumulative sums over the sorted probabilities; NaN never reacts)."""
    finite = np.isfinite(p)
    order = np.argsort(p[finite], kind="stable")
    ps = p[finite][order]
    cum = np.vstack([np.zeros((1, outcome.shape[1])), np.cumsum(outcome[finite][order], axis=0)])
    if upper:
        return cum[-1] - cum[np.searchsorted(ps, thresholds, side="right")]  # (T, 3)
    return cum[np.searchsorted(ps, 1.0 - thresholds, side="left")]


def policy_points(
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    thresholds: np.ndarray = THRESHOLDS,
    families: Iterable[Family] = FAMILIES,
) -> pd.DataFrame:
    """Every operating point of the policy families (module docstring), per configuration
    and pooled.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions.
    danger : pandas.DataFrame
        A danger table.
    thresholds : numpy.ndarray
        Threshold values in [0.5, 1).
    families : iterable of Family
        The families to score, those of them whose columns the predictions have
        (:meth:`~prcontact.safety.families.Family.available`); by default every one.

    Returns
    -------
    pandas.DataFrame
        ``method``, ``configuration`` (names, ``all``, ``worst``), ``t_low``, ``t_high``
        (baseline: ``t_low = 1 - t_high = 1 - p_th``; NaN for expected harm),
        ``gate_level``, ``price`` (expected harm; NaN for the others), ``R_opt``,
        ``R_danger``, ``R_ldanger``, ``R_fb`` and ``R_kept`` (the share of the samples the
        method classifies right that keep their optimal reaction). For ``worst``, each
        parameter's worst value across the configurations (largest danger, smallest
        optimal share).
    """
    preds = predictions.reset_index(drop=True)
    chosen = [f for f in families if f.available(preds)]
    evidence = {f.column: f.probability for f in chosen if f.evidence}
    preds = preds.assign(
        **{
            k: running_evidence(preds[v], preds["event_id"], preds["t_since_detection"])
            for k, v in evidence.items()
        }
    )
    thresholded = [f for f in chosen if f.rule in ("threshold", "class_wise")]
    gates = {f.name: _gate(f, preds) for f in thresholded if f.gate is not None}
    harm_codes, true_optimal = _expected_harm_codes(
        preds, danger, [f for f in chosen if f.rule == "expected_harm"]
    )
    configurations = preds["configuration"].astype(str).to_numpy()
    groups = {c: configurations == c for c in sorted(set(configurations))}
    groups["all"] = np.ones(len(preds), bool)
    outcomes = {
        column: reaction_outcomes(preds, danger, column)[list(OUTCOMES)].to_numpy()
        for column in {f.column for f in thresholded}
    }
    frames = []
    for config, mask in groups.items():
        n = max(int(mask.sum()), 1)
        for f in chosen:
            if f.rule == "conformal":
                frames.append(_conformal_points(f, config, preds[mask], danger, n))
                continue
            if f.rule == "expected_harm":
                here = harm_codes[f.name][mask]
                counts = np.stack([(here == k).sum(axis=0) for k in range(3)], axis=1)
                # it may take any reaction: at most the samples whose true one is safe
                available = true_optimal[mask].sum() / n
                nan = np.full(len(PRICES), np.nan)
                frames.append(
                    _points(f.name, config, nan, nan, counts, n, available, price=PRICES)
                )
                continue
            o = outcomes[f.column][mask].astype(float)
            available = o[:, 0].sum() / n  # the samples this column classifies right
            p = preds.loc[mask, f.column].to_numpy()
            if f.gate is not None:  # a single threshold, and the fallback past the gate
                values, levels = gates[f.name]
                here = values[mask]
                for level in levels:
                    keep = here <= level
                    counts = _side_rates(p[keep], o[keep], thresholds, True) + _side_rates(
                        p[keep], o[keep], thresholds, False
                    )
                    frames.append(
                        _points(
                            f.name,
                            config,
                            1.0 - thresholds,
                            thresholds,
                            counts,
                            n,
                            available,
                            gate_level=level,
                        )
                    )
                continue
            high = _side_rates(p, o, thresholds, True)  # clamping decisions, by t_high
            low = _side_rates(p, o, thresholds, False)  # collision decisions, by 1 - t_low
            if f.rule == "threshold":
                frames.append(
                    _points(f.name, config, 1.0 - thresholds, thresholds, high + low, n, available)
                )
                continue
            counts = (low[:, None, :] + high[None, :, :]).reshape(-1, 3)
            t_low = np.repeat(1.0 - thresholds, len(thresholds))
            t_high = np.tile(thresholds, len(thresholds))
            frames.append(_points(f.name, config, t_low, t_high, counts, n, available))
    table = pd.concat(frames, ignore_index=True)
    per_config = table[table["configuration"] != "all"]
    worst = per_config.groupby(
        ["method", "t_low", "t_high", "gate_level", "price"], as_index=False, dropna=False
    ).agg(
        R_opt=("R_opt", "min"),
        R_danger=("R_danger", "max"),
        R_ldanger=("R_ldanger", "max"),
        R_fb=("R_fb", "max"),
        R_kept=("R_kept", "min"),
    )
    worst["configuration"] = "worst"
    return pd.concat([table, worst[table.columns]], ignore_index=True)


def _gate(f: Family, preds: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """A gated family's values and levels: it reacts only where values <= level."""
    values = preds[GATE_COLUMNS[f.gate]].to_numpy()
    if f.gate == "disagreement":
        levels = np.quantile(values, DISAGREEMENT_QUANTILES)
        return values, np.unique(np.append(levels, np.inf))
    return values, np.array(UNFAMILIARITY_LEVELS)


def _expected_harm_codes(preds, danger, families: list[Family]) -> tuple[dict, np.ndarray | None]:
    """Per expected-harm family, the outcome codes at every price of the grid, with the
    harm table of these samples (in hindsight, as the fronts are); and whether each
    sample's true reaction is optimal."""
    if not families:
        return {}, None
    harm = harm_table(preds, danger)
    outcomes = reaction_outcome_matrix(preds, danger)
    p_chain = preds[list(P_CHAIN)].to_numpy(dtype=float)
    found = {}
    for f in families:
        # the evidence since detection of every family's source is a column of preds
        chosen = least_cost_reactions(preds[f.column].to_numpy(dtype=float), p_chain, harm, PRICES)
        found[f.name] = outcome_codes(outcomes, chosen)
    return found, outcomes[np.arange(len(preds)), true_choice(preds), 0]


def class_outcomes(predictions: pd.DataFrame, danger: pd.DataFrame) -> np.ndarray:
    """What reacting as a collision and as a clamping would do to each sample.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions (``sample`` indexes ``danger``).
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    numpy.ndarray
        (N, 2, 3) booleans: [retraction, structure opening of the most probable chain] x
        [optimal, dangerous, less dangerous].
    """
    table = danger.loc[predictions["sample"].to_numpy()]
    chain = predictions[list(P_CHAIN)].to_numpy().argmax(axis=1)
    by_class = [
        judge(predictions, table, np.full(len(table), RETRACTION)),
        judge(predictions, table, np.array(OPENINGS)[chain]),
    ]
    return np.stack(
        [np.column_stack([o.optimal, o.dangerous, o.less_dangerous]) for o in by_class], axis=1
    )


def _conformal_points(f: Family, config, preds, danger, n) -> pd.DataFrame:
    """A conformal family over a grid of class-wise levels; ``t_low`` holds the
    collision level and ``t_high`` the clamping level."""
    outcome = class_outcomes(preds, danger).astype(float)
    collision, clamping = f.columns  # its p-values of each class
    p_coll = preds[collision].to_numpy()
    p_clamp = preds[clamping].to_numpy()
    rows = []
    for e_coll in CONFORMAL_LEVELS:
        for e_clamp in CONFORMAL_LEVELS:
            in_coll, in_clamp = p_coll >= e_coll, p_clamp >= e_clamp
            counts = outcome[in_coll & ~in_clamp, 0].sum(axis=0) + outcome[
                in_clamp & ~in_coll, 1
            ].sum(axis=0)
            rows.append((e_coll, e_clamp, counts))
    counts = np.array([r[2] for r in rows]).reshape(-1, 3)
    likelier = (p_clamp > p_coll).astype(int)
    available = outcome[np.arange(len(preds)), likelier, 0].sum() / n
    levels = np.array([r[:2] for r in rows])
    return _points(f.name, config, levels[:, 0], levels[:, 1], counts, n, available)


def _points(
    method, config, t_low, t_high, counts, n, available, gate_level=np.inf, price=np.nan
) -> pd.DataFrame:
    """Rates of a family's points; ``R_kept``: the optimal reactions kept, as a share of
    the samples that the method's classification gets right (``available``)."""
    acted = counts.sum(axis=1)
    return pd.DataFrame(
        {
            "method": method,
            "configuration": config,
            "t_low": t_low,
            "t_high": t_high,
            "gate_level": gate_level,
            "price": price,
            "R_opt": counts[:, 0] / n,
            "R_danger": counts[:, 1] / n,
            "R_ldanger": counts[:, 2] / n,
            "R_fb": 1.0 - acted / n,
            "R_kept": counts[:, 0] / n / available if available > 0 else 0.0,
        }
    )


def front(points: pd.DataFrame) -> pd.DataFrame:
    """The non-dominated points: no other point has less danger and more optimal reactions.

    Parameters
    ----------
    points : pandas.DataFrame
        With ``R_danger`` and ``R_opt``.

    Returns
    -------
    pandas.DataFrame
        The front, by increasing ``R_danger``.
    """
    ordered = points.sort_values(["R_danger", "R_opt"], ascending=[True, False])
    opt = ordered["R_opt"].to_numpy()
    best_before = np.concatenate([[-np.inf], np.maximum.accumulate(opt)[:-1]])
    return ordered[opt > best_before]


def exact_threshold_front(confidence: np.ndarray, outcomes: pd.DataFrame) -> np.ndarray:
    """The front of a single-threshold policy over every threshold (not a grid).

    Reacting on the samples above a threshold is reacting on the ``k`` most confident
    ones; every distinct confidence value gives a point. A strictly increasing transform
    of the confidence (temperature scaling) keeps the order and so the front.

    Parameters
    ----------
    confidence : numpy.ndarray
        ``max(p, 1 - p)`` per sample.
    outcomes : pandas.DataFrame
        From :func:`reaction_outcomes`.

    Returns
    -------
    numpy.ndarray
        (K, 2) points ``[R_danger, R_opt]`` of the front.
    """
    order = np.argsort(-confidence, kind="stable")
    c = confidence[order]
    o = outcomes[["optimal", "dangerous"]].to_numpy(dtype=float)[order]
    cum = np.vstack([np.zeros(2), np.cumsum(o, axis=0)]) / len(c)
    # only cut between distinct values: ties react together
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(c) != 0) + 1, [len(c)]])
    points = pd.DataFrame({"R_danger": cum[cuts, 1], "R_opt": cum[cuts, 0]})
    return front(points)[["R_danger", "R_opt"]].to_numpy()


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
            for c in (SOURCES["paper"].column, SOURCES["temperature"].column)
        ]
        a, b = fronts
        gap = np.abs(np.interp(b[:, 0], a[:, 0], a[:, 1]) - b[:, 1]).max()
        out[str(config)] = {"max_gap": float(gap), "points": [len(a), len(b)]}
    return out


def best_at(points: pd.DataFrame, eps: float) -> pd.Series | None:
    """The point with the most optimal reactions among those with ``R_danger <= eps``.

    Parameters
    ----------
    points : pandas.DataFrame
        Operating points.
    eps : float
        Largest acceptable ``R_danger``.

    Returns
    -------
    pandas.Series or None
        That point, or None if no point is safe enough.
    """
    safe = points[points["R_danger"] <= eps]
    return None if safe.empty else safe.loc[safe["R_opt"].idxmax()]


def comparison(points: pd.DataFrame, eps: tuple[float, ...] = BUDGETS) -> pd.DataFrame:
    """``R_opt`` at ``R_danger <= eps`` per method and configuration.

    Parameters
    ----------
    points : pandas.DataFrame
        From :func:`policy_points` (for one danger definition).
    eps : tuple of float
        Danger budgets.

    Returns
    -------
    pandas.DataFrame
        ``method``, ``configuration``, ``eps``, ``R_opt``, ``R_danger``, ``R_kept``,
        ``t_low``, ``t_high``, ``gate_level``, ``price`` (NaN where no point meets the budget).
        These are the best points in hindsight on the held-out data: the fronts, not
        tuned operating points.
    """
    rows = []
    for (method, config), group in points.groupby(["method", "configuration"]):
        for e in eps:
            best = best_at(group, e)
            rows.append(
                {
                    "method": method,
                    "configuration": config,
                    "eps": e,
                    "R_opt": np.nan if best is None else best["R_opt"],
                    "R_danger": np.nan if best is None else best["R_danger"],
                    "R_kept": np.nan if best is None else best["R_kept"],
                    "t_low": np.nan if best is None else best["t_low"],
                    "t_high": np.nan if best is None else best["t_high"],
                    "gate_level": np.nan if best is None else best["gate_level"],
                    "price": np.nan if best is None else best["price"],
                }
            )
    return pd.DataFrame(rows)
