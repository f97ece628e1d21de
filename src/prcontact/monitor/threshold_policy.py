"""The threshold policy: class-wise thresholds on ``p(clamping)`` or on the evidence
since detection (the paper's single ``p_th`` is a special case), behind optional gates
(:mod:`prcontact.monitor.policy`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from prcontact.control.reactions import Action
from prcontact.errors import ConfigError
from prcontact.monitor.networks import P_CHAIN
from prcontact.monitor.policy_common import EvidenceSoFar, clamping_score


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
        Decide on :func:`~prcontact.monitor.policy_common.running_evidence` instead of
        the tick alone.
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
        return clamping_score(X, self.probability, self.evidence)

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
