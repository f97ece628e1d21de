"""The decision policies: from the classifiers' probabilities to a reaction, one protocol
(:class:`Policy`) for the robot and for offline evaluation.

A policy is streamed through a contact: :meth:`~Policy.reset` at the detection, then
:meth:`~Policy.update` on each classified tick, which returns the reaction it would
choose now (``RETRACTION``, ``STRUCTURE_OPENING`` with its chain) or ``NONE`` (not sure
yet). The 1 kHz monitor executes the first reaction, or falls back to zero-g at its
deadline. :meth:`~Policy.decide` is the same policy over a whole table of samples at
once (numpy, each event in the order of its time since detection), which is how
``prcontact evaluate`` and ``prcontact compare`` score it; a test holds the two equal on
the monitor's own logs. Needs only numpy: it runs on the robot side.

- :class:`ThresholdPolicy`: class-wise thresholds on ``p(clamping)`` (the paper's single
  ``p_th`` is a special case).
- :class:`ExpectedHarmPolicy`: the reaction with the least expected cost under the class
  and chain probabilities, from a table of how often each reaction harms each class.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from prcontact.control.reactions import CLASS_REACTIONS, Action
from prcontact.monitor.kernels import least_cost_choices

P_CHAIN = ("p_chain_0", "p_chain_1", "p_chain_2")
# the true classes an expected-harm table has a row for, in the order of the reactions of
# CLASS_REACTIONS (its columns) whose class they are: the retraction is the collision's,
# the opening of chain k the clamping of chain k's
HARM_CLASSES = ("collision", "clamping_1", "clamping_2", "clamping_3")
# expected costs closer than this are equal (the scalar tick and the table round apart)
TIE = 1e-12
# the logits of probabilities are taken within these bounds (a network's 0 or 1 has none)
_P_MIN = 1e-12


def _clamping_score(X: Mapping, probability: str, evidence: bool) -> np.ndarray:
    """A table's ``p(clamping)`` column, or its :func:`running_evidence`."""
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


class Policy(Protocol):
    """What the monitor streams and the evaluation scores (module docstring)."""

    score_: float

    def reset(self) -> None:
        """Forget the contact."""

    def score(self, X: Mapping) -> np.ndarray:
        """What the policy's class rests on (``p(clamping)`` or the evidence), per sample
        of a table.

        Parameters
        ----------
        X : mapping of str to array_like
            A table.

        Returns
        -------
        numpy.ndarray
            One value per sample; above 0.5 the class is clamping.
        """

    def update(self, p_clamping: float, p_chain: np.ndarray) -> tuple[Action, int]:
        """One classified tick: the reaction now (or ``NONE``) and its chain.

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

    def decide(self, X: Mapping) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` over a table, each event streamed in the order of its time since
        detection.

        Parameters
        ----------
        X : mapping of str to array_like
            A table with the probability column, ``p_chain_0`` .. ``p_chain_2`` (and
            ``event_id``, ``t_since_detection`` for the evidence).

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value and the chain (0-based,
            -1 unless an opening) of each sample.
        """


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
    _so_far: EvidenceSoFar = field(
        default_factory=EvidenceSoFar, init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        if not 0.0 <= self.t_low <= 0.5 <= self.t_high <= 1.0:
            raise ValueError(
                f"thresholds need 0 <= t_low <= 0.5 <= t_high <= 1, got t_low={self.t_low}, "
                f"t_high={self.t_high}"
            )

    # --- streaming, tick by tick (the monitor) ---------------------------------------------

    def reset(self) -> None:
        """Forget the contact: the next :meth:`update` is the first tick of a new one."""
        self._so_far.reset()
        self.score_ = math.nan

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
        self.score_ = self._so_far.add(p_clamping) if self.evidence else float(p_clamping)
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
        return _clamping_score(X, self.probability, self.evidence)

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


@dataclass(eq=False)
class ExpectedHarmPolicy:
    """The reaction with the least expected cost, where a harmful reaction costs ``price``
    optimal ones; the fallback (no reaction, cost 0) where every reaction costs more.

    The class probabilities are ``P(collision) = 1 - p`` and ``P(clamping of chain k) =
    p p_chain_k``, with ``p`` the tick's ``p(clamping)`` or the evidence since detection.
    A reaction ``r`` harms a contact of class ``c`` with probability ``harm[c, r]``
    (learned from counterfactual outcomes: :func:`prcontact.safety.expected_harm.harm_table`)
    and is optimal for its own class where it does not harm it, so its cost is

        cost(r) = price * sum_c P(c) harm[c, r] - P(c_r) (1 - harm[c_r, r]).

    This is the Bayes decision for "the most optimal reactions with expected harm at most
    a budget" (the Lagrangian of that problem, with ``price`` its multiplier): tuning
    ``price`` on training data tunes the budget. Unlike thresholds on ``p(clamping)``, it
    weighs which mistake harms (a retraction that closes a clamping, an opening of the
    wrong chain) and may open a chain other than the most probable one where that is safer.

    Parameters
    ----------
    harm : array_like
        ``(4, 4)``: rows :data:`HARM_CLASSES`, columns
        :data:`~prcontact.control.reactions.CLASS_REACTIONS`; each in [0, 1].
    price : float
        How many optimal reactions one harmful reaction costs (>= 0; ``inf`` never
        reacts).
    probability : str
        Offline: the column of a table holding ``p(clamping)``.
    evidence : bool
        Use :func:`running_evidence` instead of the tick's ``p(clamping)``.

    Attributes
    ----------
    score_ : float
        After :meth:`update`: the ``p(clamping)`` the class probabilities used.
    cost_ : float
        After :meth:`update`: the least cost of a reaction (NaN before a classification).
    """

    harm: np.ndarray
    price: float
    probability: str = "p_clamping"
    evidence: bool = False
    score_: float = field(default=math.nan, init=False, compare=False, repr=False)
    cost_: float = field(default=math.nan, init=False, compare=False, repr=False)
    _so_far: EvidenceSoFar = field(
        default_factory=EvidenceSoFar, init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        harm = np.array(self.harm, dtype=float)
        shape = (len(HARM_CLASSES), len(CLASS_REACTIONS))
        if harm.shape != shape:
            raise ValueError(
                f"the harm table needs {shape[0]} rows ({', '.join(HARM_CLASSES)}) of "
                f"{shape[1]} reactions ({', '.join(CLASS_REACTIONS)}), got shape {harm.shape}"
            )
        if not np.all((harm >= 0.0) & (harm <= 1.0)):
            raise ValueError("the harm table holds probabilities: every entry in [0, 1]")
        if not self.price >= 0.0:  # NaN too
            raise ValueError(f"price = {self.price} must be >= 0 (inf never reacts)")
        harm.flags.writeable = False
        self.harm = harm
        # the streamed tick runs on floats: numpy's small-array calls cost microseconds;
        # per reaction, its column of harm and the share of its own class it keeps safe
        self._columns = tuple(tuple(float(h) for h in harm[:, r]) for r in range(shape[1]))
        self._keeps = tuple(1.0 - float(harm[r, r]) for r in range(shape[1]))

    # --- streaming, tick by tick (the monitor) ---------------------------------------------

    def reset(self) -> None:
        """Forget the contact: the next :meth:`update` is the first tick of a new one."""
        self._so_far.reset()
        self.score_ = self.cost_ = math.nan

    def update(self, p_clamping: float, p_chain: np.ndarray) -> tuple[Action, int]:
        """One classified tick: the reaction of least cost, if it costs less than none.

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
        p = self._so_far.add(p_clamping) if self.evidence else float(p_clamping)
        self.score_ = p
        c1, c2, c3 = p_chain.tolist()
        if not math.isfinite(p + c1 + c2 + c3):  # a sum is finite where each term is
            self.cost_ = math.nan
            return Action.NONE, -1
        P = (1.0 - p, p * c1, p * c2, p * c3)
        price, keeps = self.price, self._keeps
        # inf * 0 (a harmless reaction at an infinite price) is NaN, never chosen
        costs = [
            price * (P[0] * h0 + P[1] * h1 + P[2] * h2 + P[3] * h3) - P[r] * keeps[r]
            for r, (h0, h1, h2, h3) in enumerate(self._columns)
        ]
        least = min((c for c in costs if c == c), default=math.inf)
        # as least_cost_reactions: costs within TIE of the least are ties, the first wins
        best = next(r for r, c in enumerate(costs) if c <= least + TIE) if least < -TIE else -1
        self.cost_ = least if best >= 0 else 0.0
        if best < 0:
            return Action.NONE, -1
        if best == 0:
            return Action.RETRACTION, -1
        return Action.STRUCTURE_OPENING, best - 1

    # --- a whole table at once (offline evaluation) ----------------------------------------

    def score(self, X: Mapping) -> np.ndarray:
        """The ``p(clamping)`` the class probabilities use, for every sample of a table.

        Parameters
        ----------
        X : mapping of str to array_like
            A table with the probability column (and ``event_id``,
            ``t_since_detection`` for the evidence).

        Returns
        -------
        numpy.ndarray
            One value per sample.
        """
        return _clamping_score(X, self.probability, self.evidence)

    def decide(self, X: Mapping) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` for every sample of a table, each event streamed in the order of
        its time since detection.

        Parameters
        ----------
        X : mapping of str to array_like
            A table with the probability column, ``p_chain_0`` .. ``p_chain_2`` (and
            ``event_id``, ``t_since_detection`` for the evidence).

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value and the chain (0-based,
            -1 unless an opening) of each sample.
        """
        p_chain = np.column_stack([np.asarray(X[c], dtype=float) for c in P_CHAIN])
        best = least_cost_reactions(self.score(X), p_chain, self.harm, [self.price])[:, 0]
        action = np.select(
            [best == 0, best > 0],
            [int(Action.RETRACTION), int(Action.STRUCTURE_OPENING)],
            default=int(Action.NONE),
        )
        return action, np.where(best > 0, best - 1, -1)


def least_cost_reactions(
    p_clamping: np.ndarray, p_chain: np.ndarray, harm: np.ndarray, prices
) -> np.ndarray:
    """:meth:`ExpectedHarmPolicy.decide` at every price of a grid at once.

    Costs within :data:`TIE` of each other are ties (the two paths, scalar and
    vectorised, round differently): the first reaction among the least-cost ones wins,
    and a reaction is taken only where its cost is below ``-TIE``. A price of ``inf``
    never reacts.

    Parameters
    ----------
    p_clamping : numpy.ndarray
        ``(N,)``: what the class probabilities use (the tick's, or the evidence).
    p_chain : numpy.ndarray
        ``(N, 3)``.
    harm : numpy.ndarray
        The harm table, ``(4, 4)``.
    prices : sequence of float
        ``(L,)``.

    Returns
    -------
    numpy.ndarray
        ``(N, L)`` int8: the index into
        :data:`~prcontact.control.reactions.CLASS_REACTIONS` of the reaction at each
        price, -1 for none.
    """
    P = class_probabilities(p_clamping, p_chain)
    out = np.full((len(P), len(prices)), -1, np.int8)
    least_cost_choices(
        np.ascontiguousarray(P @ harm),
        np.ascontiguousarray(P * (1.0 - np.diag(harm))),
        np.isfinite(P).all(axis=1),
        np.asarray(prices, dtype=float),
        TIE,
        out,
    )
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
