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

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from prcontact.control.reactions import Action
from prcontact.monitor.expected_harm_policy import ExpectedHarmPolicy as ExpectedHarmPolicy
from prcontact.monitor.expected_harm_policy import least_cost_reactions
from prcontact.monitor.networks import P_CHAIN
from prcontact.monitor.outcome_policy import (
    LATE,
    OUTCOME_TARGETS,
    class_inputs,
    expected_outcomes,
    outcome_choices,
    outcome_costs,
    tick_states,
)
from prcontact.monitor.outcome_policy import OutcomePolicy as OutcomePolicy
from prcontact.monitor.policy_common import (
    HARM_CLASSES,
    OUTCOME_REACTIONS,
    TIE,
    EvidenceSoFar,
    choice_actions,
    class_probabilities,
    running_evidence,
)
from prcontact.monitor.threshold_policy import ThresholdPolicy as ThresholdPolicy

# the policies are documented where they are defined; the module keeps their names
__all__ = [
    "HARM_CLASSES",
    "LATE",
    "OUTCOME_REACTIONS",
    "OUTCOME_TARGETS",
    "P_CHAIN",
    "TIE",
    "EvidenceSoFar",
    "Policy",
    "choice_actions",
    "class_inputs",
    "class_probabilities",
    "expected_outcomes",
    "least_cost_reactions",
    "outcome_choices",
    "outcome_costs",
    "running_evidence",
    "tick_states",
]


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
