"""The person's outcome offline: release times read off the counterfactual branches, a
policy's decisions scored by them, and the monitor tuned on them under a harm budget."""

import numpy as np
import pandas as pd
import pytest

from prcontact.monitor.config import FALLBACKS
from prcontact.monitor.policy import ThresholdPolicy
from prcontact.safety.decision import SequentialPolicy
from prcontact.safety.outcome import (
    FALLBACK_REACTIONS,
    RELEASE_COLUMNS,
    decided_release,
    release_table,
)
from prcontact.safety.per_contact import monitor_thresholds

CLASS_COLUMNS = ["retraction", "structure_opening_1", "structure_opening_2", "structure_opening_3"]


def branches(event: int, t: float, release: dict, failed=()) -> list[dict]:
    """One event's branches from one decision instant: release time per reaction (s)."""
    rows = []
    for reaction, value in release.items():
        rows.append(
            {
                "event_id": event,
                "t_after_detection": t,
                "reaction": reaction,
                "variant": "chain_joints" if reaction.startswith("structure") else "",
                "release_time": value,
                "failure": "watchdog" if reaction in failed else "",
            }
        )
    return rows


def test_each_sample_reads_the_branch_of_the_nearest_decision_instant():
    samples = pd.DataFrame(
        {"event_id": [1, 1, 1, 2], "t_since_detection": [0.0, 0.013, 0.2, 0.0]},
        index=[10, 11, 12, 20],
    )
    every = dict.fromkeys(RELEASE_COLUMNS, 0.05)
    cf = pd.DataFrame(
        branches(1, 0.0, {**every, "retraction": 0.01})
        + branches(1, 0.02, {**every, "retraction": np.nan}, failed=("zero_g",))
        # the other variant of the openings is not the stack's: never read
        + [{**branches(1, 0.0, {"structure_opening_1": 0.001})[0], "variant": "platform_rotation"}]
    )
    table = release_table(samples, cf)
    assert table.loc[10, "retraction"] == pytest.approx(0.01)
    # 13 ms is nearer the 20 ms instant, whose retraction never released
    assert np.isnan(table.loc[11, "retraction"]) and table.loc[11, "instant"] == 0.02
    assert table.loc[11, "structure_opening_1"] == pytest.approx(0.013 + 0.05)
    assert np.isnan(table.loc[11, "zero_g"])  # a failed branch frees no one
    # a later sample stands on the last instant, from its own time
    assert table.loc[12, "structure_opening_2"] == pytest.approx(0.25)
    assert table.loc[20].isna().all()  # no branch at all


def test_the_fallback_runs_what_the_monitor_runs_at_its_deadline():
    assert set(FALLBACK_REACTIONS) == set(FALLBACKS)
    predictions = pd.DataFrame(
        {
            "sample": [5, 6],
            "event_id": [1, 1],
            "t_since_detection": [0.0, 0.02],
            "p_clamping": [0.7, 0.7],  # never sure at t_high 0.9
            "p_chain_0": 1.0,
            "p_chain_1": 0.0,
            "p_chain_2": 0.0,
        }
    )
    releases = pd.DataFrame(
        [[0.03, 0.2, 0.2, 0.2, 0.4, 0.0], [0.05, 0.2, 0.2, 0.2, np.nan, 0.02]],
        index=[5, 6],
        columns=[*RELEASE_COLUMNS, "instant"],
    )
    decided = SequentialPolicy(ThresholdPolicy(0.1, 0.9), deadline=0.02).predict_action(
        predictions
    )
    assert decided.loc[1, "action"] == "fallback"
    assert decided_release(decided, predictions, releases, "retraction")[0] == 0.05
    assert np.isnan(decided_release(decided, predictions, releases, "zero_g")[0])
    with pytest.raises(ValueError, match="choose one of"):
        decided_release(decided, predictions, releases, "freeze")


def contacts():
    """Two configurations, two contacts each, classified at 0, 20 and 40 ms: a collision
    sure from detection, and a clamping whose network is unsure until 40 ms."""
    rows = []
    for event, (configuration, kind) in enumerate(
        [("a", "collision"), ("a", "clamping"), ("b", "collision"), ("b", "clamping")]
    ):
        for k, t in enumerate((0.0, 0.02, 0.04)):
            p = 0.01 if kind == "collision" else (0.6, 0.6, 0.999)[k]
            rows.append(
                {
                    "sample": 10 * event + k,
                    "event_id": event,
                    "configuration": configuration,
                    "t_since_detection": t,
                    "contact_type": kind,
                    "chain": -1 if kind == "collision" else 0,
                    "p": p,
                    "p_chain_0": 0.9,
                    "p_chain_1": 0.05,
                    "p_chain_2": 0.05,
                }
            )
    predictions = pd.DataFrame(rows)
    index = predictions["sample"].to_numpy()
    harm = pd.DataFrame(False, index=index, columns=CLASS_COLUMNS)
    clamping = (predictions["contact_type"] == "clamping").to_numpy()
    # the retraction presses a clamped hand harder; the opening of chain 1 frees it
    harm.loc[clamping, "retraction"] = True
    t = predictions["t_since_detection"].to_numpy()
    releases = pd.DataFrame(
        {
            "retraction": np.where(clamping, t + 0.05, t + 0.01),
            "structure_opening_1": np.where(clamping, t + 0.06, np.nan),
            "structure_opening_2": np.nan,
            "structure_opening_3": np.nan,
            "zero_g": np.where(clamping, np.nan, t + 0.2),
            "instant": t,
        },
        index=index,
    )
    return predictions, harm, releases


def test_the_monitor_is_tuned_on_the_release_within_the_harm_budget():
    predictions, harm, releases = contacts()
    table = monitor_thresholds(
        predictions, {"harm": harm}, "p", releases, deadlines=(0.0, 0.02, 0.04), eps=0.0
    )
    point = table[(table["t_low"] == 0.5) & (table["t_high"] == 0.9)].set_index(
        ["deadline", "fallback"]
    )
    # at detection, the retraction fallback frees the clamping at 50 ms but harms it
    fast = point.loc[(0.0, "retraction")]
    assert fast["released_130ms"] == 1.0 and fast["harmed"] == 0.5
    assert fast["worst_excess_harmed"] == 0.5 and not fast["admissible"]
    # zero-g leaves the clamped hand clamped, harming no one
    still = point.loc[(0.0, "zero_g")]
    assert still["released_130ms"] == 0.5 and still["never_released"] == 0.5
    assert still["admissible"]
    # waiting 40 ms for the evidence (its running mean passes 0.9): the opening frees the
    # hand at 100 ms, harming no one
    waited = point.loc[(0.04, "zero_g")]
    assert waited["released_130ms"] == 1.0 and waited["t_free_max"] == pytest.approx(0.10)
    assert waited["admissible"]
    chosen = table[table["recommended"]].iloc[0]
    assert chosen["deadline"] == 0.04 and chosen["released_130ms"] == 1.0
    assert chosen["harmed"] == 0.0


def test_the_fast_threshold_grid_is_the_sequential_policy_grid():
    from prcontact.safety.per_contact import (
        MONITOR_T_HIGH,
        MONITOR_T_LOW,
        _monitor_grid,
        _threshold_grid,
    )

    rng = np.random.default_rng(11)
    rows = []
    for event in range(60):
        kind = "clamping" if event % 3 else "collision"
        chain = int(rng.integers(0, 3)) if kind == "clamping" else -1
        n = int(rng.integers(1, 9))
        p = 1.0 / (1.0 + np.exp(-rng.normal(1.0 if kind == "clamping" else -1.0, 2.0, n)))
        p[rng.uniform(size=n) < 0.05] = np.nan  # a non-finite tick reacts nowhere
        chains = rng.dirichlet([1, 1, 1], n)
        for k in range(n):
            rows.append(
                {
                    "sample": 100 * event + k,
                    "event_id": event,
                    "configuration": "ab"[event % 2],
                    "t_since_detection": round(0.013 * k, 3),
                    "contact_type": kind,
                    "chain": chain,
                    "p": p[k],
                    **{f"p_chain_{j}": chains[k, j] for j in range(3)},
                }
            )
    predictions = pd.DataFrame(rows).sample(frac=1.0, random_state=3)  # any row order
    index = predictions["sample"].to_numpy()
    dangers = {
        name: pd.DataFrame(
            rng.uniform(size=(len(index), 4)) < 0.2, index=index, columns=CLASS_COLUMNS
        )
        for name in ("simulated", "harm")
    }
    releases = pd.DataFrame(
        np.where(
            rng.uniform(size=(len(index), 5)) < 0.1, np.nan, rng.uniform(0, 0.3, (len(index), 5))
        ),
        index=index,
        columns=list(RELEASE_COLUMNS),
    )
    candidates = [
        ({"t_low": lo, "t_high": hi}, ThresholdPolicy(lo, hi, "_evidence"))
        for lo in MONITOR_T_LOW
        for hi in MONITOR_T_HIGH
    ]
    arguments = (predictions, dangers, "p")
    settings = (releases, (0.0, 0.03, 0.1), ("retraction", "zero_g"), 0.005)
    fast = _threshold_grid(*arguments, *settings)
    general = _monitor_grid(*arguments, candidates, *settings)
    pd.testing.assert_frame_equal(fast, general)


def test_each_configuration_is_judged_beyond_its_own_perfect_classifier():
    # configuration "b" (listed first) has a collision its correct retraction harms;
    # "a" has none: a policy that reacts correctly everywhere adds no harm in either
    predictions = pd.DataFrame(
        {
            "sample": [0, 1, 2, 3],
            "event_id": [0, 1, 2, 3],
            "configuration": pd.Categorical(["b", "b", "a", "a"], categories=["b", "a"]),
            "t_since_detection": 0.0,
            "contact_type": ["collision", "clamping", "collision", "clamping"],
            "chain": [-1, 0, -1, 0],
            "p": [0.001, 0.999, 0.001, 0.999],
            "p_chain_0": 0.9,
            "p_chain_1": 0.05,
            "p_chain_2": 0.05,
        }
    )
    harm = pd.DataFrame(False, index=np.arange(4), columns=CLASS_COLUMNS)
    harm.loc[0, "retraction"] = True
    releases = pd.DataFrame(0.05, index=np.arange(4), columns=list(RELEASE_COLUMNS))
    table = monitor_thresholds(predictions, {"harm": harm}, "p", releases, (0.0,), eps=0.0)
    decides = table[table["t_high"] < 0.999]
    assert (decides["worst_excess_harmed"] == 0.0).all() and decides["admissible"].all()
    assert (decides["harmed"] == 0.25).all()
