"""The outcome policy: the reaction (zero-g included) with the least expected outcome for
the person, from a model that predicts, per tick, how soon each reaction would release
the contact and whether it would harm (:mod:`prcontact.monitor.policy`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from prcontact.control.reactions import CLASS_REACTIONS, Action
from prcontact.errors import ConfigError
from prcontact.monitor.networks import (
    CLASS_INPUTS,
    OUTCOME_INPUTS,
    P_CHAIN,
    TICK_STATE,
    ExportedModel,
)
from prcontact.monitor.policy_common import (
    HARM_CLASSES,
    OUTCOME_REACTIONS,
    TIE,
    EvidenceSoFar,
    action_of,
    choice_actions,
    clamping_score,
    class_probabilities,
)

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
        ``(N, L)`` int8: the index into
        :data:`~prcontact.monitor.policy_common.OUTCOME_REACTIONS` of the least-cost
        reaction at each price (costs within :data:`~prcontact.monitor.policy_common.TIE`
        of the least are ties, the first wins), -1 where a probability is not finite.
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
    four classes' predictions by the class probabilities of
    :func:`~prcontact.monitor.policy_common.class_probabilities` (from the evidence since
    detection, or the tick's ``p(clamping)``, and the chain probabilities), as
    :class:`~prcontact.monitor.expected_harm_policy.ExpectedHarmPolicy` weighs its table,
    which holds one constant per class. The cost of a reaction is the number of the
    release deadlines (130 ms and 300 ms after detection) it is expected to miss, plus
    ``price`` times its probability of danger (:func:`outcome_costs`); zero-g is by
    definition never dangerous (harm is measured against it). Where zero-g is the least
    costly no reaction is worth its risk yet: the policy waits, for more evidence or, at
    the monitor's deadline, for the fallback (zero-g or the retraction, ``[decision]``);
    with a deadline of 0 it decides at its first classified tick, zero-g included. The
    model prices the wait in through the time since detection.

    Parameters
    ----------
    model : ExportedModel
        The loaded outcome model.
    price : float
        How many missed deadlines one dangerous reaction costs (finite, >= 0).
    probability : str
        Offline: the column of a table holding ``p(clamping)``.
    evidence : bool
        Use :func:`~prcontact.monitor.policy_common.running_evidence` instead of the
        tick's ``p(clamping)``.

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
        return action_of(int(np.argmax(costs <= self.cost_ + TIE)))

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
        return clamping_score(X, self.probability, self.evidence)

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
        ``(N,)``: the index of each row's class in
        :data:`~prcontact.monitor.policy_common.HARM_CLASSES`.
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
        ``(N, 4)``: :func:`~prcontact.monitor.policy_common.class_probabilities`.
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
