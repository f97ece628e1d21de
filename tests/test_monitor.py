"""The 1 kHz contact monitor: kernels equal to the offline code, decisions, fail-safe
behaviour under injected faults, replay of Parquet logs and ROS 2 bags (MCAP)."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prcontact import compiled
from prcontact.cli import main
from prcontact.control.config import ObserverConfig, load_stack
from prcontact.control.interface import Measurement
from prcontact.control.reactions import Action, Mode
from prcontact.control.stack import RobotStack
from prcontact.errors import ReplayError
from prcontact.learn.features import (
    add_time_course,
    line_of_action_distances,
)
from prcontact.learn.model_file import model_inputs
from prcontact.monitor.config import (
    DecisionConfig,
    HarmTable,
    MonitorConfig,
    load_monitor_config,
)
from prcontact.monitor.kernels import PackedNetwork
from prcontact.monitor.kernels import line_of_action_distances as distances_kernel
from prcontact.monitor.monitor import FAULTS, ContactMonitor, MonitorReason
from prcontact.monitor.networks import load_model
from prcontact.monitor.replay import (
    DECISION_COLUMNS,
    DecisionLog,
    JointMapping,
    mcap_measurements,
    parquet_measurements,
    replay,
    same_decisions,
)
from prcontact.robot.model import RobotModel
from prcontact.safety.decision import SequentialPolicy
from prcontact.sim.bench import run_scenario
from prcontact.sim.config import BenchConfig, load_bench
from prcontact.sim.scenario import load_scenario

from conftest import EAGER, IMES_TOML, ROOT, monitor_for

# the message definitions of the bags written here: each message's fields, then those of
# the types it uses (the header's first)
_SEPARATOR = "=" * 80
HEADER = f"""{_SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE = (
    """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
"""
    + HEADER
)
IMU = (
    """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
"""
    + HEADER
    + f"""{_SEPARATOR}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
{_SEPARATOR}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""
)


def simulate(sets, models, scenario="clamping_chain1", config=None):
    spec, _ = load_scenario(ROOT / "configs" / "scenarios" / f"{scenario}.toml")
    bench = load_bench(ROOT / "configs" / "bench.toml")
    log = run_scenario(
        spec,
        sets["model"],
        sets["plant"],
        bench,
        monitor=lambda stack: monitor_for(sets, models, config, stack),
    )
    return log


@pytest.fixture(scope="module")
def clamping_log(sets, models, tmp_path_factory):
    log = simulate(sets, models, config=EAGER)
    path = tmp_path_factory.mktemp("log") / "clamping_chain1.parquet"
    log.write_parquet(path)
    log.decisions.to_parquet(path.with_name("clamping_chain1_decisions.parquet"))
    return path, log


@pytest.fixture(scope="module")
def stream(clamping_log):
    """The measurements of the clamping run, from before the contact to past the decision."""
    return list(parquet_measurements(clamping_log[0]))[300:1300]


# a monitor that classifies every detected tick and never decides (within these tests)
WAITING = MonitorConfig(decision=DecisionConfig(t_low=0.0, t_high=1.0, deadline=9.0))


@pytest.fixture(scope="module")
def phases(sets, models, stream, tmp_path_factory):
    """Per phase, the stream and its ticks: before the contact; while the monitor
    classifies (a run with the waiting monitor in the loop, so the hand stays clamped);
    after the eager monitor has commanded its reaction."""
    waiting = simulate(sets, models, config=WAITING)
    path = tmp_path_factory.mktemp("waiting") / "clamping_chain1.parquet"
    waiting.write_parquet(path)
    held = list(parquet_measurements(path))[300:1300]
    seen = replay(monitor_for(sets, models, WAITING), iter(held)).columns()
    classified = np.flatnonzero(np.isfinite(seen["p_clamping"]))
    eager = replay(monitor_for(sets, models, EAGER), iter(stream)).columns()
    decided = int(np.flatnonzero(eager["action"] != Action.NONE)[0])
    assert len(classified) > 100 and decided < len(stream) - 200
    return {
        "free": (stream, np.arange(1, decided)),
        "classifying": (held, classified[classified < len(held) - 4]),
        "reacting": (stream, np.arange(decided + 1, decided + 150)),
    }


# --- the compiled kernels equal the offline code ------------------------------------------


def test_packed_networks_equal_the_exported_models(models):
    rng = np.random.default_rng(1)
    for name in ("contact_type_time_course", "contact_type", "chain"):
        model = load_model(models / f"{name}.json")
        net = PackedNetwork(model)
        X = rng.normal(0, 20, (200, len(model.features)))
        expected = model.predict_proba_features(X)
        got = np.array([net(x)[: expected.shape[1]].copy() for x in X])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_distance_kernel_equals_the_batched_features(sets):
    rng = np.random.default_rng(2)
    F = rng.normal(0, 20, (100, 3))
    x = np.column_stack([rng.uniform(-0.1, 0.1, (100, 2)), rng.uniform(-0.3, 0.3, 100)])
    expected = line_of_action_distances(RobotModel(sets["model"]), F, x)
    monitor = ContactMonitor(sets["model"], BenchConfig().stack, None, None)
    out = np.zeros(3)
    for k in range(100):
        distances_kernel(F[k], x[k], monitor._coupling, out)
        np.testing.assert_allclose(out, expected[k], rtol=0, atol=1e-12)


def test_monitor_features_equal_the_offline_time_course(sets, models, clamping_log):
    """The monitor's online rates and probabilities equal add_time_course and the model
    file's, on the same log."""
    path, log = clamping_log
    frame = pd.read_parquet(path).assign(event_id=0)
    offline = add_time_course(frame)
    members = [load_model(models / name) for name in MonitorConfig().contact_models]
    p_offline = np.mean(
        [m.predict_proba_features(model_inputs(m, offline, sets["model"]))[:, 1] for m in members],
        axis=0,
    )
    decisions = log.decisions
    classified = decisions["p_clamping"].notna().to_numpy()
    assert classified.any()
    np.testing.assert_allclose(
        decisions["p_clamping"].to_numpy()[classified], p_offline[classified], atol=1e-9
    )


# --- decisions ----------------------------------------------------------------------------


def test_replaying_a_simulated_log_gives_the_same_decisions(sets, models, clamping_log):
    path, log = clamping_log
    recorded = log.decisions
    assert (recorded["reason"] == MonitorReason.DECIDED).any()  # the monitor did react
    replayed = replay(monitor_for(sets, models, EAGER), parquet_measurements(path)).columns()
    assert len(replayed["t"]) == len(recorded)
    for column in ("action", "reason", "chain", "p_clamping", "evidence", "F_ext_hat_x"):
        np.testing.assert_array_equal(replayed[column], recorded[column], err_msg=column)


def test_a_decision_log_in_blocks_keeps_every_row_as_recorded(sets, models, clamping_log):
    """A live session's log grows by blocks (no tick copies the rows before it): in blocks
    of 7 rows, every column is that of a log of one block."""
    path, _ = clamping_log
    monitor = monitor_for(sets, models, EAGER)
    measurements = list(parquet_measurements(path))
    one, blocks = DecisionLog(len(measurements)), DecisionLog(7)
    for m in measurements:
        d = monitor.step(m)
        one.record(d)
        blocks.record(d)
    expected, got = one.columns(), blocks.columns()
    assert blocks.n == len(measurements) > 7 * 100
    assert (expected["action"] != 0).any()
    assert set(got) == set(expected)
    for column, values in expected.items():
        np.testing.assert_array_equal(got[column], values, err_msg=column)


IMU_COLUMNS = ["imu_a_x", "imu_a_y", "imu_omega"]


def test_a_log_without_the_imu_columns_replays_as_before(sets, models, clamping_log, tmp_path):
    """A robot without an IMU (or a log from before it), with the stack without one: the
    same decisions as with the columns; the ``imu`` observer, which needs them, falls
    back at the first tick with its reason."""
    import pyarrow.parquet as pq

    path, _ = clamping_log
    table = pq.read_table(path)
    assert np.isfinite(table.select(IMU_COLUMNS).to_pandas().to_numpy()).all()
    stripped = tmp_path / "no_imu.parquet"
    pq.write_table(table.drop(IMU_COLUMNS), stripped)
    assert all(m.imu is None for m in parquet_measurements(stripped))
    momentum = replace(
        BenchConfig(), stack=load_stack(ROOT / "configs" / "stack_without_imu.toml")
    )
    with_imu = replay(monitor_for(sets, models, EAGER, bench=momentum), parquet_measurements(path))
    without = replay(
        monitor_for(sets, models, EAGER, bench=momentum), parquet_measurements(stripped)
    )
    with_imu, without = with_imu.columns(), without.columns()
    for column in DECISION_COLUMNS:
        np.testing.assert_array_equal(without[column], with_imu[column], err_msg=column)
    d = replay(monitor_for(sets, models, EAGER), parquet_measurements(stripped))
    d = d.columns()
    assert (d["reason"] == MonitorReason.NO_IMU).all() and (d["action"] == Action.ZERO_G).all()
    assert not np.any([d[f"tau_cmd_{i}"] for i in (1, 2, 3)])


def test_the_imu_observer_in_the_loop_replays_from_its_log(sets, models, tmp_path):
    """A clamping with the IMU fusion deciding live: its log (IMU samples included)
    replays with the same estimates and decisions, bit for bit."""
    spec, _ = load_scenario(ROOT / "configs" / "scenarios" / "clamping_chain1.toml")
    bench = load_bench(ROOT / "configs" / "bench.toml")
    bench = replace(bench, stack=replace(bench.stack, observer=ObserverConfig(kind="imu")))
    log = run_scenario(
        spec,
        sets["model"],
        sets["plant"],
        bench,
        monitor=lambda stack: monitor_for(sets, models, EAGER, stack),
    )
    path = tmp_path / "imu.parquet"
    log.write_parquet(path)
    recorded = log.decisions
    assert (recorded["reason"] == MonitorReason.DECIDED).any()
    replayed = replay(monitor_for(sets, models, EAGER, bench=bench), parquet_measurements(path))
    replayed = replayed.columns()
    for column in ("action", "reason", "chain", "p_clamping", "F_ext_hat_x", "F_ext_hat_y"):
        np.testing.assert_array_equal(replayed[column], recorded[column], err_msg=column)


# every family of policy the monitor runs: the paper's single threshold and class-wise
# thresholds, on the tick or on the evidence since detection, on one network or an ensemble
# a retraction harms clampings, an opening collisions and wrong chains
HARM = HarmTable(
    (0.01, 0.6, 0.6, 0.6), (0.1, 0.0, 0.9, 1.0), (0.1, 1.0, 0.0, 0.9), (0.1, 0.9, 1.0, 0.0)
)
STREAMED = [
    DecisionConfig(t_low=0.5, t_high=0.5, evidence=False),
    DecisionConfig(t_low=0.3, t_high=0.8, evidence=False),
    DecisionConfig(t_low=0.2, t_high=0.95),
    DecisionConfig(t_low=0.45, t_high=0.55),
    DecisionConfig(t_low=0.05, t_high=0.999),
    DecisionConfig(kind="expected_harm", harm=HARM, price=0.5),
    DecisionConfig(kind="expected_harm", harm=HARM, price=3.0, evidence=False),
    DecisionConfig(kind="expected_harm", harm=HARM, price=1e3),
]
NETWORKS = {
    "paper network": ("contact_type.json",),
    "time-course ensemble": MonitorConfig().contact_models,
}


@pytest.mark.parametrize("networks", NETWORKS)
def test_offline_policies_decide_as_the_monitor_streaming_the_same_log(
    sets, models, clamping_log, networks
):
    """The table of the monitor's own probabilities, scored offline by the policy object,
    gives the monitor's decision: same reaction, chain and tick, or the same fallback."""
    path, _ = clamping_log
    collision = simulate(sets, models, "platform_collision", EAGER)
    collision_path = path.with_name("platform_collision.parquet")
    collision.write_parquet(collision_path)
    contact = NETWORKS[networks]
    outcomes, kinds = set(), set()
    for log in (path, collision_path):
        # what the monitor's networks say on every classified tick, when it never decides
        never = MonitorConfig(
            contact_models=contact, decision=DecisionConfig(t_low=0.0, t_high=1.0, deadline=9.0)
        )
        seen = replay(monitor_for(sets, models, never), parquet_measurements(log)).columns()
        rows = np.isfinite(seen["p_clamping"])
        table = pd.DataFrame(
            {
                "event_id": 0,
                "t_since_detection": seen["waited"][rows],
                "p_clamping": seen["p_clamping"][rows],
                **{f"p_chain_{j}": seen[f"p_chain_{j + 1}"][rows] for j in range(3)},
            }
        )
        for decision in STREAMED:
            offline = SequentialPolicy(decision.policy(), decision.deadline).predict_action(table)
            config = MonitorConfig(contact_models=contact, decision=decision)
            d = replay(monitor_for(sets, models, config), parquet_measurements(log)).columns()
            first = np.flatnonzero(d["action"] != Action.NONE)[0]
            fell_back = offline["action"].iloc[0] == "fallback"
            expected = {
                "retraction": Action.RETRACTION,
                "structure_opening": Action.STRUCTURE_OPENING,
                "fallback": Action.RETRACTION,  # the default fallback
            }[offline["action"].iloc[0]]
            assert d["action"][first] == expected, (log.name, decision)
            assert d["chain"][first] == offline["chain"].iloc[0]
            waited = offline["waited"].iloc[0]
            if fell_back:  # at the deadline's own tick, undecided
                expected = Action.ZERO_G  # counted as the fallback
                assert waited == decision.deadline
                assert d["reason"][first] == MonitorReason.DEADLINE
                assert d["waited"][first] == pytest.approx(decision.deadline, abs=1e-6)
            else:
                assert d["waited"][first] == waited
            outcomes.add(int(expected))
            kinds.add((decision.kind, int(expected)))
    assert len(outcomes) == 3  # the cases cover retraction, opening and fallback
    assert {k for k, _ in kinds} == {"threshold", "expected_harm"}
    assert len({e for k, e in kinds if k == "expected_harm"}) >= 2  # it reacts and waits


@pytest.fixture(scope="module")
def outcome_model(tmp_path_factory):
    """An outcome model learned from synthetic branches (test_outcome_policy's law)."""
    from prcontact.learn.outcome_model import (
        fit_outcome_model,
        outcome_targets,
        save_outcome_model,
        training_rows,
    )
    from test_outcome_policy import synthetic_table

    table, harm, releases = synthetic_table()
    targets = outcome_targets(table, harm, releases)
    pipeline = fit_outcome_model(*training_rows(table, targets), random_state=0)
    return save_outcome_model(tmp_path_factory.mktemp("outcome") / "outcome.json", pipeline, {})


def test_the_outcome_policy_decides_live_as_offline(sets, models, outcome_model):
    """The monitor streaming the outcome policy decides at the detection tick what the
    policy object decides offline on the monitor's own table of that tick (its
    probabilities, time since detection, F_ext_hat and pose), and runs it; where zero-g is
    the least costly the policy waits, and with a deadline of 0 the monitor falls back to
    zero-g at that same tick."""
    from prcontact.monitor.policy import OutcomePolicy

    chosen = set()
    # (the test model opens chain 2 of the clamping at price 0, which drives this plant
    # into a singular pose: a failed run, not the comparison this test makes)
    for scenario, price in (
        ("clamping_chain1", 1e4),
        ("platform_collision", 0.0),
        ("platform_collision", 1e4),
    ):
        decision = DecisionConfig(kind="outcome", price=price, fallback="zero_g", deadline=0.0)
        config = MonitorConfig(decision=decision, outcome_model=str(outcome_model))
        log = simulate(sets, models, scenario, config)
        d = log.decisions
        first = np.flatnonzero(d["action"].to_numpy() != Action.NONE)[0]
        assert d["waited"].iloc[first] == 0.0  # at the detection tick
        row = d.iloc[[first]].assign(event_id=0, t_since_detection=d["waited"].iloc[first])
        row = row.rename(columns={f"p_chain_{j + 1}": f"p_chain_{j}" for j in range(3)})
        policy = OutcomePolicy(load_model(outcome_model), price, evidence=True)
        action, chain = policy.decide(row)
        if action[0] == Action.NONE:  # zero-g the least costly: the fallback at the deadline
            assert d["reason"].iloc[first] == MonitorReason.DEADLINE
            action[0] = Action.ZERO_G
        else:
            assert d["reason"].iloc[first] == MonitorReason.DECIDED
        assert (action[0], chain[0]) == (d["action"].iloc[first], d["chain"].iloc[first])
        mode = {
            Action.RETRACTION: Mode.RETRACTION,
            Action.STRUCTURE_OPENING: Mode.STRUCTURE_OPENING,
            Action.ZERO_G: Mode.ZERO_G,
        }[Action(int(action[0]))]
        assert log.frame()["mode"].to_numpy()[first + 1] == mode
        chosen.add(int(action[0]))
    assert int(Action.ZERO_G) in chosen and len(chosen) >= 2


def test_a_missing_outcome_model_falls_back_at_every_step(sets, models, stream, tmp_path):
    decision = DecisionConfig(kind="outcome", price=1.0)
    config = MonitorConfig(decision=decision, outcome_model=str(tmp_path / "none.json"))
    monitor = monitor_for(sets, models, config)
    assert "none.json" in monitor.unavailable
    d = monitor.step(stream[0])
    assert d.action == Action.ZERO_G and d.reason == MonitorReason.MODEL_UNAVAILABLE


@pytest.mark.parametrize(
    ("fallback", "action", "mode"),
    [("retraction", Action.RETRACTION, Mode.RETRACTION), ("zero_g", Action.ZERO_G, Mode.ZERO_G)],
)
def test_an_uncertain_contact_falls_back_at_the_deadline(sets, models, fallback, action, mode):
    never = MonitorConfig(
        decision=DecisionConfig(t_low=0.0, t_high=1.0, deadline=0.05, fallback=fallback)
    )
    log = simulate(sets, models, "platform_collision", never)
    d = log.decisions
    detected = d.index[d["contact"]][0]
    t_detect = d.loc[detected, "t"]
    fell_back = d[d["reason"] == MonitorReason.DEADLINE]
    assert len(fell_back) and (fell_back["action"] == action).all()
    first = fell_back.iloc[0]
    assert first["t"] - t_detect == pytest.approx(0.051, abs=1.5e-3)  # the first tick past it
    assert (d.loc[: fell_back.index[0] - 1, "action"] == Action.NONE).all()
    # the stack executed it from the next tick on
    assert (log.frame()["mode"].to_numpy()[fell_back.index[0] + 1 :] == mode).all()


def test_an_unknown_fallback_is_refused():
    with pytest.raises(Exception, match=r"decision\.fallback = 'stop' is unknown"):
        DecisionConfig(fallback="stop")


def test_the_closed_loop_campaign_is_the_monitor_in_the_loop_of_one_scenario(
    sets, models, tmp_path
):
    """A campaign with --monitor runs each event as simulate-one --monitor runs its
    scenario: the same decision at the same tick, the same contact forces."""
    from prcontact.data.store import load_dataset
    from prcontact.sim.campaign import catalogue
    from prcontact.sim.runner import MonitorSpec, load_inputs, run_campaign

    from conftest import tiny_campaign

    campaign = tiny_campaign(tmp_path)
    spec = MonitorSpec(models, EAGER)
    run_campaign(campaign, tmp_path / "out", n_jobs=1, progress=False, monitor=spec)
    data = load_dataset(tmp_path / "out")
    inputs = load_inputs(campaign)
    decided = 0
    for run in catalogue(inputs.config, inputs.plant, inputs.bench):
        event = data.events.set_index("event_id").loc[run.event_id]
        log = run_scenario(
            run.scenario,
            inputs.model,
            inputs.plant,
            inputs.bench,
            monitor=spec.factory(inputs.model),
        )
        d = log.decisions
        acted = np.flatnonzero(d["action"].to_numpy() != Action.NONE)
        if not len(acted):
            assert event["decision"] == ""
            continue
        decided += 1
        k = acted[0]
        action, chain = Action(int(d["action"].iloc[k])), int(d["chain"].iloc[k])
        name = "retraction" if action == Action.RETRACTION else event["decision"]
        assert event["decision"] == name
        if action == Action.STRUCTURE_OPENING:
            assert event["decision"] == f"structure_opening_{chain + 1}"
        assert event["t_decision"] == d["t"].iloc[k]
        samples = data.samples[data.samples["event_id"] == run.event_id]
        ticks = np.searchsorted(log.columns["t"], samples["t"].to_numpy())
        np.testing.assert_array_equal(
            samples["contact_force"].to_numpy(), log.columns["contact_force"][ticks]
        )
    assert decided >= 2


def test_decision_thresholds_are_checked():
    with pytest.raises(Exception, match=r"t_low <= 0\.5 <= t_high"):
        DecisionConfig(t_low=0.7)
    assert load_monitor_config(ROOT / "configs" / "monitor.toml") == MonitorConfig()


# --- fail-safe ----------------------------------------------------------------------------

CHANNELS = [("t", None)] + [(v, i) for v in ("qa", "qp", "tau_a") for i in range(3)]


def _with(m: Measurement, channel, index, value) -> Measurement:
    if index is None:
        return replace(m, t=value)
    array = getattr(m, channel).copy()
    array[index] = value
    return replace(m, **{channel: array})


def _inject(kind, m, previous, rng_value, channel, index, lost=2):
    """A faulty version of measurement ``m`` (``previous`` is the tick before)."""
    if kind == "nan":
        return _with(m, channel, index, rng_value), MonitorReason.NON_FINITE
    if kind == "range":
        sign = -1.0 if rng_value < 0 else 1.0  # NaN compares false: +
        if channel in ("t", "qa"):
            faulty = _with(m, "qa", index or 0, math.radians(200.0) * sign)
        elif channel == "qp":
            faulty = _with(m, "qp", index, math.radians(90.0 + 88.0 * sign))
        else:
            faulty = _with(m, "tau_a", index, 61.0 * sign)
        return faulty, MonitorReason.OUT_OF_RANGE
    if kind == "stale":
        return replace(m, t=previous.t), MonitorReason.TIMING
    if kind == "backward":
        return replace(m, t=previous.t - 1e-3), MonitorReason.TIMING
    if kind == "gap":
        return replace(m, t=m.t + 1e-3 * lost), MonitorReason.TIMING  # ticks lost
    if kind == "encoder":  # a slipped encoder: the passive ones no longer fit the active ones
        name = "qa" if channel in ("t", "qa", "tau_a") else "qp"
        angles = getattr(m, name).copy()
        angles[index or 0] += math.radians(2.0 + 0.5 * lost) * (-1.0 if rng_value < 0 else 1.0)
        # far off, no pose may fit at all (the forward kinematics fails first), or the
        # angle leaves its range
        return replace(m, **{name: angles}), {
            MonitorReason.ENCODERS_DISAGREE,
            MonitorReason.FK_NOT_CONVERGED,
            MonitorReason.OUT_OF_RANGE,
        }
    raise AssertionError(kind)


def _run_with_fault(monitor, stream, k, faulty, expected):
    monitor.reset()
    for m in stream[:k]:
        d = monitor.step(m)
        assert d.reason not in FAULTS
    expected = expected if isinstance(expected, set) else {expected}
    d = monitor.step(faulty)
    assert d.action == Action.ZERO_G and d.reason in expected, d.detail
    assert np.all(d.tau_a == 0.0) and d.detail
    reason = d.reason
    # latched: valid ticks that follow change nothing until reset
    for m in stream[k + 1 : k + 4]:
        d = monitor.step(m)
        assert d.action == Action.ZERO_G and d.reason == reason
    monitor.reset()
    assert monitor.step(stream[0]).reason not in FAULTS


def test_a_slipped_active_encoder_is_caught_where_the_forward_kinematics_absorbs_it(sets, models):
    """At (0.150, 0.070, -26.3 deg) a 2.5 deg slip of motor 1's encoder moves the forward
    kinematics so that the passive encoders stay within 1 deg of it; the legs' own
    coupling points still miss the rigid platform by millimetres."""
    model = RobotModel(sets["model"])
    x = np.array([0.1497, 0.0704, math.radians(-26.3)])
    angles = model.inverse_kinematics(x)
    slipped = angles.qa.copy()
    slipped[0] += math.radians(2.5)
    stack = RobotStack(sets["model"], BenchConfig().stack)
    stack.step(Measurement(0.0, slipped, angles.qp, np.zeros(3)))
    mismatch = math.degrees(stack.model.passive_mismatch(angles.qp))
    assert mismatch < MonitorConfig().checks.encoder_tolerance_deg  # the old check misses it
    monitor = monitor_for(sets, models)
    at_rest = np.zeros(3)  # the IMU's sample
    for k in range(5):  # standing still: fine
        assert (
            monitor.step(Measurement(k * 1e-3, angles.qa, angles.qp, np.zeros(3), at_rest)).reason
            not in FAULTS
        )
    d = monitor.step(Measurement(5e-3, slipped, angles.qp, np.zeros(3), at_rest))
    assert d.action == Action.ZERO_G and d.reason == MonitorReason.ENCODERS_DISAGREE
    assert "coupling points" in d.detail and np.all(d.tau_a == 0.0)
    misfit = float(d.detail.split(" mm off")[0].split()[-1])
    assert misfit > 2 * 1e3 * MonitorConfig().checks.coupling_tolerance  # far from the edge


@settings(
    max_examples=600,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    kind=st.sampled_from(["nan", "range", "stale", "backward", "gap", "encoder"]),
    phase=st.sampled_from(["free", "classifying", "reacting"]),
    where=st.floats(0.0, 1.0),
    value=st.sampled_from([math.nan, math.inf, -math.inf, 1.0, -1.0, 7.0]),
    channel=st.sampled_from(CHANNELS),
    lost=st.integers(1, 50),
)
def test_injected_measurement_faults_fall_back_within_one_tick(
    sets, models, phases, kind, phase, where, value, channel, lost
):
    """Before the contact, while the monitor classifies it (it waits), and after it has
    commanded a reaction (the eager one reacts on the first detected tick)."""
    config = EAGER if phase == "reacting" else WAITING
    monitor = _MONITOR.setdefault(phase, monitor_for(sets, models, config))
    stream, ticks = phases[phase]
    k = int(ticks[round(where * (len(ticks) - 1))])
    name, index = channel
    if kind == "nan" and math.isfinite(value):
        value = math.nan
    faulty, expected = _inject(kind, stream[k], stream[k - 1], value, name, index, lost)
    _run_with_fault(monitor, stream, k, faulty, expected)


_MONITOR: dict = {}


@pytest.mark.parametrize(
    ("setting", "value", "expected"),
    [
        ("singular_tolerance", 1e9, MonitorReason.SINGULAR_POSE),  # every pose "singular"
        ("fk_max_iterations", 0, MonitorReason.FK_NOT_CONVERGED),  # no Newton step allowed
    ],
)
def test_solver_failures_fall_back(sets, models, stream, setting, value, expected):
    monitor = monitor_for(sets, models)
    for m in stream[:5]:
        monitor.step(m)
    setattr(monitor.stack.model, setting, value)
    d = monitor.step(stream[5])
    assert d.action == Action.ZERO_G and d.reason == expected and np.all(d.tau_a == 0.0)


def test_missing_incompatible_or_broken_models_fall_back(sets, models, stream, tmp_path):
    missing = monitor_for(sets, tmp_path)  # no files there
    d = missing.step(stream[0])
    assert d.reason == MonitorReason.MODEL_UNAVAILABLE and ".json: no such file" in d.detail
    swapped = ContactMonitor(
        sets["model"],
        BenchConfig().stack,
        load_model(models / "chain.json"),
        load_model(models / "contact_type.json"),
    )
    d = swapped.step(stream[0])
    assert d.reason == MonitorReason.MODEL_UNAVAILABLE and "contact-type model" in d.detail
    chain = load_model(models / "chain.json")
    foreign = replace(chain, features=["torque_sensor", *chain.features[1:]])
    unknown = ContactMonitor(
        sets["model"], BenchConfig().stack, load_model(models / "contact_type.json"), foreign
    )
    d = unknown.step(stream[0])
    assert d.reason == MonitorReason.MODEL_UNAVAILABLE
    assert "inputs ['torque_sensor'] the monitor does not compute" in d.detail
    broken = monitor_for(sets, models)
    broken._contact.params[:5] = np.nan  # the first member's weights give no probability
    reasons = {broken.step(m).reason for m in stream}
    assert MonitorReason.CLASSIFIER_FAILURE in reasons
    assert broken.decision.action == Action.ZERO_G


def test_any_internal_error_falls_back_and_step_never_raises(sets, models, stream):
    monitor = monitor_for(sets, models)
    monitor.step(stream[0])

    def fail(*args):
        raise RuntimeError("solver exploded")

    monitor.stack.after_tick = fail  # the Python part of the stack's tick
    d = monitor.step(stream[1])
    assert d.reason == MonitorReason.INTERNAL_ERROR and "solver exploded" in d.detail
    monitor = monitor_for(sets, models)
    d = monitor.step(Measurement(0.0, np.zeros(2), np.zeros(3), np.zeros(3)))  # wrong shape
    assert d.reason == MonitorReason.OUT_OF_RANGE and "shapes" in d.detail


def test_the_step_does_not_grow_memory(sets, models, stream):
    monitor = monitor_for(sets, models)
    for m in stream[:200]:
        monitor.step(m)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for _ in range(3):
        for m in stream[200:600]:
            monitor.step(m)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert grown < 20_000  # bytes over 1200 ticks: nothing kept per tick


# --- replay of ROS 2 bags -----------------------------------------------------------------


def write_bag(path, stream, active, passive, topic="/joint_states", imu_topic="/imu"):
    """A ROS 2 bag of the stream: its joint states and, where it has them, the IMU's
    samples (each just before its joint state)."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        imu_schema = writer.register_msgdef("sensor_msgs/msg/Imu", IMU)
        for m in stream:
            ns = round(m.t * 1e9)
            stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
            if m.imu is not None:
                zero = {"x": 0.0, "y": 0.0, "z": 0.0}
                writer.write_message(
                    topic=imu_topic,
                    schema=imu_schema,
                    message={
                        "header": {"stamp": stamp, "frame_id": "imu"},
                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                        "orientation_covariance": [-1.0] + [0.0] * 8,
                        "angular_velocity": {**zero, "z": float(m.imu[2])},
                        "angular_velocity_covariance": [0.0] * 9,
                        "linear_acceleration": {
                            **zero,
                            "x": float(m.imu[0]),
                            "y": float(m.imu[1]),
                        },
                        "linear_acceleration_covariance": [0.0] * 9,
                    },
                    log_time=ns,
                    publish_time=ns,
                )
            writer.write_message(
                topic=topic,
                schema=schema,
                message={
                    "header": {"stamp": stamp},
                    "name": [*active, *passive],
                    "position": [*m.qa, *m.qp],
                    "velocity": [],
                    "effort": [*m.tau_a, 0.0, 0.0, 0.0],
                },
                log_time=ns + 1,  # logged after the IMU's sample of its tick
                publish_time=ns + 1,
            )
        writer.finish()


def test_a_ros2_bag_replays_like_the_parquet_log(sets, models, clamping_log, tmp_path):
    path, log = clamping_log
    ticks = list(parquet_measurements(path))
    names = (("base_1", "base_2", "base_3"), ("elbow_1", "elbow_2", "elbow_3"))
    bag = tmp_path / "run.mcap"
    write_bag(bag, ticks, *names)
    mapping = JointMapping("/joint_states", *names)
    read = list(mcap_measurements(bag, mapping))
    assert len(read) == len(ticks)
    np.testing.assert_array_equal(read[500].qp, ticks[500].qp)
    np.testing.assert_array_equal(read[500].imu, ticks[500].imu)  # the IMU's topic
    # seconds since the first message, from integer nanoseconds as the bench's clock counts
    assert read[0].t == 0.0 and [m.t for m in read] == [m.t for m in ticks]
    from_bag = replay(monitor_for(sets, models, EAGER), iter(read)).columns()
    assert same_decisions(from_bag, log.decisions)  # bit for bit, probabilities included
    for column in ("action", "reason", "chain", "p_clamping", "evidence", "F_ext_hat_x"):
        np.testing.assert_array_equal(from_bag[column], log.decisions[column], err_msg=column)
    with pytest.raises(ReplayError, match=r"no joint \['qa_1', 'qa_2', 'qa_3', 'qp_1'"):
        list(mcap_measurements(bag))
    with pytest.raises(ReplayError, match="no message on /robot/joints"):
        list(mcap_measurements(bag, replace(mapping, topic="/robot/joints")))


def test_monitor_replay_command(models, clamping_log, tmp_path, capsys):
    path, _ = clamping_log
    out = tmp_path / "replay"
    config = tmp_path / "eager.toml"
    config.write_text("[decision]\nt_low = 0.5\nt_high = 0.5\n")
    args = ["monitor", "replay", str(path), "--models", str(models), "--config", str(config)]
    assert main([*args, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "same decisions as recorded in clamping_chain1_decisions.parquet: yes" in text
    assert (out / "clamping_chain1_replay.png").read_bytes()[:4] == b"\x89PNG"
    assert len(pd.read_parquet(out / "clamping_chain1_replay.parquet")) == 2000
    assert main(["monitor", "replay", str(path), "--models", str(tmp_path)]) == 2
    assert "no model file; train one with prcontact train" in capsys.readouterr().err
    assert main(["monitor", "replay", str(tmp_path / "none.bag"), "--models", str(models)]) == 2
    assert "no such file" in capsys.readouterr().err


def _core_install(venv: Path) -> Path:
    """``pip install prcontact`` (uv's where it is: seconds, from its cache) into a new
    virtual environment; its Python."""
    python = venv / "bin" / "python"
    uv = shutil.which("uv", path=Path(sys.executable).parent) or shutil.which("uv")
    if uv is None:
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        pip = [str(python), "-m", "pip", "--disable-pip-version-check"]
        subprocess.run([*pip, "install", "--quiet", str(ROOT)], check=True, capture_output=True)
    else:
        pip = [uv, "pip", "--quiet"]
        subprocess.run([uv, "venv", "--quiet", "--python", sys.executable, str(venv)], check=True)
        install = [*pip, "install", "--python", str(python), str(ROOT)]
        subprocess.run(install, check=True, capture_output=True)
    listed = subprocess.run(
        [*pip, "list", "--python", str(python), "--format=freeze"]
        if uv
        else [*pip, "list", "--format=freeze"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.lower()
    for offline in ("pandas", "scikit-learn", "mujoco", "matplotlib"):
        assert f"\n{offline}==" not in f"\n{listed}", f"the core install pulled in {offline}"
    return python


@pytest.mark.slow
def test_the_core_install_alone_replays_a_log(models, clamping_log, tmp_path):
    """``pip install prcontact`` without extras (the robot side and the CLI, no pandas,
    scikit-learn, MuJoCo or matplotlib) and its kernels built (``make kernels``: here this
    checkout's build of the same sources) replays a log with the same decisions."""
    path, _ = clamping_log
    venv = tmp_path / "core"
    python = _core_install(venv)
    assert compiled.BUILT is not None, "the kernels are not built: run make kernels"
    package = subprocess.run(
        [str(python), "-c", "import prcontact, os; print(os.path.dirname(prcontact.__file__))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    shutil.copy(compiled.BUILT.__file__, package)
    config = tmp_path / "eager.toml"
    config.write_text("[decision]\nt_low = 0.5\nt_high = 0.5\n")
    done = subprocess.run(
        [
            str(venv / "bin" / "prcontact"),
            *("monitor", "replay", str(path), "--models", str(models)),
            *("--config", str(config), "--robot", str(IMES_TOML)),
            *("--stack", str(ROOT / "configs" / "stack.toml"), "--out", str(tmp_path / "out")),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "same decisions as recorded in clamping_chain1_decisions.parquet: yes" in done.stdout
    assert "no figure (matplotlib is not installed" in done.stdout
    assert (tmp_path / "out" / "clamping_chain1_replay.parquet").is_file()


def test_measurements_of_other_numeric_types_give_the_same_decisions(sets, models, stream):
    """float32, int or list inputs are converted, not compiled anew or refused; anything
    not numeric is a fault."""
    reference = monitor_for(sets, models)
    converted = monitor_for(sets, models)
    for k, m in enumerate(stream[:50]):
        kind = (list, lambda a: a.astype(np.float32), tuple)[k % 3]
        other = Measurement(m.t, kind(m.qa), kind(m.qp), kind(m.tau_a), kind(m.imu))
        a, b = reference.step(m), converted.step(other)
        assert b.reason not in FAULTS, b.detail
        assert a.action == b.action
    np.testing.assert_allclose(
        converted.decision.F_ext_hat, reference.decision.F_ext_hat, atol=1e-3
    )
    d = monitor_for(sets, models).step(
        Measurement("soon", stream[0].qa, stream[0].qp, stream[0].tau_a)
    )
    assert d.reason == MonitorReason.NON_FINITE and "not numeric" in d.detail


@pytest.mark.parametrize("stack", ["stack.toml", "stack_without_imu.toml"])
def test_a_non_finite_observer_state_falls_back(sets, models, stream, stack):
    bench = replace(BenchConfig(), stack=load_stack(ROOT / "configs" / stack))
    monitor = monitor_for(sets, models, bench=bench)
    for m in stream[:3]:
        monitor.step(m)
    # the observer's state corrupted: the IMU fusion's filter, or the momentum observer's
    state = "_ekf_state" if bench.stack.observer.kind == "imu" else "_p_hat"
    getattr(monitor.stack, state)[:] = np.nan
    d = monitor.step(stream[3])
    assert d.reason == MonitorReason.NON_FINITE and "observer" in d.detail


def test_the_stack_moves_to_the_set_point_the_monitor_reports(clamping_log, sets, models):
    _, log = clamping_log
    decided = log.decisions[log.decisions["reason"] == MonitorReason.DECIDED].iloc[0]
    monitor = monitor_for(sets, models, EAGER)
    ticks = iter(parquet_measurements(clamping_log[0]))
    for m in ticks:
        d = monitor.step(m)
        if d.reason == MonitorReason.DECIDED:
            break
    monitor.step(next(ticks))  # the next tick starts the reaction
    goal = monitor.stack.trajectory.x_goal
    np.testing.assert_array_equal(goal, d.setpoint)
    np.testing.assert_array_equal(
        goal, decided[["setpoint_x", "setpoint_y", "setpoint_phi"]].to_numpy(dtype=float)
    )


# --- the kernels built ahead of time --------------------------------------------------------


def replay_in_a_process(models, clamping_log, tmp_path, env: dict, script: str = ""):
    """``prcontact monitor replay`` of the clamping run in a fresh process; then
    ``script`` (which sees the ``sys`` module) in the same process."""
    config = tmp_path / "eager.toml"
    config.write_text("[decision]\nt_low = 0.5\nt_high = 0.5\n")
    args = [
        *("monitor", "replay", str(clamping_log[0]), "--models", str(models)),
        *("--config", str(config), "--robot", str(IMES_TOML)),
        *("--stack", str(ROOT / "configs" / "stack.toml"), "--out", str(tmp_path / "out")),
    ]
    code = (
        "import sys\nfrom prcontact.cli import main\n"
        f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n{script}"
    )
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, **env},
    )


def test_the_built_kernels_decide_bit_for_bit_as_numbas_jit(models, clamping_log, tmp_path):
    """The log was recorded by this process, with the built kernels; a process on numba's
    JIT replays it with the same decisions, probabilities and torques."""
    assert compiled.BUILT is not None, (
        "the kernels are not built for these sources: run make kernels "
        "(PRCONTACT_JIT=1 python -m prcontact.compiled)"
    )
    done = replay_in_a_process(
        models, clamping_log, tmp_path, {"PRCONTACT_JIT": "1"}, "print('numba' in sys.modules)"
    )
    assert done.returncode == 0, done.stderr
    assert "same decisions as recorded in clamping_chain1_decisions.parquet: yes" in done.stdout
    assert done.stdout.strip().endswith("True")  # it did run on the JIT


def test_a_monitor_with_the_built_kernels_never_imports_numba(models, clamping_log, tmp_path):
    assert compiled.BUILT is not None, "the kernels are not built: run make kernels"
    done = replay_in_a_process(
        models,
        clamping_log,
        tmp_path,
        {"PRCONTACT_JIT": "0"},
        "print(sorted({'numba', 'llvmlite'} & set(sys.modules)))",
    )
    assert done.returncode == 0, done.stderr
    assert "same decisions as recorded" in done.stdout and ": yes" in done.stdout
    assert done.stdout.strip().endswith("[]")


def test_a_stale_build_is_not_used(tmp_path, monkeypatch):
    """The build's name holds the sources' hash: another source is another name."""
    before = compiled.source_hash()
    copy = tmp_path / "prcontact"
    for name in compiled.SOURCES:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        (copy / name).write_bytes((compiled.PACKAGE / name).read_bytes())
    monkeypatch.setattr(compiled, "PACKAGE", copy)
    assert compiled.source_hash() == before
    kernels = copy / "control" / "kernels.py"
    kernels.write_text(kernels.read_text() + "\n# a change\n")
    assert compiled.source_hash() != before


def test_numbas_cache_is_one_folder_per_build_of_the_sources(tmp_path, monkeypatch):
    """numba checks a cached kernel against its own file only: a kernel calling another
    file's would keep the old callee, so another source is another cache folder."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    compiled._jit_cache.cache_clear()
    try:
        assert compiled._jit_cache() == tmp_path / f"numba-{compiled.source_hash()}"
    finally:
        compiled._jit_cache.cache_clear()


def test_kernel_inputs_of_the_wrong_kind_raise_instead_of_crashing(sets):
    """The built kernels do not check their arguments: the Python side does."""
    rt = RobotStack(sets["model"], BenchConfig().stack).model
    with pytest.raises(ValueError, match="qa must be 3 numbers, got shape"):
        rt.forward_kinematics([0.1, 0.2])
    with pytest.raises(ValueError, match="x must be 3 numbers"):
        rt.update_jacobians("pose")
    rt.update_jacobians(np.zeros(3))
    with pytest.raises(TypeError, match=r"out must be a writable float64 array .* int64"):
        rt.actuator_torques(np.ones(3), np.zeros(3, dtype=np.int64))
    out = np.zeros(3)
    rt.actuator_torques([1, 2, 3], out)  # integers are converted
    np.testing.assert_allclose(out, rt.J_x_qa.T @ [1.0, 2.0, 3.0], rtol=1e-14)


def test_the_reproduction_says_whether_the_shipped_file_is_its_recommendation(tmp_path):
    from prcontact.pipeline.reproduce import check_shipped

    shipped = ROOT / "configs" / "monitor.toml"
    compare_dir = tmp_path / "compare"
    compare_dir.mkdir()
    text = shipped.read_text()
    (compare_dir / "monitor.toml").write_text(text)
    assert check_shipped(compare_dir, shipped) == []
    assert json.loads((compare_dir / "shipped.json").read_text())["differences"] == []
    # a recommendation that waits longer: the warning names the key and both values
    default = MonitorConfig().decision.deadline
    (compare_dir / "monitor.toml").write_text(
        re.sub(r"(?m)^deadline = .*$", "deadline = 0.25", text)
    )
    (warning,) = check_shipped(compare_dir, shipped)
    assert f"decision.deadline: {default!r} != 0.25" in warning
    (compare_dir / "monitor.toml").unlink()
    assert "no admissible point" in check_shipped(compare_dir, shipped)[0]
