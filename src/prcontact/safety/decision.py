"""Decision-policy objects: from a contact's predictions to a reaction, and the time waited.

Every policy has ``predict_action(X)``: for each row of ``X`` (one classified sample:
the probabilities of :func:`prcontact.learn.evaluate.leave_one_configuration_out`, or of
the 1 kHz monitor) the action ``retraction``, ``structure_opening`` (with its ``chain``,
1-3) or ``fallback`` (zero-g), and ``waited``, the time since detection at which the
decision is taken. :class:`SequentialPolicy` turns a per-sample policy into one decision
per contact: the first reaction before a deadline, or the fallback at the deadline.

The fronts of :mod:`prcontact.safety.policies` are the same policies evaluated over a
grid of parameters at once; :func:`outcome_rates` scores any policy's actions the same
way (tested to agree).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pandas as pd

from prcontact.control.reactions import OPENINGS, RETRACTION
from prcontact.monitor.config import DEADLINE_TOLERANCE

P_CHAIN = ("p_chain_0", "p_chain_1", "p_chain_2")


class Action(StrEnum):
    """What the robot does about a detected contact."""

    RETRACTION = "retraction"
    STRUCTURE_OPENING = "structure_opening"
    FALLBACK = "fallback"


def _actions(
    X: pd.DataFrame, collision: np.ndarray, clamping: np.ndarray, waited: np.ndarray
) -> pd.DataFrame:
    chain = X[list(P_CHAIN)].to_numpy().argmax(axis=1) + 1
    action = np.select(
        [collision & ~clamping, clamping & ~collision],
        [Action.RETRACTION.value, Action.STRUCTURE_OPENING.value],
        default=Action.FALLBACK.value,
    )
    return pd.DataFrame(
        {
            "action": action,
            "chain": np.where(action == Action.STRUCTURE_OPENING.value, chain, 0),
            "waited": waited,
        },
        index=X.index,
    )


def temporal_evidence(X: pd.DataFrame, probability: str = "p_clamping") -> np.ndarray:
    """``p(clamping)`` from all the evidence of the contact so far (causal).

    The running mean of the logits of the event's samples from its detection up to and
    including each sample: what the robot knows at that tick. Independent samples add up
    as log-odds do; the mean keeps the scale of one sample.

    Parameters
    ----------
    X : pandas.DataFrame
        Samples with ``event_id``, ``t_since_detection`` and the probability column.
    probability : str
        The column holding ``p(clamping)``.

    Returns
    -------
    numpy.ndarray
        The accumulated probability, in the order of ``X``.
    """
    p = np.clip(X[probability].to_numpy(dtype=float), 1e-12, 1.0 - 1e-12)
    frame = pd.DataFrame(
        {
            "event": X["event_id"].to_numpy(),
            "t": X["t_since_detection"].to_numpy(),
            "z": np.log(p / (1.0 - p)),
        }
    )
    frame = frame.sort_values(["event", "t"], kind="stable")
    events = frame.groupby("event")
    running = events["z"].cumsum() / (events.cumcount() + 1)
    out = np.empty(len(frame))
    out[frame.index.to_numpy()] = 1.0 / (1.0 + np.exp(-running.to_numpy()))
    return out


@dataclass(frozen=True)
class ThresholdPolicy:
    """A collision below ``t_low``, a clamping above ``t_high`` on ``p(clamping)``, the
    fallback between; optionally on the evidence since detection, and behind gates.

    The paper's single threshold ``p_th`` is ``ThresholdPolicy(1 - p_th, p_th)``.

    Parameters
    ----------
    t_low : float
        Retract where ``p(clamping) < t_low`` (at most 0.5).
    t_high : float
        Open the structure where ``p(clamping) > t_high`` (at least 0.5).
    probability : str
        The column holding ``p(clamping)``.
    evidence : bool
        Decide on :func:`temporal_evidence` of that column instead of the sample alone.
    gates : tuple of (str, float)
        ``(column, level)``: fall back wherever the column exceeds the level (for example
        the ensemble's disagreement or the input's unfamiliarity).
    """

    t_low: float
    t_high: float
    probability: str = "p_clamping"
    evidence: bool = False
    gates: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.t_low <= 0.5 <= self.t_high <= 1.0:
            raise ValueError(
                f"thresholds need 0 <= t_low <= 0.5 <= t_high <= 1, got t_low={self.t_low}, "
                f"t_high={self.t_high}"
            )

    def score(self, X: pd.DataFrame) -> np.ndarray:
        """What the thresholds apply to: ``p(clamping)``, or its evidence since detection.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with the probability column (and ``event_id``, ``t_since_detection``
            for the evidence).

        Returns
        -------
        numpy.ndarray
            One value per sample; above 0.5 the policy's class is clamping.
        """
        if self.evidence:
            return temporal_evidence(X, self.probability)
        return X[self.probability].to_numpy(dtype=float)

    def predict_action(self, X: pd.DataFrame) -> pd.DataFrame:
        """The action for each sample.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with the probability column, ``p_chain_0`` .. ``p_chain_2``,
            ``t_since_detection`` (and ``event_id`` for the evidence), and the gates'
            columns.

        Returns
        -------
        pandas.DataFrame
            ``action``, ``chain`` (1-3 for a structure opening, else 0) and ``waited`` (s),
            indexed like ``X``.
        """
        p = self.score(X)
        open_gate = np.ones(len(X), bool)
        for column, level in self.gates:
            open_gate &= X[column].to_numpy() <= level
        # NaN compares false on both sides: it falls back
        return _actions(
            X,
            (p < self.t_low) & open_gate,
            (p > self.t_high) & open_gate,
            X["t_since_detection"].to_numpy(dtype=float),
        )


@dataclass(frozen=True)
class ConformalPolicy:
    """Class-conditional conformal prediction sets read as decisions: ``{collision}``
    retracts, ``{clamping}`` opens the structure, both or none fall back.

    A class enters the set where its conformal p-value (columns ``conformal_p_collision``
    and ``conformal_p_clamping``, from :func:`prcontact.safety.conformal.conformal_p_values`)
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

    def predict_action(self, X: pd.DataFrame) -> pd.DataFrame:
        """The action for each sample.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with the two p-value columns, ``p_chain_*`` and ``t_since_detection``.

        Returns
        -------
        pandas.DataFrame
            As :meth:`ThresholdPolicy.predict_action`.
        """
        in_collision = X[f"{self.prefix}_p_collision"].to_numpy() >= self.epsilon_collision
        in_clamping = X[f"{self.prefix}_p_clamping"].to_numpy() >= self.epsilon_clamping
        return _actions(X, in_collision, in_clamping, X["t_since_detection"].to_numpy(dtype=float))


@dataclass(frozen=True)
class SequentialPolicy:
    """One decision per contact: the first reaction of ``policy`` within ``deadline`` of
    the detection; the fallback at the deadline if none came (or at the contact's last
    sample, if it ends sooner). A contact without any sample within the deadline falls
    back at the deadline.

    Parameters
    ----------
    policy : ThresholdPolicy or ConformalPolicy
        The per-sample policy (with ``evidence=True``, a sequential test on the evidence).
    deadline : float
        Longest wait after detection (s): see :data:`prcontact.safety.policies.DEADLINE`.
    """

    policy: ThresholdPolicy | ConformalPolicy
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
        per_sample = self.policy.predict_action(X)
        every = per_sample.assign(event_id=X["event_id"].to_numpy(), sample=X.index)
        every = every.sort_values(["event_id", "waited"], kind="stable")
        frame = every[every["waited"].to_numpy() <= self.deadline + DEADLINE_TOLERANCE]
        reacted = frame[frame["action"] != Action.FALLBACK.value]
        first = reacted.groupby("event_id").head(1).set_index("event_id")
        last = frame.groupby("event_id").tail(1).set_index("event_id")
        # events with no sample in time: the fallback at the deadline (on their first row,
        # which only serves to look up the event's truth)
        late = every.groupby("event_id").head(1).set_index("event_id")
        late = late.drop(index=last.index).assign(waited=self.deadline)
        out = pd.concat([last, late]).assign(action=Action.FALLBACK.value, chain=0)
        out.loc[first.index] = first[out.columns]
        return out[["action", "chain", "waited", "sample"]].sort_index()


def outcome_rates(
    actions: pd.DataFrame, predictions: pd.DataFrame, danger: pd.DataFrame
) -> dict[str, float]:
    """Shares of optimal, dangerous, less dangerous reactions and fallbacks.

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
    dict
        ``R_opt``, ``R_danger``, ``R_ldanger`` and ``R_fb`` (over the rows of ``actions``).
    """
    rows = actions["sample"].to_numpy() if "sample" in actions else actions.index.to_numpy()
    truth = predictions.loc[rows]
    action = actions["action"].to_numpy()
    retract = action == Action.RETRACTION.value
    opening = action == Action.STRUCTURE_OPENING.value
    clamping = (truth["contact_type"] == "clamping").to_numpy()
    chain = actions["chain"].to_numpy()
    correct = (retract & ~clamping) | (opening & clamping & (chain == truth["chain"] + 1))
    table = danger.loc[truth["sample"].to_numpy()]
    column = np.where(opening, np.array(OPENINGS)[np.clip(chain - 1, 0, 2)], RETRACTION)
    chosen = table.to_numpy()[np.arange(len(table)), table.columns.get_indexer(column)]
    reacted = retract | opening
    dangerous = reacted & chosen.astype(bool)  # a table may judge correct reactions (harm)
    n = max(len(actions), 1)
    return {
        "R_opt": float((correct & ~dangerous).sum() / n),
        "R_danger": float(dangerous.sum() / n),
        "R_ldanger": float((reacted & ~correct & ~dangerous).sum() / n),
        "R_fb": float((~reacted).sum() / n),
    }
