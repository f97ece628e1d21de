"""Decision policies over tables: from a contact's predictions to a reaction, and the time
waited.

The threshold and expected-harm policies are the robot side's own objects
(:mod:`prcontact.monitor.policy`, what the 1 kHz monitor streams tick by tick);
:class:`ConformalPolicy` is offline only. :func:`predict_action` gives, for
each row of a table (one classified sample: the probabilities of
:func:`prcontact.learn.evaluate.leave_one_unit_out`, or of the monitor), the
action ``retraction``, ``structure_opening`` (with its ``chain``, 0-2; -1 for none) or ``fallback``
(zero-g: the policy is not sure at that sample), and ``waited``, the time since detection
at which the decision is taken. :class:`SequentialPolicy` turns a per-sample policy into
one decision per contact, as the monitor does: the first reaction before a deadline, or
the fallback at the deadline.

The fronts of :mod:`prcontact.safety.fronts` are the same policies evaluated over a
grid of parameters at once; :func:`outcome_rates` scores any policy's actions the same
way (tested to agree).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from prcontact.control.reactions import OPENINGS, RETRACTION, Action
from prcontact.data.predictions import conformal_columns
from prcontact.monitor.config import DEADLINE_TOLERANCE
from prcontact.monitor.policy import (
    OUTCOME_TARGETS,
    P_CHAIN,
    Policy,
    choice_actions,
    outcome_choices,
)
from prcontact.safety.labels import Outcomes, judge

# how the tables name the actions (control.reactions.Action): where a policy does not react
# at a sample, it falls back to zero-g
LABELS = {
    Action.RETRACTION: "retraction",
    Action.STRUCTURE_OPENING: "structure_opening",
    Action.ZERO_G: "fallback",
}
RETRACT = LABELS[Action.RETRACTION]
OPEN = LABELS[Action.STRUCTURE_OPENING]
FALLBACK = LABELS[Action.ZERO_G]
# the actions as a categorical column: tables of them are built thousands of times while
# policies are tuned, and strings cost far more to build
ACTIONS = pd.CategoricalDtype([RETRACT, OPEN, FALLBACK])


def predict_action(policy: Policy | ConformalPolicy, X: pd.DataFrame) -> pd.DataFrame:
    """The action of a policy for each sample of a table.

    Parameters
    ----------
    policy : Policy or ConformalPolicy
        The policy (its ``decide``: :mod:`prcontact.monitor.policy`).
    X : pandas.DataFrame
        Samples with the policy's columns and ``t_since_detection``.

    Returns
    -------
    pandas.DataFrame
        ``action`` (:data:`LABELS`: a sample where the policy is not sure falls back),
        ``chain`` (0-2 for a structure opening, else -1) and ``waited`` (s), indexed like
        ``X``.
    """
    code, chain = policy.decide(X)
    index = np.select(
        [code == int(Action.RETRACTION), code == int(Action.STRUCTURE_OPENING)],
        [ACTIONS.categories.get_loc(RETRACT), ACTIONS.categories.get_loc(OPEN)],
        default=ACTIONS.categories.get_loc(FALLBACK),
    )
    action = pd.Categorical.from_codes(index, dtype=ACTIONS)
    return pd.DataFrame(
        {
            "action": action,
            "chain": np.where(action == OPEN, chain, -1),
            "waited": X["t_since_detection"].to_numpy(dtype=float),
        },
        index=X.index,
    )


@dataclass(frozen=True)
class ConformalPolicy:
    """Class-conditional conformal prediction sets read as decisions: ``{collision}``
    retracts, ``{clamping}`` opens the structure, both or none fall back.

    A class enters the set where its conformal p-value (columns ``conformal_p_collision``
    and ``conformal_p_clamping``, from :func:`prcontact.safety.certify.conformal_p_values`)
    is at least its level ``epsilon``: each class is then missed in at most that share
    of its own samples, if the contact is exchangeable with the calibration data.

    Parameters
    ----------
    epsilon_collision : float
        Miscoverage allowed for collisions, in (0, 1).
    epsilon_clamping : float
        Miscoverage allowed for clampings, in (0, 1).
    prefix : str
        Prefix of the p-value columns (several probability sources may be calibrated).
    """

    epsilon_collision: float
    epsilon_clamping: float
    prefix: str = "conformal"

    def decide(self, X: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """The reaction for each sample (as a threshold policy's ``decide``).

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with the two p-value columns and ``p_chain_*``.

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value and the chain (0-based,
            -1 unless an opening) of each sample.
        """
        collision, clamping = conformal_columns(self.prefix)
        in_collision = X[collision].to_numpy() >= self.epsilon_collision
        in_clamping = X[clamping].to_numpy() >= self.epsilon_clamping
        retract, opening = in_collision & ~in_clamping, in_clamping & ~in_collision
        action = np.select(
            [retract, opening],
            [int(Action.RETRACTION), int(Action.STRUCTURE_OPENING)],
            default=int(Action.NONE),
        )
        chain = np.where(opening, X[list(P_CHAIN)].to_numpy().argmax(axis=1), -1)
        return action, chain


@dataclass(frozen=True, eq=False)
class CrossFittedOutcomePolicy:
    """:class:`~prcontact.monitor.policy.OutcomePolicy` on outcome probabilities already
    predicted: each held-out sample's from a model that never saw its block
    (:func:`prcontact.learn.outcome_model.cross_fitted_outcomes`), as one deployed model
    meets a new configuration.

    Parameters
    ----------
    predicted : pandas.DataFrame
        The outcome model's probabilities, indexed like the tables it decides,
        columns :data:`~prcontact.monitor.policy.OUTCOME_TARGETS`.
    price : float
        How many missed release deadlines one harmful reaction costs.
    """

    predicted: pd.DataFrame
    price: float

    def decide(self, X: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """The reaction for each sample (as a threshold policy's ``decide``).

        Parameters
        ----------
        X : pandas.DataFrame
            Samples, indexed as :attr:`predicted`.

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value (``NONE`` where the
            outcome policy's zero-g is the least costly: it waits) and the chain (0-based,
            -1 unless an opening).
        """
        p = self.predicted.loc[X.index, list(OUTCOME_TARGETS)].to_numpy(dtype=float)
        return choice_actions(outcome_choices(p, [self.price])[:, 0])


@dataclass(frozen=True)
class SequentialPolicy:
    """One decision per contact, as the 1 kHz monitor takes it: the first reaction of
    ``policy`` within ``deadline`` of the detection; the fallback at the deadline if none
    came (judged at the contact's last sample within the deadline, or its first).

    Parameters
    ----------
    policy : Policy or ConformalPolicy
        The per-sample policy (with ``evidence=True``, a sequential test on the evidence).
    deadline : float
        Longest wait after detection (s): see :data:`prcontact.safety.per_contact.DEADLINE`.
    """

    policy: Policy | ConformalPolicy
    deadline: float

    def predict_action(self, X: pd.DataFrame) -> pd.DataFrame:
        """The decision of each contact (event).

        Parameters
        ----------
        X : pandas.DataFrame
            The event's samples, as for the wrapped policy.

        Returns
        -------
        pandas.DataFrame
            One row per event (indexed by ``event_id``): ``action``, ``chain``,
            ``waited`` (s) and ``sample``, the row label of ``X`` where it was decided.
        """
        return first_reactions(predict_action(self.policy, X), X, self.deadline)


def first_reactions(per_sample: pd.DataFrame, X: pd.DataFrame, deadline: float) -> pd.DataFrame:
    """:meth:`SequentialPolicy.predict_action` from the per-sample actions already taken
    (:func:`predict_action`), so that one policy's actions serve several deadlines.

    Parameters
    ----------
    per_sample : pandas.DataFrame
        :func:`predict_action` of the policy on ``X``.
    X : pandas.DataFrame
        The samples (``event_id``).
    deadline : float
        Longest wait after detection (s).

    Returns
    -------
    pandas.DataFrame
        As :meth:`SequentialPolicy.predict_action`.
    """
    every = per_sample.assign(event_id=X["event_id"].to_numpy(), sample=X.index)
    every = every.sort_values(["event_id", "waited"], kind="stable")
    frame = every[every["waited"].to_numpy() <= deadline + DEADLINE_TOLERANCE]
    reacted = frame[frame["action"] != FALLBACK]
    first = reacted.groupby("event_id").head(1).set_index("event_id")
    last = frame.groupby("event_id").tail(1).set_index("event_id")
    # events with no sample in time: the fallback at the deadline (on their first row,
    # which only serves to look up the event's truth)
    late = every.groupby("event_id").head(1).set_index("event_id")
    late = late.drop(index=last.index)
    # as the monitor: the fallback comes at the deadline, also for a contact whose
    # classified samples ended sooner (its last sample stands for its truth)
    out = pd.concat([last, late]).assign(action=FALLBACK, chain=-1, waited=deadline)
    out.loc[first.index] = first[out.columns]
    return out[["action", "chain", "waited", "sample"]].sort_index()


def decision_outcomes(
    actions: pd.DataFrame, predictions: pd.DataFrame, danger: pd.DataFrame
) -> Outcomes:
    """What the decided reactions do, one outcome per row of ``actions``
    (:func:`~prcontact.safety.labels.judge`).

    Parameters
    ----------
    actions : pandas.DataFrame
        From a policy's ``predict_action`` (with a ``sample`` column for a sequential
        policy's per-event rows; otherwise indexed like ``predictions``).
    predictions : pandas.DataFrame
        The samples the policy decided on (``sample`` indexes ``danger``), with the true
        ``contact_type`` and ``chain``.
    danger : pandas.DataFrame
        A danger table.

    Returns
    -------
    Outcomes
        Optimal, dangerous, less dangerous, fallback, in the order of ``actions``.
    """
    rows = actions["sample"].to_numpy() if "sample" in actions else actions.index.to_numpy()
    truth = predictions.loc[rows]
    return judge(truth, danger.loc[truth["sample"].to_numpy()], reactions_of(actions))


def reactions_of(actions: pd.DataFrame) -> np.ndarray:
    """The reaction each decided action runs, named as the danger tables' columns.

    Parameters
    ----------
    actions : pandas.DataFrame
        ``action`` and ``chain`` (0-2 for an opening), from a policy's ``predict_action``.

    Returns
    -------
    numpy.ndarray
        ``retraction``, ``structure_opening_1`` ... ``_3``, or ``""`` for the fallback.
    """
    action = actions["action"]  # compared as a column: fast for a categorical one
    chain = actions["chain"].to_numpy()
    return np.select(
        [(action == RETRACT).to_numpy(), (action == OPEN).to_numpy()],
        [RETRACTION, np.array(OPENINGS)[np.clip(chain, 0, 2)]],
        default="",
    )


def outcome_rates(
    actions: pd.DataFrame, predictions: pd.DataFrame, danger: pd.DataFrame
) -> dict[str, float]:
    """Shares of optimal, dangerous, less dangerous reactions and fallbacks.

    Parameters
    ----------
    actions, predictions, danger : pandas.DataFrame
        As for :func:`decision_outcomes`.

    Returns
    -------
    dict
        ``R_opt``, ``R_danger``, ``R_ldanger`` and ``R_fb`` (over the rows of ``actions``).
    """
    o = decision_outcomes(actions, predictions, danger)
    n = max(len(actions), 1)
    return {
        "R_opt": float(o.optimal.sum() / n),
        "R_danger": float(o.dangerous.sum() / n),
        "R_ldanger": float(o.less_dangerous.sum() / n),
        "R_fb": float(o.fallback.sum() / n),
    }
