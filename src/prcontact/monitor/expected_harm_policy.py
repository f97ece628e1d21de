"""The expected-harm policy: the reaction with the least expected cost under the class and
chain probabilities, from a table of how often each reaction harms each class
(:mod:`prcontact.monitor.policy`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from prcontact.control.reactions import CLASS_REACTIONS, Action
from prcontact.errors import ConfigError
from prcontact.monitor.kernels import least_cost_choices
from prcontact.monitor.networks import P_CHAIN
from prcontact.monitor.policy_common import (
    HARM_CLASSES,
    TIE,
    EvidenceSoFar,
    action_of,
    choice_actions,
    clamping_score,
    class_probabilities,
)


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
        ``(4, 4)``: rows :data:`~prcontact.monitor.policy_common.HARM_CLASSES`, columns
        :data:`~prcontact.control.reactions.CLASS_REACTIONS`; each in [0, 1].
    price : float
        How many optimal reactions one harmful reaction costs (>= 0; ``inf`` never
        reacts).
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
        return (Action.NONE, -1) if best < 0 else action_of(best)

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
        return clamping_score(X, self.probability, self.evidence)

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

    Costs within :data:`~prcontact.monitor.policy_common.TIE` of each other are ties
    (the two paths, scalar and vectorised, round differently): the first reaction among
    the least-cost ones wins, and a reaction is taken only where its cost is below
    ``-TIE``. A price of ``inf`` never reacts.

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
