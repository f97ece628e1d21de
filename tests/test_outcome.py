"""The person's outcome of a contact, on hand-worked force traces (1 kHz, release 5 N)."""

import math

import numpy as np
import pytest

from prcontact.data.outcome import contact_outcome, release_shares, release_tick

DT = 1e-3
RELEASE = 5.0
LIMIT = 140.0  # N, hand, quasi-static


def trace(*pieces: tuple[float, int]) -> tuple[np.ndarray, np.ndarray]:
    """A force trace of (force, ticks) pieces from t = 0."""
    force = np.concatenate([np.full(n, f, dtype=float) for f, n in pieces])
    return np.arange(len(force)) * DT, force


def outcome(t, f, first=0.0, detection=0.010, decision=0.030):
    return contact_outcome(t, f, first, detection, decision, LIMIT, RELEASE)


def test_a_contact_that_ends_is_released_where_the_force_stays_below():
    # 10 ms rising contact, 10 ms before detection at 20 N, pressed at 50 N until 60 ms,
    # then below the release level for the rest
    t, f = trace((20.0, 10), (50.0, 50), (1.0, 100))
    o = outcome(t, f)
    assert o.t_detect == pytest.approx(0.010)
    assert o.t_wait == pytest.approx(0.020)
    assert o.t_free == pytest.approx(0.050)  # detection at 10 ms, release at 60 ms
    assert o.t_total == pytest.approx(0.060)
    assert o.peak_after_detection == 50.0
    assert o.peak_iso_ratio == pytest.approx(50.0 / LIMIT)
    assert o.impulse == pytest.approx(50.0 * 0.050)  # detection to release
    assert not o.recontact


def test_a_rebound_within_the_hold_is_the_same_contact():
    # below for 10 ms (less than the 20 ms hold), back at 30 N, then free from 100 ms
    t, f = trace((40.0, 50), (2.0, 10), (30.0, 40), (0.0, 100))
    o = outcome(t, f)
    assert o.t_free == pytest.approx(0.090)
    assert not o.recontact


def test_a_second_contact_after_the_release_is_flagged():
    # freed at 50 ms for 30 ms (more than the hold), then pressed again
    t, f = trace((40.0, 50), (0.0, 30), (60.0, 40), (0.0, 50))
    o = outcome(t, f)
    assert o.t_free == pytest.approx(0.040)
    assert o.recontact
    assert o.peak_after_detection == 60.0  # the second contact presses the person too


def test_a_contact_never_released_has_no_release_time():
    t, f = trace((40.0, 30), (80.0, 200))
    o = outcome(t, f)
    assert math.isnan(o.t_free) and math.isnan(o.t_total)
    assert o.impulse == pytest.approx(40.0 * 0.020 + 80.0 * 0.200)  # to the end


def test_a_short_run_below_at_the_end_counts_only_to_the_end_of_the_trace():
    t, f = trace((40.0, 100), (1.0, 5))
    assert outcome(t, f).t_free == pytest.approx(0.090)
    assert release_tick(np.array([9.0, 9.0]), RELEASE, 20) == -1


def test_a_contact_already_below_at_detection_is_released_at_detection():
    # the impact spike is over before the observer sees it
    t, f = trace((60.0, 5), (0.0, 100))
    o = contact_outcome(t, f, 0.0, 0.030, 0.040, LIMIT, RELEASE)
    assert o.t_free == 0.0 and o.t_total == pytest.approx(0.030)
    assert o.peak_after_detection == 0.0


def test_an_undetected_contact_is_scored_from_its_first_touch():
    t, f = trace((0.0, 10), (8.0, 40), (0.0, 50))
    o = contact_outcome(t, f, 0.010, math.nan, math.nan, LIMIT, RELEASE)
    assert math.isnan(o.t_detect) and math.isnan(o.t_free)
    assert o.t_total == pytest.approx(0.040)
    assert o.peak_after_detection == 8.0


def test_bad_traces_are_refused():
    with pytest.raises(ValueError, match="one length"):
        contact_outcome(np.zeros(3), np.zeros(4), 0.0, 0.0, 0.0, LIMIT, RELEASE)
    with pytest.raises(ValueError, match="increase"):
        contact_outcome(np.zeros(3), np.zeros(3), 0.0, 0.0, 0.0, LIMIT, RELEASE)


def test_release_shares_count_a_contact_never_released_against_every_share():
    shares = release_shares(np.array([0.05, 0.13, 0.2, np.nan]))
    assert shares == {"released_130ms": 0.5, "released_300ms": 0.75}


def test_bad_settings_of_the_outcome_scoring_are_config_errors():
    """A user's fallback or number of draws that does not exist is named, as the CLI
    prints a ConfigError: in one line, with the choices."""
    import pandas as pd

    from prcontact.errors import ConfigError
    from prcontact.learn.config import TrainingConfig
    from prcontact.safety.outcome import executed_reactions

    with pytest.raises(ConfigError, match=r"fallback 'hover' is unknown; choose one of"):
        executed_reactions(pd.DataFrame(), "hover")
    with pytest.raises(ConfigError, match=r"draws = 0: at least 1"):
        TrainingConfig(draws=0)
