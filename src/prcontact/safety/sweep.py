"""Reactions and their outcomes over the threshold ``p_th``, with bootstrap intervals.

A sample's decision: if the contact-type probability ``p = max(p_clamping, 1 -
p_clamping) <= p_th``, the zero-g fallback (SFR); else a retraction for a predicted
collision, or the structure opening of the most probable chain for a predicted
clamping. Its outcome: *optimal* (right class, and for a clamping the right chain),
*DFCR* or *LDFCR* (a misclassification whose reaction is or is not dangerous, by one of
the definitions of :mod:`prcontact.safety.labels`), or *SFR*.

Reported per ``p_th`` in 0.50, 0.51, ..., 0.99, for every held-out configuration, all
together, and the worst configuration:

- the seed's ratios: DFCR / LDFCR / SFR among clamping called collision (``FCA_*``) and
  collision called clamping (``FCB_*``); SFR among correctly classified clamping and
  collision; and, which the paper leaves out, among clampings called clamping of the
  wrong chain (``WC_*``);
- the unconditional rates over all classified samples: ``R_danger``, ``R_ldanger``,
  ``R_opt``, ``R_fb``.

Intervals: 95 % percentile bootstrap over events (resampled within each configuration).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.control.reactions import OPENINGS, RETRACTION
from prcontact.monitor.networks import P_CHAIN
from prcontact.safety.labels import judge

P_TH = np.round(np.arange(0.50, 0.995, 0.01), 2)
RATIOS = (
    "FCA_DFCR",
    "FCA_LDFCR",
    "FCA_SFR",
    "FCB_DFCR",
    "FCB_LDFCR",
    "FCB_SFR",
    "WC_DFCR",
    "WC_LDFCR",
    "WC_SFR",
    "correct_clamping_SFR",
    "correct_collision_SFR",
)
RATES = ("R_danger", "R_ldanger", "R_opt", "R_fb")
# for the worst configuration: which extreme is worst
# what kind of (mis)classification a sample is (:func:`decisions`)
GROUPS = ("correct_collision", "correct_clamping", "WC", "FCA", "FCB")
WORST = {"R_danger": "max", "R_ldanger": "max", "R_fb": "max", "R_opt": "min"}


def decisions(predictions: pd.DataFrame, probability: str = "p_clamping") -> pd.DataFrame:
    """Predicted class and chain, the confidence, and what kind of (mis)classification.

    Parameters
    ----------
    predictions : pandas.DataFrame
        From :func:`prcontact.learn.evaluate.leave_one_unit_out`.
    probability : str
        The column holding ``p(clamping)``.

    Returns
    -------
    pandas.DataFrame
        ``confidence``, ``predicted_clamping``, ``predicted_chain`` and the group:
        ``correct_collision``, ``correct_clamping`` (right chain), ``WC`` (clamping of
        the wrong chain), ``FCA``, ``FCB``; and ``reaction``, the column of the danger
        tables that the decision would execute.
    """
    p = predictions[probability].to_numpy()
    pred_clamp = p > 0.5
    chain_pred = predictions[list(P_CHAIN)].to_numpy().argmax(axis=1)
    true_clamp = (predictions["contact_type"] == "clamping").to_numpy()
    chain = predictions["chain"].to_numpy()
    # categorical columns: this runs for every operating point a policy is tuned over
    group = pd.Categorical.from_codes(
        np.select(
            [
                ~true_clamp & ~pred_clamp,
                true_clamp & pred_clamp & (chain_pred == chain),
                true_clamp & pred_clamp,
                true_clamp,
            ],
            [0, 1, 2, 3],
            default=4,
        ),
        GROUPS,
    )
    reaction = pd.Categorical.from_codes(
        np.where(pred_clamp, chain_pred + 1, 0), (RETRACTION, *OPENINGS)
    )
    return pd.DataFrame(
        {
            "confidence": np.maximum(p, 1.0 - p),
            "predicted_clamping": pred_clamp,
            "predicted_chain": chain_pred,
            "group": group,
            "reaction": reaction,
        },
        index=predictions.index,
    )


def _event_counts(events: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Sum rows of ``values`` (N, T) per event; rows in the order of ``np.unique``."""
    _, inverse = np.unique(events, return_inverse=True)
    # each event's rows together, then one sum per run of rows (np.add.at is ~50x slower)
    order = np.argsort(inverse, kind="stable")
    starts = np.flatnonzero(np.diff(inverse[order], prepend=-1))
    return np.add.reduceat(values[order], starts, axis=0)


def _counts(predictions: pd.DataFrame, danger: pd.DataFrame, p_th: np.ndarray) -> dict:
    """Per event and threshold: numerators and denominators of every metric."""
    d = decisions(predictions)
    o = judge(predictions, danger, d["reaction"].to_numpy())  # if it reacts as it classifies
    fallback = d["confidence"].to_numpy()[:, None] <= p_th[None, :]
    act = ~fallback
    g = d["group"].to_numpy()[:, None]
    ev = predictions["event_id"].to_numpy()
    dang = o.dangerous[:, None]
    num = {
        "R_danger": act & dang,
        "R_ldanger": act & o.less_dangerous[:, None],
        "R_opt": act & o.optimal[:, None],
        "R_fb": fallback,
    }
    den = {name: np.ones_like(fallback) for name in RATES}
    for kind in ("FCA", "FCB", "WC"):
        member = g == kind
        num[f"{kind}_DFCR"] = member & act & dang
        num[f"{kind}_LDFCR"] = member & act & ~dang
        num[f"{kind}_SFR"] = member & fallback
        for suffix in ("DFCR", "LDFCR", "SFR"):
            den[f"{kind}_{suffix}"] = np.broadcast_to(member, fallback.shape)
    class_right_clamp = np.isin(g, ["correct_clamping", "WC"])
    num["correct_clamping_SFR"] = class_right_clamp & fallback
    den["correct_clamping_SFR"] = np.broadcast_to(class_right_clamp, fallback.shape)
    num["correct_collision_SFR"] = (g == "correct_collision") & fallback
    den["correct_collision_SFR"] = np.broadcast_to(g == "correct_collision", fallback.shape)
    return {
        name: (
            _event_counts(ev, num[name].astype(float)),
            _event_counts(ev, den[name].astype(float)),
        )
        for name in num
    }


def _bootstrap_weights(configs: np.ndarray, n_boot: int, rng: np.random.Generator):
    """(n_boot, E) multiplicities of events, resampled within each configuration."""
    weights = np.zeros((n_boot, len(configs)))
    for c in np.unique(configs):
        members = np.flatnonzero(configs == c)
        draws = rng.integers(0, len(members), (n_boot, len(members)))
        for b in range(n_boot):
            weights[b] += np.bincount(members[draws[b]], minlength=len(configs))
    return weights


def sweep(
    predictions: pd.DataFrame,
    danger: dict[str, pd.DataFrame],
    p_th: np.ndarray = P_TH,
    n_boot: int = 200,
    seed: int = 0,
) -> pd.DataFrame:
    """All ratios and rates over ``p_th``, per configuration, pooled, and the worst.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions (one row per classified sample).
    danger : dict of str to pandas.DataFrame
        Danger tables by definition (``geometric``, ``simulated``), indexed like the
        samples table (``predictions["sample"]``).
    p_th : numpy.ndarray
        Thresholds.
    n_boot : int
        Bootstrap resamples of events.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    pandas.DataFrame
        Long table: ``definition``, ``configuration`` (a name, ``all`` or ``worst``),
        ``p_th``, ``metric``, ``value``, ``lo``, ``hi`` (95 % interval; NaN for
        ``worst``) and ``denominator`` (samples the value is taken over).
    """
    rows = []
    rng = np.random.default_rng(seed)
    for definition, table in danger.items():
        table = table.loc[predictions["sample"].to_numpy()].reset_index(drop=True)
        preds = predictions.reset_index(drop=True)
        counts = _counts(preds, table, p_th)
        events = np.unique(preds["event_id"].to_numpy())
        config_of = preds.groupby("event_id")["configuration"].first().loc[events].to_numpy()
        for config in [*sorted(set(config_of)), "all"]:
            mask = np.ones(len(events), bool) if config == "all" else config_of == config
            weights = _bootstrap_weights(config_of[mask], n_boot, rng)
            for name, (num, den) in counts.items():
                n, d = num[mask], den[mask]
                total = d.sum(axis=0)
                value = np.divide(
                    n.sum(axis=0), total, out=np.full(len(p_th), np.nan), where=total > 0
                )
                boot_den = weights @ d
                boot = np.divide(
                    weights @ n, boot_den, out=np.full_like(boot_den, np.nan), where=boot_den > 0
                )
                lo, hi = (
                    np.nanpercentile(boot, [2.5, 97.5], axis=0)
                    if np.isfinite(boot).any()
                    else (np.full(len(p_th), np.nan),) * 2
                )
                rows.append(
                    pd.DataFrame(
                        {
                            "definition": definition,
                            "configuration": config,
                            "p_th": p_th,
                            "metric": name,
                            "value": value,
                            "lo": lo,
                            "hi": hi,
                            "denominator": total,
                        }
                    )
                )
    table = pd.concat(rows, ignore_index=True)
    worst = []
    per_config = table[~table["configuration"].isin(["all"])]
    for (definition, metric), group in per_config.groupby(["definition", "metric"]):
        if metric not in WORST:
            continue
        pivot = group.pivot(index="p_th", columns="configuration", values="value")
        value = pivot.max(axis=1) if WORST[metric] == "max" else pivot.min(axis=1)
        worst.append(
            pd.DataFrame(
                {
                    "definition": definition,
                    "configuration": "worst",
                    "p_th": pivot.index,
                    "metric": metric,
                    "value": value.to_numpy(),
                    "lo": np.nan,
                    "hi": np.nan,
                    "denominator": np.nan,
                }
            )
        )
    return pd.concat([table, *worst], ignore_index=True)


def agreement(predictions: pd.DataFrame, danger: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """How often the geometric rule and the simulated outcome agree on misclassified
    samples (at ``p_th = 0.5``: every misclassification reacts), per kind.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions.
    danger : dict of str to pandas.DataFrame
        Both definitions.

    Returns
    -------
    pandas.DataFrame
        Per kind (FCA, FCB, WC and all): samples, fraction dangerous by each
        definition, and the fraction on which they agree.
    """
    d = decisions(predictions.reset_index(drop=True))
    index = predictions["sample"].to_numpy()
    choice = {}
    for name, table in danger.items():
        t = table.loc[index].reset_index(drop=True)
        choice[name] = t.to_numpy()[np.arange(len(d)), t.columns.get_indexer(d["reaction"])]
    rows = []
    for kind in ("FCA", "FCB", "WC", "all"):
        m = d["group"].isin(["FCA", "FCB", "WC"]) if kind == "all" else d["group"] == kind
        m = m.to_numpy()
        g, s = choice["geometric"][m].astype(bool), choice["simulated"][m].astype(bool)
        rows.append(
            {
                "kind": kind,
                "samples": int(m.sum()),
                "geometric_dangerous": float(g.mean()) if m.any() else np.nan,
                "simulated_dangerous": float(s.mean()) if m.any() else np.nan,
                "agreement": float((g == s).mean()) if m.any() else np.nan,
            }
        )
    return pd.DataFrame(rows)
