"""How soon contacts are detected: the sustained crossing of the threshold by the true
wrench on hand-worked traces, the delays and misses per event, and their summary."""

import numpy as np
import pandas as pd
import pytest

from prcontact.data.detection import (
    F_EXT_TRUE,
    detection_summary,
    detection_table,
    sustained_crossing,
)

EPS = (10.0, 10.0, 1.0)
T = np.arange(40) * 1e-3


def trace(*spans, axis=0, value=12.0):
    """A wrench that is ``value`` on one axis during each (first, last) sample span."""
    wrench = np.zeros((len(T), 3))
    for first, last in spans:
        wrench[first : last + 1, axis] = value
    return wrench


def test_the_crossing_must_be_sustained():
    # an impact spike of 3 ms, then 6 ms above from 20 ms on
    assert sustained_crossing(T, trace((5, 7), (20, 25)), EPS) == pytest.approx(0.020)
    # exactly 5 ms above (six samples) is sustained, 4 ms is not
    assert sustained_crossing(T, trace((10, 15)), EPS) == pytest.approx(0.010)
    assert np.isnan(sustained_crossing(T, trace((10, 14)), EPS))
    # every axis has its own threshold, either sign; at the threshold is not above it
    assert sustained_crossing(T, trace((3, 30), axis=2, value=-1.5), EPS) == pytest.approx(0.003)
    assert np.isnan(sustained_crossing(T, trace((0, 39), value=10.0), EPS))
    assert np.isnan(sustained_crossing(T, np.zeros((len(T), 3)), EPS))


def contacts():
    """Three events: detected 30 ms after a sustained crossing, crossed but never detected,
    and one that never touched."""
    wrenches = {1: trace((10, 39)), 2: trace((5, 39), axis=1, value=-20.0), 3: np.zeros((40, 3))}
    samples = pd.concat(
        [
            pd.DataFrame(w, columns=list(F_EXT_TRUE)).assign(event_id=k, t=T + k)
            for k, w in wrenches.items()
        ],
        ignore_index=True,
    )
    events = pd.DataFrame(
        {
            "event_id": [1, 2, 3],
            "contact_type": ["collision", "clamping", "collision"],
            "case": ["a", "b", "a"],
            "body_part": ["hand", "hand", "upper_arm"],
            "speed": [0.1, 0.35, 0.2],
            "t_first_contact": [1.008, 2.004, np.nan],
            "t_detection": [1.040, np.nan, np.nan],
            "detected": [True, False, False],
        }
    )
    return events, samples


def test_each_contact_is_timed_from_its_crossing_and_its_first_touch():
    table = detection_table(*contacts(), EPS)
    assert table.loc[1, "t_crossing"] == pytest.approx(1.010)
    assert table.loc[1, "from_crossing"] == pytest.approx(0.030)
    assert table.loc[1, "from_contact"] == pytest.approx(0.032)
    assert not table.loc[1, "missed"]
    assert table.loc[2, "missed"] and np.isnan(table.loc[2, "from_crossing"])
    assert not table.loc[3, "touched"] and not table.loc[3, "missed"]
    assert np.isnan(table.loc[3, "t_crossing"])


def test_the_summary_counts_per_group_and_over_all():
    table = detection_table(*contacts(), EPS)
    by_type = detection_summary(table, "contact_type").set_index("contact_type")
    assert by_type.loc["all", "contacts"] == 3 and by_type.loc["all", "touched"] == 2
    assert by_type.loc["all", "crossed"] == 2 and by_type.loc["all", "missed"] == 1
    assert by_type.loc["collision", "from_crossing_p50"] == pytest.approx(0.030)
    assert np.isnan(by_type.loc["clamping", "from_crossing_p50"])  # none detected
    by_speed = detection_summary(table, "speed").set_index("speed")
    assert list(by_speed.index) == ["(0.0, 0.15]", "(0.15, 0.3]", "(0.3, 0.45]", "all"]
    assert by_speed.loc["(0.3, 0.45]", "missed"] == 1
