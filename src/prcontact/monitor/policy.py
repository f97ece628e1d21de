"""The decision policy: from the classifiers' probabilities to a reaction, one protocol for
the robot and for offline evaluation.

A policy is streamed through a contact: :meth:`ThresholdPolicy.reset` at the detection,
then :meth:`ThresholdPolicy.update` on each classified tick, which returns the reaction
it would choose now (``RETRACTION``, ``STRUCTURE_OPENING`` with its chain) or ``NONE``
(not sure yet). The 1 kHz monitor executes the first reaction, or falls back to zero-g
at its deadline. :meth:`ThresholdPolicy.decide` is the same policy over a whole table of
samples at once (numpy, each event in the order of its time since detection), which is
how ``prcontact evaluate`` and ``prcontact compare`` score it; a test holds the two equal
on the monitor's own logs. Needs only numpy: it runs on the robot side.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from prcontact.control.reactions import Action

P_CHAIN = ("p_chain_0", "p_chain_1", "p_chain_2")
# the logits of probabilities are taken within these bounds (a network's 0 or 1 has none)
_P_MIN = 1e-12


def _logit(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, _P_MIN, 1.0 - _P_MIN)
    return np.log(q / (1.0 - q))


def _logit_scalar(p: float) -> float:
    """:func:`_logit` of one tick, with math (numpy's scalar path costs microseconds)."""
    q = min(max(p, _P_MIN), 1.0 - _P_MIN)
    return math.log(q / (1.0 - q))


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


@dataclass
class ThresholdPolicy:
    """A collision below ``t_low``, a clamping above ``t_high`` on ``p(clamping)``, no
    reaction between; optionally on the evidence since detection, and behind gates.

    The paper's single threshold ``p_th`` is ``ThresholdPolicy(1 - p_th, p_th)``. The
    clamped chain is the most probable one.

    Parameters
    ----------
    t_low : float
        Retract where ``p(clamping) < t_low`` (at most 0.5).
    t_high : float
        Open the structure where ``p(clamping) > t_high`` (at least 0.5).
    probability : str
        Offline: the column of a table holding ``p(clamping)`` (on the robot, the
        monitor's networks give it).
    evidence : bool
        Decide on :func:`running_evidence` instead of the tick alone.
    gates : tuple of (str, float)
        Offline: ``(column, level)``, no reaction wherever the column exceeds the level
        (the ensemble's disagreement, the input's unfamiliarity). The monitor runs
        policies without gates.

    Attributes
    ----------
    score_ : float
        After :meth:`update`: what the thresholds were applied to (the tick's
        ``p(clamping)`` or the evidence so far).
    """

    t_low: float
    t_high: float
    probability: str = "p_clamping"
    evidence: bool = False
    gates: tuple[tuple[str, float], ...] = ()
    score_: float = field(default=math.nan, init=False, compare=False, repr=False)
    _z_sum: float = field(default=0.0, init=False, compare=False, repr=False)
    _z_n: int = field(default=0, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.t_low <= 0.5 <= self.t_high <= 1.0:
            raise ValueError(
                f"thresholds need 0 <= t_low <= 0.5 <= t_high <= 1, got t_low={self.t_low}, "
                f"t_high={self.t_high}"
            )

    # --- streaming, tick by tick (the monitor) ---------------------------------------------

    def reset(self) -> None:
        """Forget the contact: the next :meth:`update` is the first tick of a new one."""
        self._z_sum, self._z_n, self.score_ = 0.0, 0, math.nan

    def update(self, p_clamping: float, p_chain: np.ndarray) -> tuple[Action, int]:
        """One classified tick.

        Parameters
        ----------
        p_clamping : float
            This tick's ``p(clamping)``.
        p_chain : numpy.ndarray
            This tick's chain probabilities, ``(3,)``.

        Returns
        -------
        tuple of (Action, int)
            ``RETRACTION``, ``STRUCTURE_OPENING`` or ``NONE`` (not sure yet), and the
            chain to open (0-based; -1 otherwise).
        """
        if self.evidence:
            self._z_sum += _logit_scalar(p_clamping)
            self._z_n += 1
            self.score_ = 1.0 / (1.0 + math.exp(-self._z_sum / self._z_n))
        else:
            self.score_ = float(p_clamping)
        # NaN compares false on both sides: no reaction
        if self.score_ < self.t_low:
            return Action.RETRACTION, -1
        if self.score_ > self.t_high:
            return Action.STRUCTURE_OPENING, int(np.argmax(p_chain))
        return Action.NONE, -1

    # --- a whole table at once (offline evaluation) ----------------------------------------

    def score(self, X: Mapping) -> np.ndarray:
        """What the thresholds apply to, for every sample of a table.

        Parameters
        ----------
        X : mapping of str to array_like
            A table (for example a pandas DataFrame) with the probability column (and
            ``event_id``, ``t_since_detection`` for the evidence).

        Returns
        -------
        numpy.ndarray
            One value per sample; above 0.5 the policy's class is clamping.
        """
        p = np.asarray(X[self.probability], dtype=float)
        if self.evidence:
            return running_evidence(
                p, np.asarray(X["event_id"]), np.asarray(X["t_since_detection"])
            )
        return p

    def decide(self, X: Mapping) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` for every sample of a table, each event streamed in the order of
        its time since detection.

        Parameters
        ----------
        X : mapping of str to array_like
            A table with the probability column, ``p_chain_0`` .. ``p_chain_2`` (and
            ``event_id``, ``t_since_detection`` for the evidence), and the gates' columns.

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value and the chain (0-based,
            -1 unless an opening) of each sample.
        """
        p = self.score(X)
        open_gate = np.ones(len(p), bool)
        for column, level in self.gates:
            open_gate &= np.asarray(X[column], dtype=float) <= level
        retract = (p < self.t_low) & open_gate
        opening = (p > self.t_high) & open_gate
        action = np.select(
            [retract, opening],
            [int(Action.RETRACTION), int(Action.STRUCTURE_OPENING)],
            default=int(Action.NONE),
        )
        p_chain = np.column_stack([np.asarray(X[c], dtype=float) for c in P_CHAIN])
        chain = np.where(opening, p_chain.argmax(axis=1), -1)
        return action, chain
