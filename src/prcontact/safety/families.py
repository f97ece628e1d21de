"""The decision-policy families: every one by name, its probability source, its rule,
whether it decides on the evidence since detection, and its gate.

A family only chooses which samples react (:mod:`prcontact.safety.fronts`); each value of
its parameters is an operating point. Their names are the ``method`` column of every
table ``prcontact compare`` writes.

- ``baseline``: the paper's single threshold, react if ``max(p, 1 - p) > p_th``;
- ``temperature``: the same on temperature-scaled probabilities (same front);
- ``class_wise``: a low and a high threshold on ``p(clamping)``: a collision below
  ``t_low``, a clamping above ``t_high``, the fallback between;
- ``temporal`` and ``temporal_class_wise``: the same two rules on the evidence of the
  event so far (:func:`~prcontact.monitor.policy.running_evidence`) instead of the
  current sample alone;
- ``ensemble``, ``ensemble_class_wise``: on the mean probability of a deep ensemble;
  ``ensemble_temporal_class_wise``: class-wise thresholds on the ensemble's evidence
  since detection;
- ``time_course``, ``time_course_ensemble`` and their ``_class_wise`` and
  ``_temporal_class_wise`` variants: the same on the network that also sees the rates
  of ``F_ext_hat`` and of the clamping angles and the pose features
  (``CONTACT_INPUTS["time_course"]`` of :mod:`prcontact.monitor.networks`);
- ``ensemble_disagreement``: a single threshold on the ensemble, and the fallback also
  where the members' standard deviation exceeds ``gate_level``;
- ``familiarity_gate``: a single threshold, and the fallback for inputs unlike the
  training data: ``unfamiliarity`` (the share of training samples with a higher
  density under a Gaussian mixture of the standardised features) above ``gate_level``;
- ``conformal``, ``time_course_ensemble_conformal`` (where the p-values of
  :mod:`prcontact.safety.certify` are present): class-conditional conformal sets over a
  grid of miscoverage levels;
- ``expected_harm`` and ``temporal_expected_harm``, and the same on the time-course
  ensemble (``time_course_ensemble_``):
  :class:`~prcontact.monitor.policy.ExpectedHarmPolicy`, the reaction of least expected
  cost under the class and chain probabilities (the tick's, or the evidence since
  detection), over a grid of prices.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from prcontact.data.predictions import SOURCES, conformal_columns
from prcontact.errors import UnknownFamilyError
from prcontact.monitor.policy import ExpectedHarmPolicy, ThresholdPolicy

# where p(clamping) comes from: a name of prcontact.data.predictions.SOURCES
Source = Literal["paper", "temperature", "ensemble", "time_course", "time_course_ensemble"]
# what decides from it: one p_th, a low and a high threshold, the least expected harm, a
# conformal set
Rule = Literal["threshold", "class_wise", "expected_harm", "conformal"]
# what else makes it fall back: the ensemble members' disagreement, an unfamiliar input
Gate = Literal["disagreement", "unfamiliarity"]
# the prediction column each gate reads
GATE_COLUMNS = {"disagreement": SOURCES["ensemble"].spread, "unfamiliarity": "unfamiliarity"}


@dataclass(frozen=True)
class Family:
    """One decision-policy family.

    Parameters
    ----------
    name : str
        Its name in the tables (``method``).
    source : str
        The network whose ``p(clamping)`` it decides on (:data:`Source`).
    rule : str
        How it decides (:data:`Rule`).
    evidence : bool
        On the evidence since detection instead of the tick alone.
    gate : str or None
        What else makes it fall back (:data:`Gate`).
    """

    name: str
    source: Source
    rule: Rule
    evidence: bool = False
    gate: Gate | None = None

    @property
    def probability(self) -> str:
        """The ``p(clamping)`` column of its source (what a conformal family calibrates)."""
        return SOURCES[self.source].column

    @property
    def column(self) -> str:
        """The column its rule reads: the probability, or its evidence since detection."""
        return f"{self.probability}_temporal" if self.evidence else self.probability

    @property
    def columns(self) -> tuple[str, ...]:
        """The prediction columns it needs (without them it is not scored)."""
        if self.rule == "conformal":
            return conformal_columns(self.name)
        if self.gate is None:
            return (self.probability,)
        return (self.probability, GATE_COLUMNS[self.gate])

    @property
    def has_policy(self) -> bool:
        """Whether the robot side's policy objects run it: a gate, a conformal set and
        temperature scaling are scored offline only."""
        return self.gate is None and self.rule != "conformal" and self.source != "temperature"

    def available(self, predictions: pd.DataFrame) -> bool:
        """Whether a table holds the columns it needs.

        Parameters
        ----------
        predictions : pandas.DataFrame
            Held-out predictions.

        Returns
        -------
        bool
            True where every column of :attr:`columns` is there.
        """
        return all(c in predictions for c in self.columns)

    def policy(self, harm: np.ndarray | None = None) -> ThresholdPolicy | ExpectedHarmPolicy:
        """Its policy object, at neutral parameters.

        Parameters
        ----------
        harm : numpy.ndarray, optional
            The harm table of an expected-harm family (required there).

        Returns
        -------
        ThresholdPolicy or ExpectedHarmPolicy
            A threshold family's with ``t_low = t_high = 0.5``, an expected-harm family's
            with ``price = inf`` (never reacting); ``dataclasses.replace`` sets them.

        Raises
        ------
        ValueError
            For a family without a policy object (:attr:`has_policy`), or an expected-harm
            family without ``harm``.
        """
        if not self.has_policy:
            raise ValueError(f"{self.name!r} has no policy object: it is scored offline only")
        if self.rule == "expected_harm":
            if harm is None:
                raise ValueError(f"{self.name!r} needs its harm table")
            return ExpectedHarmPolicy(harm, np.inf, self.probability, self.evidence)
        return ThresholdPolicy(0.5, 0.5, self.probability, self.evidence)


def _on_source(source: Source) -> tuple[Family, ...]:
    """A source's single, class-wise and class-wise-on-the-evidence families, named by
    it."""
    return (
        Family(source, source, "threshold"),
        Family(f"{source}_class_wise", source, "class_wise"),
        Family(f"{source}_temporal_class_wise", source, "class_wise", evidence=True),
    )


# every family, in the order of the fronts' tables
FAMILIES: tuple[Family, ...] = (
    Family("baseline", "paper", "threshold"),
    Family("temperature", "temperature", "threshold"),
    Family("class_wise", "paper", "class_wise"),
    Family("temporal", "paper", "threshold", evidence=True),
    Family("temporal_class_wise", "paper", "class_wise", evidence=True),
    *_on_source("ensemble"),
    *_on_source("time_course"),
    *_on_source("time_course_ensemble"),
    Family("ensemble_disagreement", "ensemble", "threshold", gate="disagreement"),
    Family("familiarity_gate", "paper", "threshold", gate="unfamiliarity"),
    Family("conformal", "paper", "conformal"),
    Family("time_course_ensemble_conformal", "time_course_ensemble", "conformal"),
    Family("expected_harm", "paper", "expected_harm"),
    Family("temporal_expected_harm", "paper", "expected_harm", evidence=True),
    Family("time_course_ensemble_expected_harm", "time_course_ensemble", "expected_harm"),
    Family(
        "time_course_ensemble_temporal_expected_harm",
        "time_course_ensemble",
        "expected_harm",
        evidence=True,
    ),
)
_BY_NAME = {f.name: f for f in FAMILIES}


def family(name: str) -> Family:
    """The family of a name.

    Parameters
    ----------
    name : str
        A ``method`` of the tables.

    Returns
    -------
    Family

    Raises
    ------
    UnknownFamilyError
        For a name that is no family's (the message lists them).
    """
    found = _BY_NAME.get(name)
    if found is None:
        raise UnknownFamilyError(
            f"unknown policy family {name!r}; the families: {', '.join(_BY_NAME)}"
        )
    return found


def counterpart(of: Family, rule: Rule) -> Family:
    """The family with another rule on the same probabilities (source, evidence, gate).

    Parameters
    ----------
    of : Family
        A family.
    rule : str
        The other rule.

    Returns
    -------
    Family

    Raises
    ------
    UnknownFamilyError
        Where the registry has none.
    """
    for f in FAMILIES:
        if (f.source, f.rule, f.evidence, f.gate) == (of.source, rule, of.evidence, of.gate):
            return f
    raise UnknownFamilyError(f"no {rule} family on the probabilities of {of.name!r}")
