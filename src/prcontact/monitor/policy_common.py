"""What the decision policies share: the evidence of a contact so far, the class
probabilities, and the reactions as indices (:mod:`prcontact.monitor.policy`). Needs only
numpy: it runs on the robot side."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from prcontact.control.reactions import CLASS_REACTIONS, FALLBACK, Action

# the true classes an expected-harm table has a row for, in the order of the reactions of
# CLASS_REACTIONS (its columns) whose class they are: the retraction is the collision's,
# the opening of chain k the clamping of chain k's
HARM_CLASSES = ("collision", "clamping_1", "clamping_2", "clamping_3")
# expected costs closer than this are equal (the scalar tick and the table round apart)
TIE = 1e-12
# the logits of probabilities are taken within these bounds (a network's 0 or 1 has none)
_P_MIN = 1e-12
# the reactions an outcome policy chooses among: the class reactions and zero-g
OUTCOME_REACTIONS = (*CLASS_REACTIONS, FALLBACK)


def clamping_score(X: Mapping, probability: str, evidence: bool) -> np.ndarray:
    """A table's ``p(clamping)`` column, or its :func:`running_evidence`.

    Parameters
    ----------
    X : mapping of str to array_like
        A table with the probability column (and ``event_id``, ``t_since_detection``
        for the evidence).
    probability : str
        The column holding ``p(clamping)``.
    evidence : bool
        The evidence since detection instead of the column itself.

    Returns
    -------
    numpy.ndarray
        One value per sample.
    """
    p = np.asarray(X[probability], dtype=float)
    if evidence:
        return running_evidence(p, np.asarray(X["event_id"]), np.asarray(X["t_since_detection"]))
    return p


def _logit(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, _P_MIN, 1.0 - _P_MIN)
    return np.log(q / (1.0 - q))


def _logit_scalar(p: float) -> float:
    """:func:`_logit` of one tick, with math (numpy's scalar path costs microseconds)."""
    q = min(max(p, _P_MIN), 1.0 - _P_MIN)
    return math.log(q / (1.0 - q))


class EvidenceSoFar:
    """The streamed :func:`running_evidence` of one contact, tick by tick."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the contact."""
        self._z_sum, self._z_n = 0.0, 0

    def add(self, p_clamping: float) -> float:
        """Add a tick.

        Parameters
        ----------
        p_clamping : float
            The tick's ``p(clamping)``.

        Returns
        -------
        float
            The evidence so far, as a probability.
        """
        self._z_sum += _logit_scalar(p_clamping)
        self._z_n += 1
        return 1.0 / (1.0 + math.exp(-self._z_sum / self._z_n))


def running_evidence(p: np.ndarray, event: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``p(clamping)`` from all the evidence of the contact so far (causal).

    The running mean of the logits of each event's samples, in the order of ``t``, up to
    and including each sample: what the robot knows at that tick. Independent samples add
    up as log-odds do; the mean keeps the scale of one sample.

    Parameters
    ----------
    p : numpy.ndarray
        ``p(clamping)`` per sample, ``(N,)``.
    event : numpy.ndarray
        The event of each sample.
    t : numpy.ndarray
        Time since detection of each sample (s).

    Returns
    -------
    numpy.ndarray
        The accumulated probability, in the order of the inputs.
    """
    p = np.asarray(p, dtype=float)
    order = np.lexsort((np.asarray(t), np.asarray(event)))
    z = _logit(p[order])
    e = np.asarray(event)[order]
    start = np.ones(len(e), bool)
    start[1:] = e[1:] != e[:-1]
    group = np.cumsum(start) - 1
    first = np.flatnonzero(start)
    total = np.cumsum(z)
    before = np.concatenate([[0.0], total])[first][group]  # sum before the event's start
    count = np.arange(len(e)) - first[group] + 1
    out = np.empty(len(p))
    out[order] = 1.0 / (1.0 + np.exp(-(total - before) / count))
    return out


def class_probabilities(p_clamping: np.ndarray, p_chain: np.ndarray) -> np.ndarray:
    """``P(collision) = 1 - p`` and ``P(clamping of chain k) = p p_chain_k``.

    Parameters
    ----------
    p_clamping : numpy.ndarray
        ``(N,)``.
    p_chain : numpy.ndarray
        ``(N, 3)``, each row summing to 1.

    Returns
    -------
    numpy.ndarray
        ``(N, 4)``, columns :data:`HARM_CLASSES`.
    """
    p = np.asarray(p_clamping, dtype=float)[:, None]
    return np.hstack([1.0 - p, p * np.asarray(p_chain, dtype=float)])


def choice_actions(best: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices into :data:`OUTCOME_REACTIONS` (-1: none) as actions and 0-based chains.

    Parameters
    ----------
    best : numpy.ndarray
        ``(N,)`` from :func:`~prcontact.monitor.outcome_policy.outcome_choices`.

    Returns
    -------
    tuple of numpy.ndarray
        As :meth:`~prcontact.monitor.outcome_policy.OutcomePolicy.decide`.
    """
    zero_g = len(OUTCOME_REACTIONS) - 1
    # zero-g least costly: no reaction is worth its risk yet; wait (the monitor falls back
    # at its deadline)
    action = np.select(
        [best == 0, (best > 0) & (best < zero_g)],
        [int(Action.RETRACTION), int(Action.STRUCTURE_OPENING)],
        default=int(Action.NONE),
    )
    return action, np.where((best > 0) & (best < zero_g), best - 1, -1)


def action_of(best: int) -> tuple[Action, int]:
    """One index into :data:`OUTCOME_REACTIONS` as an action and its chain (zero-g: none
    yet, as :func:`choice_actions`).

    Parameters
    ----------
    best : int
        An index into :data:`OUTCOME_REACTIONS` (or into
        :data:`~prcontact.control.reactions.CLASS_REACTIONS`, its start).

    Returns
    -------
    tuple of (Action, int)
        The action and the chain to open (0-based; -1 otherwise).
    """
    if best == 0:
        return Action.RETRACTION, -1
    if best == len(OUTCOME_REACTIONS) - 1:
        return Action.NONE, -1
    return Action.STRUCTURE_OPENING, best - 1
