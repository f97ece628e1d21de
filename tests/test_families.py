"""The registry of decision-policy families: names, policy objects, the fronts' order."""

from __future__ import annotations

import numpy as np
import pytest

from prcontact.errors import ConfigError, UnknownFamilyError
from prcontact.monitor.policy import ExpectedHarmPolicy, ThresholdPolicy
from prcontact.safety.families import FAMILIES, counterpart, family
from prcontact.safety.fronts import policy_points
from test_policies import synthetic

# the policy each family's name gave before the registry: (probability column, evidence)
THRESHOLD_POLICIES = {
    "baseline": ("p_clamping", False),
    "class_wise": ("p_clamping", False),
    "temporal": ("p_clamping", True),
    "temporal_class_wise": ("p_clamping", True),
    "ensemble": ("p_clamping_ensemble", False),
    "ensemble_class_wise": ("p_clamping_ensemble", False),
    "ensemble_temporal_class_wise": ("p_clamping_ensemble", True),
    "time_course": ("p_clamping_time_course", False),
    "time_course_class_wise": ("p_clamping_time_course", False),
    "time_course_temporal_class_wise": ("p_clamping_time_course", True),
    "time_course_ensemble": ("p_clamping_time_course_ensemble", False),
    "time_course_ensemble_class_wise": ("p_clamping_time_course_ensemble", False),
    "time_course_ensemble_temporal_class_wise": ("p_clamping_time_course_ensemble", True),
}
EXPECTED_HARM_POLICIES = {
    "expected_harm": ("p_clamping", False),
    "temporal_expected_harm": ("p_clamping", True),
    "time_course_ensemble_expected_harm": ("p_clamping_time_course_ensemble", False),
    "time_course_ensemble_temporal_expected_harm": ("p_clamping_time_course_ensemble", True),
}
# scored offline only: no policy object
OFFLINE = {
    "temperature",
    "ensemble_disagreement",
    "familiarity_gate",
    "conformal",
    "time_course_ensemble_conformal",
}


def test_every_family_name_round_trips_and_is_listed_once():
    names = [f.name for f in FAMILIES]
    assert len(names) == len(set(names))
    assert set(names) == set(THRESHOLD_POLICIES) | set(EXPECTED_HARM_POLICIES) | OFFLINE
    for f in FAMILIES:
        assert family(f.name) is f


def test_an_unknown_family_is_named_with_the_known_ones():
    with pytest.raises(UnknownFamilyError, match="unknown policy family 'class_wize'") as err:
        family("class_wize")
    assert isinstance(err.value, ConfigError)
    assert all(f.name in str(err.value) for f in FAMILIES)


def test_each_family_builds_the_policy_its_name_gave():
    harm = np.linspace(0.0, 0.3, 16).reshape(4, 4)
    for name, (column, evidence) in THRESHOLD_POLICIES.items():
        assert family(name).policy() == ThresholdPolicy(0.5, 0.5, column, evidence), name
    for name, (column, evidence) in EXPECTED_HARM_POLICIES.items():
        policy = family(name).policy(harm)
        assert isinstance(policy, ExpectedHarmPolicy), name
        np.testing.assert_array_equal(policy.harm, harm)
        assert policy.price == np.inf
        assert (policy.probability, policy.evidence) == (column, evidence), name
    with pytest.raises(ValueError, match="needs its harm table"):
        family("expected_harm").policy()
    for name in OFFLINE:
        assert not family(name).has_policy
        with pytest.raises(ValueError, match="scored offline only"):
            family(name).policy()


def test_the_fronts_list_the_families_in_the_registry_order():
    predictions, danger = synthetic(n=600, seed=4)
    rng = np.random.default_rng(4)
    for source in ("ensemble", "time_course", "time_course_ensemble"):
        predictions[f"p_clamping_{source}"] = np.clip(
            predictions["p_clamping"] + rng.normal(0.0, 0.05, len(predictions)), 0.0, 1.0
        )
    predictions["ensemble_std"] = rng.uniform(0.0, 0.2, len(predictions))
    predictions["unfamiliarity"] = rng.uniform(size=len(predictions))
    for prefix in ("conformal", "time_course_ensemble_conformal"):
        for side in ("collision", "clamping"):
            predictions[f"{prefix}_p_{side}"] = rng.uniform(size=len(predictions))
    points = policy_points(predictions, danger, thresholds=np.array([0.6, 0.9]))
    assert list(points["method"].unique()) == [f.name for f in FAMILIES]
    # a family without its columns is left out, the others keep their order
    without = policy_points(
        predictions.drop(columns="ensemble_std"), danger, thresholds=np.array([0.6, 0.9])
    )
    assert list(without["method"].unique()) == [
        f.name for f in FAMILIES if f.name != "ensemble_disagreement"
    ]


def test_the_expected_harm_families_pair_with_class_wise_thresholds():
    pairs = [
        (counterpart(f, "class_wise").name, f.name) for f in FAMILIES if f.rule == "expected_harm"
    ]
    assert pairs == [
        ("class_wise", "expected_harm"),
        ("temporal_class_wise", "temporal_expected_harm"),
        ("time_course_ensemble_class_wise", "time_course_ensemble_expected_harm"),
        (
            "time_course_ensemble_temporal_class_wise",
            "time_course_ensemble_temporal_expected_harm",
        ),
    ]
    with pytest.raises(UnknownFamilyError, match="no class_wise family"):
        counterpart(family("ensemble_disagreement"), "class_wise")
