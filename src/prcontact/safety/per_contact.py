"""One decision per contact, as the 1 kHz monitor takes it: the per-contact rates of a
policy, what it does to the person (how soon the contact is released, whom it harms),
what a perfect classifier would do, and the monitor's settings (thresholds or price,
deadline, fallback) chosen for the person's outcome under a harm budget."""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.data.outcome import REAL_ROBOT_RELEASE
from prcontact.monitor.config import DEADLINE_TOLERANCE, FALLBACKS
from prcontact.monitor.policy import P_CHAIN, ExpectedHarmPolicy, Policy, ThresholdPolicy
from prcontact.safety.budgets import ADMITTING_DEFINITIONS, TARGET_EPS
from prcontact.safety.decision import (
    ACTIONS,
    FALLBACK,
    OPEN,
    RETRACT,
    CrossFittedOutcomePolicy,
    SequentialPolicy,
    decision_outcomes,
    first_reactions,
    outcome_rates,
    predict_action,
    reactions_of,
)
from prcontact.safety.labels import REACTION_COLUMNS, judge, true_choice
from prcontact.safety.outcome import (
    FALLBACK_REACTIONS,
    RELEASE_COLUMNS,
    decided_harm_reactions,
    decided_release,
    executed_reactions,
    release_summary,
)

# The longest wait for evidence after detection that can be scored offline: the
# counterfactual reactions of the dataset start at most 100 ms after detection
# (campaign.toml), so later reactions have no simulated outcome to be scored by.
DEADLINE = 0.1


def sequential_summary(
    policy: Policy,
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    deadline: float,
    releases: pd.DataFrame | None = None,
    fallback: str = "retraction",
) -> dict[str, float]:
    """One decision per contact (:class:`~prcontact.safety.decision.SequentialPolicy`):
    what it does to the contacts, how long it waits and, with ``releases``, how soon
    the contacts are released.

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
    releases : pandas.DataFrame, optional
        :func:`prcontact.safety.outcome.release_table` of the predictions' samples.
    fallback : str
        What the robot does at the deadline, for the release times.

    Returns
    -------
    dict
        ``events``; ``E_opt``, ``E_danger``, ``E_ldanger``, ``E_fb`` (shares of the
        contacts); ``latency_p50``, ``latency_p95``, ``latency_max`` (s, over the
        contacts it reacted to; NaN if none); with ``releases``, the
        :func:`~prcontact.safety.outcome.release_summary` of the decisions.
    """
    decided = SequentialPolicy(policy, deadline).predict_action(predictions)
    rates = _per_contact_rates(decided, predictions, danger)
    if releases is not None:
        rates.update(release_summary(decided_release(decided, predictions, releases, fallback)))
    return rates


def contact_decisions(
    policy: Policy,
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    releases: pd.DataFrame,
    deadline: float = DEADLINE,
    fallback: str = "retraction",
) -> pd.DataFrame:
    """One decision per contact (:class:`~prcontact.safety.decision.SequentialPolicy`),
    what it did by each definition of danger and when it released the person: the
    table behind the rates of :func:`sequential_summary`, one row per event.

    Parameters
    ----------
    policy : Policy
        The per-sample operating point.
    predictions : pandas.DataFrame
        Predictions of whole contacts.
    dangers : dict of str to pandas.DataFrame
        Danger tables by the name of their definition.
    releases : pandas.DataFrame
        :func:`prcontact.safety.outcome.release_table` of the predictions' samples.
    deadline : float
        Longest wait (s).
    fallback : str
        What the robot does at the deadline.

    Returns
    -------
    pandas.DataFrame
        ``event_id``, ``action``, ``chain`` (0-2, -1 for none), ``reaction`` (the danger
        tables' column, empty
        for the fallback), ``ran`` (the reaction the robot runs, the fallback's included),
        ``waited`` (s), ``sample`` (where it was decided), ``t_free`` (detection ->
        release, s; NaN if not released within the branch) and per definition
        ``outcome_<name>``: ``optimal``, ``dangerous``, ``less dangerous`` or ``fallback``.
    """
    decided = SequentialPolicy(policy, deadline).predict_action(predictions)
    out = decided.reset_index()
    out.insert(3, "reaction", reactions_of(decided))
    out.insert(4, "ran", executed_reactions(decided, fallback))
    out["t_free"] = decided_release(decided, predictions, releases, fallback)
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
# the outcome policy's (how many missed release deadlines one harmful reaction costs): 0
# minds only the release, 1e4 only harm
OUTCOME_PRICES = (0.0, *(float(p) for p in np.logspace(-2, 4, 25)))


def oracle_decisions(predictions: pd.DataFrame) -> pd.DataFrame:
    """What a perfect classifier decides: the true class's (and chain's) reaction at
    each event's first sample, as a sequential policy's decisions.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Predictions (true ``contact_type`` and ``chain``, ``event_id``,
        ``t_since_detection``).

    Returns
    -------
    pandas.DataFrame
        As :meth:`~prcontact.safety.decision.SequentialPolicy.predict_action`.
    """
    rows = predictions.sort_values(["event_id", "t_since_detection"], kind="stable")
    rows = rows.groupby("event_id").head(1)
    clamping = (rows["contact_type"] == "clamping").to_numpy()
    return pd.DataFrame(
        {
            "action": pd.Categorical(np.where(clamping, OPEN, RETRACT), dtype=ACTIONS),
            "chain": np.where(clamping, rows["chain"].to_numpy(), -1),
            "waited": rows["t_since_detection"].to_numpy(dtype=float),
            "sample": rows.index,
        },
        index=pd.Index(rows["event_id"].to_numpy(), name="event_id"),
    )


def contact_outcomes(
    decided: pd.DataFrame,
    predictions: pd.DataFrame,
    harm: pd.DataFrame,
    releases: pd.DataFrame,
    fallback: str,
) -> pd.DataFrame:
    """What one decision per contact does to the person.

    Parameters
    ----------
    decided : pandas.DataFrame
        One decision per contact (:class:`~prcontact.safety.decision.SequentialPolicy`
        or :func:`oracle_decisions`).
    predictions : pandas.DataFrame
        The samples decided on.
    harm : pandas.DataFrame
        The ``harm`` danger table.
    releases : pandas.DataFrame
        :func:`prcontact.safety.outcome.release_table` of the samples.
    fallback : str
        What the robot does at the deadline.

    Returns
    -------
    pandas.DataFrame
        Per event: ``contact_type``, ``configuration``, ``action``, ``ran`` (the reaction
        run, the fallback's included), ``waited`` (s), ``t_free`` (detection -> release,
        s; NaN: not within the branch) and ``harmed`` (the reaction run pressed harder
        than zero-g would, or over the ISO/TS 15066 limit).
    """
    truth = predictions.loc[decided["sample"].to_numpy()]
    harmed = judge(
        truth, harm.loc[truth["sample"].to_numpy()], decided_harm_reactions(decided, fallback)
    ).dangerous
    return pd.DataFrame(
        {
            "contact_type": truth["contact_type"].to_numpy(),
            "configuration": truth["configuration"].astype(str).to_numpy(),
            "action": decided["action"].astype(str).to_numpy(),
            "ran": executed_reactions(decided, fallback),
            "waited": decided["waited"].to_numpy(dtype=float),
            "t_free": decided_release(decided, predictions, releases, fallback),
            "harmed": harmed,
        },
        index=decided.index,
    )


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
    if per_contact:
        actions = oracle_decisions(predictions)
    else:
        clamping = (predictions["contact_type"] == "clamping").to_numpy()
        actions = pd.DataFrame(
            {
                "action": np.where(clamping, OPEN, RETRACT),
                "chain": np.where(clamping, predictions["chain"].to_numpy(), -1),
                "sample": predictions.index,
            }
        )
    rates = outcome_rates(actions, predictions, danger)
    return {k.replace("R_", "E_"): v for k, v in rates.items()} if per_contact else rates


def monitor_thresholds(
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    probability: str,
    releases: pd.DataFrame,
    deadlines: tuple[float, ...] = (DEADLINE,),
    fallbacks: tuple[str, ...] = FALLBACKS,
    eps: float = TARGET_EPS,
) -> pd.DataFrame:
    """The monitor's decision settings, chosen one decision per contact on the person's
    outcome under a harm budget.

    For every ``(t_low, t_high)`` of a grid, every deadline and every fallback, the
    sequential policy on the evidence since detection (what
    :class:`prcontact.monitor.monitor.ContactMonitor` runs) is scored on each held-out
    configuration (spatial block). A point is admissible where no configuration has more
    than ``eps`` of its contacts harmed beyond what the reactions of a perfect classifier
    do there (:func:`oracle_summary`): by the admitting definitions of danger
    (:data:`~prcontact.safety.budgets.ADMITTING_DEFINITIONS`), a wrong class's reaction
    (the fallback is not judged, as in the paper), and by ``harm``, the reaction
    the robot runs, its fallback included (a retraction of a clamped chain that presses
    harder than zero-g would). The recommendation is the admissible point that releases
    the most contacts within 130 ms of detection (the real robot's figure), then within
    300 ms, then with the fewest harmed, the most optimal reactions, and the least
    waiting. It is a choice in hindsight on these held-out predictions, not itself a
    held-out result: the closed-loop test on new configurations is.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions of whole contacts.
    dangers : dict of str to pandas.DataFrame
        Danger tables by definition; ``harm`` among them.
    probability : str
        The column holding the monitor's ``p(clamping)`` (its ensemble's mean).
    releases : pandas.DataFrame
        :func:`prcontact.safety.outcome.release_table` of the predictions' samples.
    deadlines : tuple of float
        The monitor's deadlines to choose from (s).
    fallbacks : tuple of str
        What the robot may do at the deadline
        (:data:`prcontact.safety.outcome.FALLBACK_REACTIONS`).
    eps : float
        Largest share of contacts, in any configuration, harmed beyond the perfect
        classifier's.

    Returns
    -------
    pandas.DataFrame
        One row per grid point: ``t_low``, ``t_high``, ``deadline``, ``fallback``; the
        pooled outcome (:func:`prcontact.safety.outcome.release_summary`) and
        ``worst_released_130ms``; ``harmed`` (pooled) and ``worst_excess_harmed``; pooled
        ``E_opt`` and worst ``E_opt`` (optimal by every definition: the least over them),
        the worst ``E_danger`` per definition (``worst_E_danger_{name}``) and the most it
        exceeds the perfect classifier's in any configuration (``worst_excess_{name}``);
        ``admissible`` and ``recommended`` (one row, if any point is admissible).
    """
    table = _threshold_grid(predictions, dangers, probability, releases, deadlines, fallbacks, eps)
    return _recommend(table, ["t_high"], [True])


def monitor_prices(
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    probability: str,
    harm: np.ndarray,
    releases: pd.DataFrame,
    deadlines: tuple[float, ...] = (DEADLINE,),
    fallbacks: tuple[str, ...] = FALLBACKS,
    eps: float = TARGET_EPS,
) -> pd.DataFrame:
    """The price of the monitor's expected-harm policy, chosen as :func:`monitor_thresholds`
    chooses thresholds (the same rule of admission and the same ranking).

    Parameters
    ----------
    predictions, dangers, probability, releases, deadlines, fallbacks, eps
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
    table = _monitor_grid(
        predictions, dangers, probability, candidates, releases, deadlines, fallbacks, eps
    )
    return _recommend(table, ["price"], [False])


def monitor_outcome_prices(
    predictions: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    probability: str,
    predicted: pd.DataFrame,
    releases: pd.DataFrame,
    deadlines: tuple[float, ...] = (DEADLINE,),
    fallbacks: tuple[str, ...] = FALLBACKS,
    eps: float = TARGET_EPS,
) -> pd.DataFrame:
    """The price, deadline and fallback of the monitor's outcome policy, chosen as
    :func:`monitor_thresholds` chooses thresholds (the same rule of admission and the
    same ranking).

    The policy reacts at a contact's first classified sample whose least expected cost
    under the outcome model's probabilities is a reaction's, not zero-g's
    (:class:`~prcontact.safety.decision.CrossFittedOutcomePolicy`); until then it waits,
    and at the deadline the monitor falls back. Deadline 0 is the policy deciding at its
    first sample, zero-g included.

    Parameters
    ----------
    predictions, dangers, probability, releases, deadlines, fallbacks, eps
        As for :func:`monitor_thresholds`.
    predicted : pandas.DataFrame
        The outcome model's probabilities of every sample, indexed like ``predictions``,
        columns :data:`~prcontact.monitor.policy.OUTCOME_TARGETS`; held out for the
        sample's block (:func:`prcontact.learn.outcome_model.cross_fitted_outcomes`).

    Returns
    -------
    pandas.DataFrame
        As :func:`monitor_thresholds`, with ``price`` instead of the thresholds (ties:
        the larger price).
    """
    candidates = [
        ({"price": price}, CrossFittedOutcomePolicy(predicted, price)) for price in OUTCOME_PRICES
    ]
    table = _monitor_grid(
        predictions, dangers, probability, candidates, releases, deadlines, fallbacks, eps
    )
    return _recommend(table, ["price"], [False])


class _Grid:
    """The held-out contacts as arrays, for scoring many monitor settings fast: each
    setting is given as the decided sample of every event (its position in the sorted
    samples) and the reaction's column (-1 for the fallback).

    The scoring is :func:`~prcontact.safety.labels.judge`'s, the releases
    :func:`~prcontact.safety.outcome.decided_release`'s, on arrays.
    """

    def __init__(self, predictions, dangers, probability, releases):
        if "harm" not in dangers:
            raise ValueError("the monitor is tuned under a harm budget: dangers need 'harm'")
        X = predictions.sort_values(["event_id", "t_since_detection"], kind="stable")
        # the evidence since detection once, for every policy
        self.X = X.assign(_evidence=ThresholdPolicy(0.5, 0.5, probability, evidence=True).score(X))
        self.evidence = self.X["_evidence"].to_numpy(dtype=float)
        self.waited = X["t_since_detection"].to_numpy(dtype=float)
        event = X["event_id"].to_numpy()
        self.n = len(X)
        self.start = np.flatnonzero(np.r_[True, event[1:] != event[:-1]])
        self.position = np.arange(self.n)
        self.label = pd.Series(self.position, index=X.index)
        self.chain = X[list(P_CHAIN)].to_numpy(dtype=float).argmax(axis=1)
        configuration = X["configuration"].astype(str).to_numpy()[self.start]
        names, self.of_event = np.unique(configuration, return_inverse=True)
        self.events = np.bincount(self.of_event, minlength=len(names)).astype(float)
        ids = X["sample"].to_numpy()
        self.truth = true_choice(X)  # the true reaction's column of REACTION_COLUMNS
        self.dangers = {
            name: table.loc[ids, list(REACTION_COLUMNS)].to_numpy(dtype=bool)
            for name, table in dangers.items()
        }
        self.release = releases.loc[ids, list(RELEASE_COLUMNS)].to_numpy(dtype=float)
        # the perfect classifier's floor of each configuration, in the order of `names`
        of_sample = predictions["configuration"].astype(str).to_numpy()
        groups = [predictions[of_sample == name] for name in names]
        self.floors = {
            name: np.array([oracle_summary(g, table)["E_danger"] for g in groups])
            for name, table in dangers.items()
        }

    def shares(self, flags: np.ndarray) -> tuple[float, np.ndarray]:
        """Pooled share of the events and the share per configuration."""
        per = np.bincount(self.of_event, weights=flags, minlength=len(self.events))
        return float(flags.mean()), per / self.events

    def fallback_samples(self, deadline: float) -> tuple[np.ndarray, np.ndarray]:
        """Which samples are in time, and per event where the fallback is judged: its
        last sample in time, or its first if none is."""
        in_time = self.waited <= deadline + DEADLINE_TOLERANCE
        last = np.maximum.reduceat(np.where(in_time, self.position, -1), self.start)
        return in_time, np.where(last >= 0, last, self.start)

    def of_decisions(self, decided: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """A sequential policy's decisions as (decided sample, column)."""
        at = self.label.loc[decided["sample"].to_numpy()].to_numpy()
        names = reactions_of(decided)
        column = np.array([-1 if r == "" else REACTION_COLUMNS.index(r) for r in names])
        return at, column

    def rows(self, parameters, deadline, at, column, fallbacks, eps) -> list[dict]:
        """The grid's rows of one setting, one per fallback."""
        reacted = column >= 0
        row = {**parameters, "deadline": deadline}
        true_reaction = reacted & (column == self.truth[at])
        paper_excess, pooled = 0.0, []
        worst_opt = 1.0
        for name, table in self.dangers.items():
            dangerous = reacted & table[at, np.maximum(column, 0)]
            pooled_opt, opt = self.shares(true_reaction & ~dangerous)
            _, danger_share = self.shares(dangerous)
            pooled.append(pooled_opt)
            worst_opt = min(worst_opt, float(opt.min()))
            row[f"worst_E_danger_{name}"] = float(danger_share.max())
            row[f"worst_excess_{name}"] = float((danger_share - self.floors[name]).max())
            if name in ADMITTING_DEFINITIONS and name != "harm":
                paper_excess = max(paper_excess, row[f"worst_excess_{name}"])
        row["E_opt"], row["worst_E_opt"] = min(pooled), worst_opt
        out = []
        for fallback in fallbacks:
            # the reaction run: the decided one, or the fallback's (zero-g: no column)
            runs = FALLBACK_REACTIONS[fallback]
            ran = np.where(
                reacted, column, REACTION_COLUMNS.index(runs) if runs in REACTION_COLUMNS else -1
            )
            harmed, harmed_share = self.shares(
                (ran >= 0) & self.dangers["harm"][at, np.maximum(ran, 0)]
            )
            t_free = self.release[at, np.where(ran >= 0, ran, RELEASE_COLUMNS.index(runs))]
            _, within = self.shares(t_free <= REAL_ROBOT_RELEASE)
            excess = float((harmed_share - self.floors["harm"]).max())
            out.append(
                {
                    **row,
                    "fallback": fallback,
                    **release_summary(t_free),
                    "worst_released_130ms": float(within.min()),
                    "harmed": harmed,
                    "worst_excess_harmed": excess,
                    "admissible": max(paper_excess, excess) <= eps + 1e-12,
                }
            )
        return out


def _monitor_grid(
    predictions, dangers, probability, candidates, releases, deadlines, fallbacks, eps
) -> pd.DataFrame:
    """Every candidate (parameters, policy on ``_evidence``) at every deadline and
    fallback, scored one decision per contact in every configuration."""
    grid = _Grid(predictions, dangers, probability, releases)
    rows = []
    for parameters, policy in candidates:
        per_sample = predict_action(policy, grid.X)  # once for every deadline
        for deadline in deadlines:
            decided = first_reactions(per_sample, grid.X, deadline)
            at, column = grid.of_decisions(decided)
            rows += grid.rows(parameters, deadline, at, column, fallbacks, eps)
    return pd.DataFrame(rows)


def _threshold_grid(
    predictions, dangers, probability, releases, deadlines, fallbacks, eps
) -> pd.DataFrame:
    """:func:`_monitor_grid` of the threshold policies on the evidence, every pair of
    :data:`MONITOR_T_LOW` and :data:`MONITOR_T_HIGH` at once: an event's first reaction
    is its first sample whose evidence is below ``t_low`` or above ``t_high``, found for
    each threshold in one pass over the samples (a test holds the two grids equal)."""
    grid = _Grid(predictions, dangers, probability, releases)

    def first(flags: np.ndarray) -> np.ndarray:
        """Per event, the first sample where ``flags`` holds (``n`` where none does)."""
        return np.minimum.reduceat(np.where(flags, grid.position, grid.n), grid.start)

    # NaN evidence is neither below nor above: no reaction, as the policy
    retract = {t: first(grid.evidence < t) for t in MONITOR_T_LOW}
    opening = {t: first(grid.evidence > t) for t in MONITOR_T_HIGH}
    rows = []
    for t_low in MONITOR_T_LOW:
        for t_high in MONITOR_T_HIGH:
            ThresholdPolicy(t_low, t_high)  # the policy's own check of the pair
            r, o = retract[t_low], opening[t_high]
            k = np.minimum(r, o)
            for deadline in deadlines:
                in_time, fallback_at = grid.fallback_samples(deadline)
                reacted = (k < grid.n) & in_time[np.minimum(k, grid.n - 1)]
                at = np.where(reacted, k, fallback_at)
                column = np.where(reacted, np.where(r < o, 0, 1 + grid.chain[at]), -1)
                parameters = {"t_low": t_low, "t_high": t_high}
                rows += grid.rows(parameters, deadline, at, column, fallbacks, eps)
    return pd.DataFrame(rows)


# how the admissible points are ranked (column, ascending): the person's outcome first
RANKING = (
    ("released_130ms", False),
    ("released_300ms", False),
    ("harmed", True),
    ("E_opt", False),
    ("deadline", False),
)


def _recommend(table: pd.DataFrame, ties: list[str], ascending: list[bool]) -> pd.DataFrame:
    """Mark the best admissible row by :data:`RANKING` (then ``ties``) as recommended."""
    table["recommended"] = False
    admissible = table[table["admissible"]]
    if len(admissible):
        columns = [c for c, _ in RANKING] + ties
        order = admissible.sort_values(
            columns, ascending=[a for _, a in RANKING] + ascending, kind="stable"
        )
        table.loc[order.index[0], "recommended"] = True
    return table
