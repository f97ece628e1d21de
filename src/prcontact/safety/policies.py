"""Decision policies and their trade-off fronts: optimal reactions against dangerous ones.

A policy decides, per classified sample, to react (retraction for a predicted
collision, structure opening of the most probable chain for a predicted clamping) or to
fall back to zero-g. What a reaction does to a sample is fixed by the classifiers'
predictions and the danger labels (:mod:`prcontact.safety.labels`): *optimal* (right
class and chain), *dangerous* or *less dangerous*. A policy family only chooses which
samples react; each parameter value gives a point (``R_danger``, ``R_opt``), and the
non-dominated points are its front. ``../shared/design/EVALUATION.md`` explains why
temperature scaling alone leaves a binary front unchanged (a self-check below), and what
can move it:

- ``baseline``: the paper's single threshold, react if ``max(p, 1 - p) > p_th``;
- ``temperature``: the same on temperature-scaled probabilities (same front);
- ``class_wise``: a low and a high threshold on ``p(clamping)``: a collision below
  ``t_low``, a clamping above ``t_high``, the fallback between;
- ``temporal`` and ``temporal_class_wise``: the same two families on the evidence of
  the event so far (:func:`temporal_evidence`) instead of the current sample alone;
- ``ensemble``, ``ensemble_class_wise``: on the mean probability of a deep ensemble;
  ``ensemble_disagreement``: a single threshold on it, and the fallback also where the
  members' standard deviation exceeds ``gate_level``; ``ensemble_temporal_class_wise``:
  class-wise thresholds on the ensemble's evidence since detection;
- ``familiarity_gate``: a single threshold, and the fallback for inputs unlike the
  training data: ``unfamiliarity`` (the share of training samples with a higher
  density under a Gaussian mixture of the standardised features) above ``gate_level``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.safety.sweep import decisions

DISAGREEMENT_QUANTILES = (0.5, 0.75, 0.9, 0.95, 0.99)
# react only on samples at most this unfamiliar (share of training samples more typical)
UNFAMILIARITY_LEVELS = (0.5, 0.75, 0.9, 0.95, 0.99, 1.0)
THRESHOLDS = np.unique(np.concatenate([np.linspace(0.5, 0.99, 50), [0.995, 0.999, 0.9999]]))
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
    chosen = table.to_numpy()[np.arange(len(d)), table.columns.get_indexer(d["reaction"])]
    optimal = d["group"].isin(["correct_collision", "correct_clamping"]).to_numpy()
    dangerous = ~optimal & chosen.astype(bool)
    return pd.DataFrame(
        {
            "optimal": optimal,
            "dangerous": dangerous,
            "less_dangerous": ~optimal & ~dangerous,
            "configuration": predictions["configuration"].astype(str).to_numpy(),
        }
    )


def temporal_evidence(predictions: pd.DataFrame, probability: str = "p_clamping") -> np.ndarray:
    """``p(clamping)`` from all the evidence of the event so far (causal).

    The running mean of the logits of the event's samples from its detection up to and
    including each sample: what the robot knows at that tick, independent samples adding
    up as log-odds do (here averaged, so the scale stays that of one sample).

    Parameters
    ----------
    predictions : pandas.DataFrame
        Predictions with ``event_id``, ``t_since_detection`` and the probability column.
    probability : str
        The column holding ``p(clamping)``.

    Returns
    -------
    numpy.ndarray
        The accumulated probability, in the order of ``predictions``.
    """
    p = np.clip(predictions[probability].to_numpy(), 1e-12, 1.0 - 1e-12)
    frame = pd.DataFrame(
        {
            "event": predictions["event_id"].to_numpy(),
            "t": predictions["t_since_detection"].to_numpy(),
            "z": np.log(p / (1.0 - p)),
        }
    )
    frame = frame.sort_values(["event", "t"], kind="stable")
    running = frame.groupby("event")["z"].cumsum() / (frame.groupby("event").cumcount() + 1)
    out = np.empty(len(frame))
    out[frame.index.to_numpy()] = 1.0 / (1.0 + np.exp(-running.to_numpy()))
    return out


def _side_rates(p: np.ndarray, outcome: np.ndarray, thresholds: np.ndarray, upper: bool):
    """Count of each outcome among samples with p > t (upper) or p < 1 - t (lower), per t."""
    cols = []
    for t in thresholds:
        mask = p > t if upper else p < 1.0 - t
        cols.append(outcome[mask].sum(axis=0))
    return np.array(cols, dtype=float)  # (T, 3)


def policy_points(
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    probability: str = "p_clamping",
    thresholds: np.ndarray = THRESHOLDS,
) -> pd.DataFrame:
    """Every operating point of the three policy families, per configuration and pooled.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions.
    danger : pandas.DataFrame
        A danger table.
    probability : str
        Column with ``p(clamping)`` for ``baseline`` and ``class_wise``.
    thresholds : numpy.ndarray
        Threshold values in [0.5, 1).

    Returns
    -------
    pandas.DataFrame
        ``method``, ``configuration`` (names, ``all``, ``worst``), ``t_low``, ``t_high``
        (baseline: ``t_low = 1 - t_high = 1 - p_th``), ``R_opt``, ``R_danger``,
        ``R_ldanger``, ``R_fb``. For ``worst``, each parameter's worst value across the
        configurations (largest danger, smallest optimal share).
    """
    preds = predictions.reset_index(drop=True)
    if "p_clamping_temporal" not in preds:
        preds = preds.assign(p_clamping_temporal=temporal_evidence(preds, probability))
    # (method, probability column, family)
    specs = [
        ("baseline", probability, "single"),
        ("class_wise", probability, "two"),
        ("temporal", "p_clamping_temporal", "single"),
        ("temporal_class_wise", "p_clamping_temporal", "two"),
    ]
    if "p_clamping_temperature" in preds:
        specs.insert(1, ("temperature", "p_clamping_temperature", "single"))
    gates = {}  # method -> (values, levels): react only where values <= level
    if "p_clamping_ensemble" in preds:
        specs += [
            ("ensemble", "p_clamping_ensemble", "single"),
            ("ensemble_class_wise", "p_clamping_ensemble", "two"),
            ("ensemble_disagreement", "p_clamping_ensemble", "gated"),
            ("ensemble_temporal_class_wise", "p_clamping_ensemble_temporal", "two"),
        ]
        preds = preds.assign(
            p_clamping_ensemble_temporal=temporal_evidence(preds, "p_clamping_ensemble")
        )
        std = preds["ensemble_std"].to_numpy()
        levels = np.quantile(std, DISAGREEMENT_QUANTILES)
        gates["ensemble_disagreement"] = (std, np.unique(np.append(levels, np.inf)))
    if "unfamiliarity" in preds:
        specs.append(("familiarity_gate", probability, "gated"))
        gates["familiarity_gate"] = (
            preds["unfamiliarity"].to_numpy(),
            np.array(UNFAMILIARITY_LEVELS),
        )
    configurations = preds["configuration"].astype(str).to_numpy()
    groups = {c: configurations == c for c in sorted(set(configurations))}
    groups["all"] = np.ones(len(preds), bool)
    outcomes = {
        column: reaction_outcomes(preds, danger, column)[list(OUTCOMES)].to_numpy()
        for column in {spec[1] for spec in specs}
    }
    frames = []
    for config, mask in groups.items():
        n = max(int(mask.sum()), 1)
        for method, column, family in specs:
            o = outcomes[column][mask].astype(float)
            p = preds.loc[mask, column].to_numpy()
            high = _side_rates(p, o, thresholds, True)  # clamping decisions, by t_high
            low = _side_rates(p, o, thresholds, False)  # collision decisions, by 1 - t_low
            if family == "single":
                frames.append(_points(method, config, 1.0 - thresholds, thresholds, high + low, n))
                continue
            if family == "gated":  # a single threshold, and the fallback past the gate
                values, levels = gates[method]
                here = values[mask]
                for level in levels:
                    keep = here <= level
                    counts = _side_rates(p[keep], o[keep], thresholds, True) + _side_rates(
                        p[keep], o[keep], thresholds, False
                    )
                    frames.append(
                        _points(
                            method,
                            config,
                            1.0 - thresholds,
                            thresholds,
                            counts,
                            n,
                            gate_level=level,
                        )
                    )
                continue
            counts = (low[:, None, :] + high[None, :, :]).reshape(-1, 3)
            t_low = np.repeat(1.0 - thresholds, len(thresholds))
            t_high = np.tile(thresholds, len(thresholds))
            frames.append(_points(method, config, t_low, t_high, counts, n))
    table = pd.concat(frames, ignore_index=True)
    per_config = table[table["configuration"] != "all"]
    worst = per_config.groupby(["method", "t_low", "t_high", "gate_level"], as_index=False).agg(
        R_opt=("R_opt", "min"),
        R_danger=("R_danger", "max"),
        R_ldanger=("R_ldanger", "max"),
        R_fb=("R_fb", "max"),
    )
    worst["configuration"] = "worst"
    return pd.concat([table, worst[table.columns]], ignore_index=True)


def _points(method, config, t_low, t_high, counts, n, gate_level=np.inf) -> pd.DataFrame:
    acted = counts.sum(axis=1)
    return pd.DataFrame(
        {
            "method": method,
            "configuration": config,
            "t_low": t_low,
            "t_high": t_high,
            "gate_level": gate_level,
            "R_opt": counts[:, 0] / n,
            "R_danger": counts[:, 1] / n,
            "R_ldanger": counts[:, 2] / n,
            "R_fb": 1.0 - acted / n,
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


def comparison(points: pd.DataFrame, eps: tuple[float, ...] = (0.01, 0.001)) -> pd.DataFrame:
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
        ``method``, ``configuration``, ``eps``, ``R_opt``, ``R_danger``, ``t_low``,
        ``t_high`` (NaN where no point meets the budget). These are the best points in
        hindsight on the held-out data: the fronts, not tuned operating points.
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
                    "t_low": np.nan if best is None else best["t_low"],
                    "t_high": np.nan if best is None else best["t_high"],
                }
            )
    return pd.DataFrame(rows)


def tuned_operating_points(
    inner_predictions: pd.DataFrame,
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    eps: tuple[float, ...] = (0.01, 0.001),
    methods: tuple[str, ...] = ("baseline", "class_wise", "temporal", "temporal_class_wise"),
) -> pd.DataFrame:
    """Operating points chosen on the training configurations, scored on the held-out one.

    For each held-out configuration, each family's parameters are chosen on the
    out-of-fold predictions of its training configurations: the most optimal reactions
    with ``R_danger <= eps`` in the worst training configuration. Those parameters are
    then applied to the held-out configuration; ``held`` says whether its ``R_danger``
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
    methods : tuple of str
        Families to tune.

    Returns
    -------
    pandas.DataFrame
        ``method``, ``eps``, ``configuration`` (the held-out one, ``all``, ``worst``),
        ``t_low``, ``t_high``, ``R_opt``, ``R_danger``, ``samples``, ``held``.
    """
    rows = []
    for outer, inner in inner_predictions.groupby("outer"):
        chosen_on = policy_points(inner.drop(columns="outer"), danger)
        chosen_on = chosen_on[chosen_on["configuration"] == "worst"]
        held_out = predictions[predictions["configuration"] == outer]
        scored = policy_points(held_out, danger)
        scored = scored[scored["configuration"] == "all"]
        for method in methods:
            for e in eps:
                best = best_at(chosen_on[chosen_on["method"] == method], e)
                if best is None:  # nothing safe enough in training: always fall back
                    t_low, t_high = 0.0, 1.0
                    R_opt, R_danger = 0.0, 0.0
                else:
                    t_low, t_high = best["t_low"], best["t_high"]
                    hit = scored[
                        (scored["method"] == method)
                        & np.isclose(scored["t_low"], t_low)
                        & np.isclose(scored["t_high"], t_high)
                    ].iloc[0]
                    R_opt, R_danger = hit["R_opt"], hit["R_danger"]
                rows.append(
                    {
                        "method": method,
                        "eps": e,
                        "configuration": str(outer),
                        "t_low": t_low,
                        "t_high": t_high,
                        "R_opt": R_opt,
                        "R_danger": R_danger,
                        "samples": len(held_out),
                        "held": R_danger <= e,
                    }
                )
    table = pd.DataFrame(rows)
    summary = []
    for (method, e), group in table.groupby(["method", "eps"]):
        w = group["samples"].to_numpy(dtype=float)
        pooled_danger = float(np.average(group["R_danger"], weights=w))
        summary.append(
            {
                "method": method,
                "eps": e,
                "configuration": "all",
                "t_low": np.nan,
                "t_high": np.nan,
                "R_opt": float(np.average(group["R_opt"], weights=w)),
                "R_danger": pooled_danger,
                "samples": int(w.sum()),
                "held": pooled_danger <= e,
            }
        )
        summary.append(
            {
                "method": method,
                "eps": e,
                "configuration": "worst",
                "t_low": np.nan,
                "t_high": np.nan,
                "R_opt": float(group["R_opt"].min()),
                "R_danger": float(group["R_danger"].max()),
                "samples": int(w.sum()),
                "held": bool(group["held"].all()),
            }
        )
    return pd.concat([table, pd.DataFrame(summary)], ignore_index=True)
