"""One decision per contact, as the 1 kHz monitor takes it: the per-contact rates of a
policy, what a perfect classifier would do, and the monitor's thresholds."""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.monitor.policy import ExpectedHarmPolicy, Policy, ThresholdPolicy
from prcontact.safety.decision import (
    FALLBACK,
    OPEN,
    RETRACT,
    SequentialPolicy,
    decision_outcomes,
    outcome_rates,
    reactions_of,
)

# The longest wait for evidence after detection: the counterfactual reactions of the
# dataset start at most 100 ms after detection (campaign.toml), so later reactions have
# no simulated outcome to be scored by; and a clamping must not reach its ISO/TS 15066
# quasi-static limit while the robot waits (the issue notes give the measured margins).
DEADLINE = 0.1


def sequential_summary(
    policy: Policy, predictions: pd.DataFrame, danger: pd.DataFrame, deadline: float
) -> dict[str, float]:
    """One decision per contact (:class:`~prcontact.safety.decision.SequentialPolicy`):
    what it does to the contacts, and how long it waits.

    Parameters
    ----------
    policy : Policy
        The per-sample operating point.
    predictions : pandas.DataFrame
        Predictions of whole contacts.
    danger : pandas.DataFrame
        A danger table.
    deadline : float
        Longest wait (s).

    Returns
    -------
    dict
        ``events``; ``E_opt``, ``E_danger``, ``E_ldanger``, ``E_fb`` (shares of the
        contacts); ``latency_p50``, ``latency_p95``, ``latency_max`` (s, over the
        contacts it reacted to; NaN if none).
    """
    decided = SequentialPolicy(policy, deadline).predict_action(predictions)
    return _per_contact_rates(decided, predictions, danger)


def contact_decisions(
    policy: Policy,
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    deadline: float = DEADLINE,
) -> pd.DataFrame:
    """One decision per contact (:class:`~prcontact.safety.decision.SequentialPolicy`)
    and what it did by each definition of danger: the table behind the rates of
    :func:`sequential_summary`, one row per event.

    Parameters
    ----------
    policy : Policy
        The per-sample operating point.
    predictions : pandas.DataFrame
        Predictions of whole contacts.
    dangers : dict of str to pandas.DataFrame
        Danger tables by the name of their definition.
    deadline : float
        Longest wait (s).

    Returns
    -------
    pandas.DataFrame
        ``event_id``, ``action``, ``chain``, ``reaction`` (the danger tables' column, empty
        for the fallback), ``waited`` (s), ``sample`` (where it was decided) and per
        definition ``outcome_<name>``: ``optimal``, ``dangerous``, ``less dangerous`` or
        ``fallback``.
    """
    decided = SequentialPolicy(policy, deadline).predict_action(predictions)
    out = decided.reset_index()
    out.insert(3, "reaction", reactions_of(decided))
    for name, danger in dangers.items():
        o = decision_outcomes(decided, predictions, danger)
        out[f"outcome_{name}"] = np.select(
            [o.optimal, o.dangerous, o.less_dangerous],
            ["optimal", "dangerous", "less dangerous"],
            default="fallback",
        )
    return out


def _per_contact_rates(
    decided: pd.DataFrame, predictions: pd.DataFrame, danger: pd.DataFrame
) -> dict[str, float]:
    """:func:`sequential_summary` of decisions already taken."""
    rates = outcome_rates(decided, predictions, danger)
    reacted = decided.loc[decided["action"] != FALLBACK, "waited"].to_numpy()
    latency = np.percentile(reacted, [50, 95, 100]) if len(reacted) else np.full(3, np.nan)
    return {
        "events": len(decided),
        **{k.replace("R_", "E_"): v for k, v in rates.items()},
        "latency_p50": float(latency[0]),
        "latency_p95": float(latency[1]),
        "latency_max": float(latency[2]),
    }


# the grid the monitor's thresholds are chosen on
MONITOR_T_LOW = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
MONITOR_T_HIGH = (0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999)
# and the expected-harm policy's price on (how many optimal reactions one harmful one costs)
MONITOR_PRICES = tuple(float(p) for p in np.logspace(-1, 5, 25))


def oracle_summary(
    predictions: pd.DataFrame, danger: pd.DataFrame, per_contact: bool = True
) -> dict[str, float]:
    """What a perfect classifier would do: the true class's (and chain's) reaction, at
    detection (each event's first sample) or at every sample.

    Its ``R_danger`` is the floor of a table that judges correct reactions too (harm): a
    reaction that is itself harmful in some contacts is dangerous there whoever chooses it,
    so no policy that reacts meets a budget below it.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Predictions (true ``contact_type`` and ``chain``, ``sample``).
    danger : pandas.DataFrame
        A danger table.
    per_contact : bool
        One decision per contact (rates named ``E_``), else one per sample (``R_``).

    Returns
    -------
    dict
        As :func:`prcontact.safety.decision.outcome_rates`.
    """
    rows = predictions
    if per_contact:
        rows = rows.sort_values(["event_id", "t_since_detection"], kind="stable")
        rows = rows.groupby("event_id").head(1)
    clamping = (rows["contact_type"] == "clamping").to_numpy()
    actions = pd.DataFrame(
        {
            "action": np.where(clamping, OPEN, RETRACT),
            "chain": np.where(clamping, rows["chain"].to_numpy() + 1, 0),
            "sample": rows.index,
        }
    )
    rates = outcome_rates(actions, predictions, danger)
    return {k.replace("R_", "E_"): v for k, v in rates.items()} if per_contact else rates


def monitor_thresholds(
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    probability: str,
    deadline: float = DEADLINE,
    eps: float = 0.005,
) -> pd.DataFrame:
    """Thresholds for the 1 kHz monitor, chosen one decision per contact.

    For every ``(t_low, t_high)`` of a grid, the sequential policy on the evidence since
    detection (what :class:`prcontact.monitor.monitor.ContactMonitor` runs) is scored on
    each held-out configuration. A point is admissible where no configuration has more
    than ``eps`` of its contacts with a dangerous reaction by any definition, beyond what
    the reactions of a perfect classifier do there (:func:`oracle_summary`: 0 for the
    paper's definitions, the correct reactions' own harm for ``harm``); the
    recommendation is the admissible point with the most optimal reactions pooled.
    Chosen on leave-one-configuration-out predictions, it suits networks trained on every
    configuration and deployed on new ones; it is a choice in hindsight on these data,
    not a held-out result.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions of whole contacts.
    dangers : dict of str to pandas.DataFrame
        Danger tables by definition.
    probability : str
        The column holding the monitor's ``p(clamping)`` (its ensemble's mean).
    deadline : float
        The monitor's deadline (s).
    eps : float
        Largest share of contacts, in any configuration, with a dangerous reaction beyond
        the perfect classifier's.

    Returns
    -------
    pandas.DataFrame
        One row per grid point: ``t_low``, ``t_high``, pooled ``E_opt`` and worst
        ``E_opt`` (optimal by every definition: the least over them), the worst
        ``E_danger`` per definition (``worst_E_danger_{name}``) and the most it exceeds
        the perfect classifier's in any configuration (``worst_excess_{name}``),
        ``admissible`` and ``recommended`` (one row, if any point is admissible; ties:
        the smaller ``t_high``).
    """
    candidates = [
        ({"t_low": t_low, "t_high": t_high}, ThresholdPolicy(t_low, t_high, "_evidence"))
        for t_low in MONITOR_T_LOW
        for t_high in MONITOR_T_HIGH
    ]
    table = _monitor_grid(predictions, dangers, probability, candidates, deadline, eps)
    return _recommend(table, ["t_high"], [True])


def monitor_prices(
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    probability: str,
    harm: np.ndarray,
    deadline: float = DEADLINE,
    eps: float = 0.005,
) -> pd.DataFrame:
    """The price of the monitor's expected-harm policy, chosen as :func:`monitor_thresholds`
    chooses thresholds (the same rule of admission, in hindsight on held-out predictions).

    Parameters
    ----------
    predictions, dangers, probability, deadline, eps
        As for :func:`monitor_thresholds`.
    harm : numpy.ndarray
        The policy's harm table.

    Returns
    -------
    pandas.DataFrame
        As :func:`monitor_thresholds`, with ``price`` instead of the thresholds (ties:
        the larger price).
    """
    candidates = [
        ({"price": price}, ExpectedHarmPolicy(harm, price, "_evidence"))
        for price in MONITOR_PRICES
    ]
    table = _monitor_grid(predictions, dangers, probability, candidates, deadline, eps)
    return _recommend(table, ["price"], [False])


def _monitor_grid(predictions, dangers, probability, candidates, deadline, eps) -> pd.DataFrame:
    """Every candidate (parameters, policy on ``_evidence``) scored one decision per
    contact in every configuration, by every definition."""
    groups = [g for _, g in predictions.groupby("configuration")]
    floors = {
        name: [oracle_summary(g, danger)["E_danger"] for g in groups]
        for name, danger in dangers.items()
    }
    # the evidence since detection once per configuration; the decisions once per point,
    # scored by every definition
    groups = [
        g.assign(_evidence=ThresholdPolicy(0.5, 0.5, probability, evidence=True).score(g))
        for g in groups
    ]
    rows = []
    for parameters, policy in candidates:
        decided = [SequentialPolicy(policy, deadline).predict_action(g) for g in groups]
        row = {**parameters, "E_opt": 1.0, "worst_E_opt": 1.0}
        worst = 0.0
        for name, danger in dangers.items():
            per = [_per_contact_rates(d, g, danger) for d, g in zip(decided, groups, strict=True)]
            row[f"worst_E_danger_{name}"] = max(s["E_danger"] for s in per)
            excess = max(s["E_danger"] - f for s, f in zip(per, floors[name], strict=True))
            row[f"worst_excess_{name}"] = excess
            worst = max(worst, excess)
            weights = [s["events"] for s in per]
            pooled = float(np.average([s["E_opt"] for s in per], weights=weights))
            row["E_opt"] = min(row["E_opt"], pooled)
            row["worst_E_opt"] = min(row["worst_E_opt"], *(s["E_opt"] for s in per))
        row["admissible"] = worst <= eps
        rows.append(row)
    return pd.DataFrame(rows)


def _recommend(table: pd.DataFrame, ties: list[str], ascending: list[bool]) -> pd.DataFrame:
    """Mark the admissible row with the most optimal contacts pooled as recommended."""
    table["recommended"] = False
    admissible = table[table["admissible"]]
    if len(admissible):
        order = admissible.sort_values(["E_opt", *ties], ascending=[False, *ascending])
        table.loc[order.index[0], "recommended"] = True
    return table
