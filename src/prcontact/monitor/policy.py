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
- :class:`OutcomePolicy`: the reaction (zero-g included) with the least expected outcome
  for the person, from a model that predicts, per tick, how soon each reaction would
  release the contact and whether it would harm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from prcontact.control.reactions import CLASS_REACTIONS, FALLBACK, Action
from prcontact.errors import ConfigError
from prcontact.monitor.kernels import least_cost_choices
from prcontact.monitor.networks import (
    CLASS_INPUTS,
    OUTCOME_INPUTS,
    P_CHAIN,
    TICK_STATE,
    ExportedModel,
)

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

    def update(
        self, p_clamping: float, p_chain: np.ndarray, state: np.ndarray | None = None
    ) -> tuple[Action, int]:
        """One classified tick: the reaction now (or ``NONE``) and its chain.

        Parameters
        ----------
        p_clamping : float
            This tick's ``p(clamping)``.
        p_chain : numpy.ndarray
            This tick's chain probabilities, ``(3,)``.
        state : numpy.ndarray, optional
            The tick's :data:`~prcontact.monitor.networks.TICK_STATE` (time since
            detection, ``F_ext_hat``, pose), for a policy that uses it.

        Returns
        -------
        tuple of (Action, int)
            ``RETRACTION``, ``STRUCTURE_OPENING``, ``ZERO_G`` or ``NONE`` (not sure yet),
            and the chain to open (0-based; -1 otherwise).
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
            raise ConfigError(
                f"thresholds need 0 <= t_low <= 0.5 <= t_high <= 1, got t_low={self.t_low}, "
                f"t_high={self.t_high}"
            )

    # --- streaming, tick by tick (the monitor) ---------------------------------------------

    def reset(self) -> None:
        """Forget the contact: the next :meth:`update` is the first tick of a new one."""
        self._so_far.reset()
        self.score_ = math.nan

    def update(
        self, p_clamping: float, p_chain: np.ndarray, state: np.ndarray | None = None
    ) -> tuple[Action, int]:
        """One classified tick (``state`` is not used).

        Parameters
        ----------
        p_clamping : float
            This tick's ``p(clamping)``.
        p_chain : numpy.ndarray
            This tick's chain probabilities, ``(3,)``.
        state : numpy.ndarray, optional
            Not used.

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
            raise ConfigError(
                f"the harm table needs {shape[0]} rows ({', '.join(HARM_CLASSES)}) of "
                f"{shape[1]} reactions ({', '.join(CLASS_REACTIONS)}), got shape {harm.shape}"
            )
        if not np.all((harm >= 0.0) & (harm <= 1.0)):
            raise ConfigError("the harm table holds probabilities: every entry in [0, 1]")
        if not self.price >= 0.0:  # NaN too
            raise ConfigError(f"price = {self.price} must be >= 0 (inf never reacts)")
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

    def update(
        self, p_clamping: float, p_chain: np.ndarray, state: np.ndarray | None = None
    ) -> tuple[Action, int]:
        """One classified tick: the reaction of least cost, if it costs less than none
        (``state`` is not used).

        Parameters
        ----------
        p_clamping : float
            This tick's ``p(clamping)``.
        p_chain : numpy.ndarray
            This tick's chain probabilities, ``(3,)``.
        state : numpy.ndarray, optional
            Not used.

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
        # CLASS_REACTIONS is the start of OUTCOME_REACTIONS: the same indices
        return (Action.NONE, -1) if best < 0 else _action_of(best)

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
        return choice_actions(best)  # indices into CLASS_REACTIONS, OUTCOME_REACTIONS' start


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


# the reactions an outcome policy chooses among: the class reactions and zero-g
OUTCOME_REACTIONS = (*CLASS_REACTIONS, FALLBACK)
# the outcome model's targets, per reaction started at the tick: the contact still not
# released 130 ms (the real robot's figure) and 300 ms after the detection, and, for the
# class reactions, danger by any admitting definition: the paper's (a wrong class's reaction that
# closes or presses) or harm (it pressed harder than zero-g would have, or over the body
# region's ISO/TS 15066 limit); zero-g is what harm is measured against and the paper
# does not judge it, so it is never dangerous
LATE = ("late_130ms", "late_300ms")
OUTCOME_TARGETS = (
    *(f"{late}_{r}" for late in LATE for r in OUTCOME_REACTIONS),
    *(f"danger_{r}" for r in CLASS_REACTIONS),
)


def outcome_costs(predicted: np.ndarray, price: float) -> np.ndarray:
    """The expected outcome of each reaction: the deadlines of :data:`LATE` it is expected
    to miss, plus ``price`` times its probability of danger.

    Parameters
    ----------
    predicted : numpy.ndarray
        ``(N, len(OUTCOME_TARGETS))``: the outcome model's probabilities.
    price : float
        How many missed deadlines one dangerous reaction costs.

    Returns
    -------
    numpy.ndarray
        ``(N, len(OUTCOME_REACTIONS))``.
    """
    n = len(OUTCOME_REACTIONS)
    late = predicted[:, :n] + predicted[:, n : 2 * n]
    danger = np.column_stack([predicted[:, 2 * n :], np.zeros(len(predicted))])
    return late + price * danger


def outcome_choices(predicted: np.ndarray, prices) -> np.ndarray:
    """:meth:`OutcomePolicy.decide` at every price of a grid at once.

    Parameters
    ----------
    predicted : numpy.ndarray
        ``(N, len(OUTCOME_TARGETS))``: the outcome model's probabilities.
    prices : sequence of float
        ``(L,)``.

    Returns
    -------
    numpy.ndarray
        ``(N, L)`` int8: the index into :data:`OUTCOME_REACTIONS` of the least-cost
        reaction at each price (costs within :data:`TIE` of the least are ties, the first
        wins), -1 where a probability is not finite.
    """
    predicted = np.asarray(predicted, dtype=float)
    out = np.full((len(predicted), len(prices)), -1, np.int8)
    finite = np.isfinite(predicted).all(axis=1)
    for k, price in enumerate(prices):
        costs = outcome_costs(predicted[finite], float(price))
        least = costs.min(axis=1, keepdims=True)
        out[finite, k] = np.argmax(costs <= least + TIE, axis=1)
    return out


@dataclass(eq=False)
class OutcomePolicy:
    """The reaction with the least expected outcome for the person, zero-g included, from
    a model of what each reaction started at this tick would do to each class of contact.

    The outcome model (a model file of kind ``outcome``, learned by
    :func:`prcontact.learn.outcome_model.fit_outcome_model` from the counterfactual
    branches of training contacts) predicts, for a contact of a given class (a collision,
    a clamping of chain k) and the tick's
    :data:`~prcontact.monitor.networks.TICK_STATE` (time since detection, ``F_ext_hat``,
    pose), the probability of each of :data:`OUTCOME_TARGETS`. The policy weighs the
    four classes' predictions by the class probabilities of :func:`class_probabilities`
    (from the evidence since detection, or the tick's ``p(clamping)``, and the chain
    probabilities), as :class:`ExpectedHarmPolicy` weighs its table, which holds one
    constant per class. The cost of a reaction is the number of the release deadlines
    (130 ms and 300 ms after detection) it is expected to miss, plus ``price`` times its
    probability of danger (:func:`outcome_costs`); zero-g is by definition never
    dangerous (harm is measured against it). Where zero-g is the least costly no reaction
    is worth its risk yet: the policy waits, for more evidence or, at the monitor's
    deadline, for the fallback (zero-g or the retraction, ``[decision]``); with a
    deadline of 0 it decides at its first classified tick, zero-g included. The model
    prices the wait in through the time since detection.

    Parameters
    ----------
    model : ExportedModel
        The loaded outcome model.
    price : float
        How many missed deadlines one dangerous reaction costs (finite, >= 0).
    probability : str
        Offline: the column of a table holding ``p(clamping)``.
    evidence : bool
        Use :func:`running_evidence` instead of the tick's ``p(clamping)``.

    Attributes
    ----------
    score_ : float
        After :meth:`update`: the ``p(clamping)`` the class probabilities used.
    cost_ : float
        After :meth:`update`: the least expected cost (NaN where an input was not
        finite).
    """

    model: ExportedModel
    price: float
    probability: str = "p_clamping"
    evidence: bool = True
    score_: float = field(default=math.nan, init=False, compare=False, repr=False)
    cost_: float = field(default=math.nan, init=False, compare=False, repr=False)
    _so_far: EvidenceSoFar = field(
        default_factory=EvidenceSoFar, init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        if self.model.kind != "outcome":
            raise ConfigError(
                f"the outcome policy needs an outcome model, got {self.model.kind!r}"
            )
        if tuple(self.model.classes) != OUTCOME_TARGETS:
            raise ConfigError(
                f"the outcome model predicts {list(self.model.classes)}; this prcontact "
                f"needs {list(OUTCOME_TARGETS)}: learn it again with prcontact compare"
            )
        if not (math.isfinite(self.price) and self.price >= 0.0):
            raise ConfigError(f"price = {self.price} must be finite and >= 0")
        # where each of the model's inputs sits in a row of OUTCOME_INPUTS
        self._index = np.array([OUTCOME_INPUTS.index(f) for f in self.model.features])
        self._identity = tuple(self.model.features) == OUTCOME_INPUTS
        # the tick's four rows, one per class: its one-hot column and the tick's state
        self._x = np.zeros((len(HARM_CLASSES), len(OUTCOME_INPUTS)))
        self._x[:, : len(CLASS_INPUTS)] = np.eye(len(HARM_CLASSES))

    def reset(self) -> None:
        """Forget the contact: the next :meth:`update` is the first tick of a new one."""
        self._so_far.reset()
        self.score_ = self.cost_ = math.nan

    def update(
        self, p_clamping: float, p_chain: np.ndarray, state: np.ndarray | None = None
    ) -> tuple[Action, int]:
        """One classified tick: the reaction of least expected cost.

        Parameters
        ----------
        p_clamping : float
            This tick's ``p(clamping)``.
        p_chain : numpy.ndarray
            This tick's chain probabilities, ``(3,)``.
        state : numpy.ndarray
            The tick's :data:`~prcontact.monitor.networks.TICK_STATE`; without it (or with
            a value that is not finite) no reaction, so the monitor falls back at its
            deadline.

        Returns
        -------
        tuple of (Action, int)
            ``RETRACTION`` or ``STRUCTURE_OPENING`` (with its 0-based chain); ``NONE``
            where zero-g is the least costly (wait) or an input is not finite.
        """
        p = self._so_far.add(p_clamping) if self.evidence else float(p_clamping)
        self.score_, self.cost_ = p, math.nan
        if state is None:
            return Action.NONE, -1
        c1, c2, c3 = p_chain.tolist()
        x = self._x
        x[:, len(CLASS_INPUTS) :] = state
        # a sum is finite where each term is (numpy's small-array calls cost microseconds)
        if not (math.isfinite(p + c1 + c2 + c3) and math.isfinite(float(x.sum()))):
            return Action.NONE, -1
        P = np.array([1.0 - p, p * c1, p * c2, p * c3])  # class_probabilities of the tick
        inputs = x if self._identity else x[:, self._index]
        mixed = P @ self.model.predict_proba_features(inputs)
        n = len(OUTCOME_REACTIONS)
        costs = mixed[:n] + mixed[n : 2 * n]  # outcome_costs of the tick
        costs[: n - 1] += self.price * mixed[2 * n :]
        self.cost_ = float(costs.min())
        return _action_of(int(np.argmax(costs <= self.cost_ + TIE)))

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

    def predict_outcomes(self, X: Mapping) -> np.ndarray:
        """The outcome probabilities of every sample of a table, the classes' weighed by
        their probabilities.

        Parameters
        ----------
        X : mapping of str to array_like
            A table with the probability column, ``p_chain_0`` .. ``p_chain_2`` and the
            columns of :data:`~prcontact.monitor.networks.TICK_STATE` (and ``event_id``
            for the evidence).

        Returns
        -------
        numpy.ndarray
            ``(N, len(OUTCOME_TARGETS))``.
        """
        p_chain = np.column_stack([np.asarray(X[c], dtype=float) for c in P_CHAIN])
        return expected_outcomes(
            class_probabilities(self.score(X), p_chain),
            lambda inputs: self.model.predict_proba_features(inputs[:, self._index]),
            tick_states(X),
        )

    def decide(self, X: Mapping) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` for every sample of a table.

        Parameters
        ----------
        X : mapping of str to array_like
            As for :meth:`predict_outcomes`.

        Returns
        -------
        tuple of numpy.ndarray
            The :class:`~prcontact.control.reactions.Action` value and the chain (0-based,
            -1 unless an opening) of each sample.
        """
        best = outcome_choices(self.predict_outcomes(X), [self.price])[:, 0]
        return choice_actions(best)


def tick_states(X: Mapping) -> np.ndarray:
    """The :data:`~prcontact.monitor.networks.TICK_STATE` of every sample of a table.

    Parameters
    ----------
    X : mapping of str to array_like
        A table with those columns.

    Returns
    -------
    numpy.ndarray
        ``(N, len(TICK_STATE))``.
    """
    return np.column_stack([np.asarray(X[c], dtype=float) for c in TICK_STATE])


def class_inputs(classes: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Rows of :data:`~prcontact.monitor.networks.OUTCOME_INPUTS`: a class and a state.

    Parameters
    ----------
    classes : numpy.ndarray
        ``(N,)``: the index of each row's class in :data:`HARM_CLASSES`.
    states : numpy.ndarray
        ``(N, len(TICK_STATE))``.

    Returns
    -------
    numpy.ndarray
        ``(N, len(OUTCOME_INPUTS))``.
    """
    return np.hstack([np.eye(len(HARM_CLASSES))[np.asarray(classes)], states])


def expected_outcomes(P: np.ndarray, predict, states: np.ndarray) -> np.ndarray:
    """The outcome probabilities of each sample, each class's weighed by its probability.

    Parameters
    ----------
    P : numpy.ndarray
        ``(N, 4)``: :func:`class_probabilities`.
    predict : callable
        ``predict(inputs) -> (M, len(OUTCOME_TARGETS))`` on rows of
        :data:`~prcontact.monitor.networks.OUTCOME_INPUTS`.
    states : numpy.ndarray
        ``(N, len(TICK_STATE))``.

    Returns
    -------
    numpy.ndarray
        ``(N, len(OUTCOME_TARGETS))``: ``sum_c P[:, c] predict(c, state)``.
    """
    n = len(states)
    mixed = np.zeros((n, len(OUTCOME_TARGETS)))
    for c in range(len(HARM_CLASSES)):
        mixed += P[:, c : c + 1] * predict(class_inputs(np.full(n, c), states))
    return mixed


def choice_actions(best: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices into :data:`OUTCOME_REACTIONS` (-1: none) as actions and 0-based chains.

    Parameters
    ----------
    best : numpy.ndarray
        ``(N,)`` from :func:`outcome_choices`.

    Returns
    -------
    tuple of numpy.ndarray
        As :meth:`OutcomePolicy.decide`.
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


def _action_of(best: int) -> tuple[Action, int]:
    """One index into :data:`OUTCOME_REACTIONS` as an action and its chain (zero-g: none
    yet, as :func:`choice_actions`)."""
    if best == 0:
        return Action.RETRACTION, -1
    if best == len(OUTCOME_REACTIONS) - 1:
        return Action.NONE, -1
    return Action.STRUCTURE_OPENING, best - 1
