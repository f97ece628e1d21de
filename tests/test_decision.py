"""Policy objects, sequential decisions, conformal sets, Learn-then-Test, time-course features."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.special import expit

from prcontact.learn.classifiers import contact_type_classifier
from prcontact.learn.features import InputFeatures, add_time_course
from prcontact.learn.model_file import model_inputs, save_model
from prcontact.monitor.networks import CONTACT_INPUTS, RATES, load_model
from prcontact.monitor.policy import ThresholdPolicy
from prcontact.robot import load_robot
from prcontact.safety.certify import certify, conformal_p_values
from prcontact.safety.decision import (
    ConformalPolicy,
    SequentialPolicy,
    outcome_rates,
    predict_action,
)
from prcontact.safety.fronts import THRESHOLDS, policy_points
from prcontact.safety.operating_points import paper_ratios
from prcontact.safety.per_contact import DEADLINE, contact_decisions, sequential_summary
from test_policies import synthetic

from conftest import IMES_TOML


def test_policy_objects_agree_with_the_fronts():
    predictions, danger = synthetic(n=2500, seed=21)
    predictions["t_since_detection"] = np.random.default_rng(0).uniform(0, 0.3, len(predictions))
    points = policy_points(predictions, danger)
    pooled = points[points.configuration == "all"].set_index(["method", "t_low", "t_high"])
    rng = np.random.default_rng(22)
    for method, evidence in (("class_wise", False), ("temporal_class_wise", True)):
        for _ in range(10):
            t_low, t_high = 1.0 - rng.choice(THRESHOLDS), rng.choice(THRESHOLDS)
            policy = ThresholdPolicy(t_low, t_high, evidence=evidence)
            rates = outcome_rates(predict_action(policy, predictions), predictions, danger)
            row = pooled.loc[(method, t_low, t_high)]
            for key, value in rates.items():
                assert value == pytest.approx(row[key], abs=1e-12), (method, key)


def test_threshold_policy_actions_and_its_errors():
    X = pd.DataFrame(
        {
            "p_clamping": [0.05, 0.5, 0.97, np.nan],
            "p_chain_0": [0.2, 0.2, 0.1, 0.3],
            "p_chain_1": [0.3, 0.3, 0.8, 0.3],
            "p_chain_2": [0.5, 0.5, 0.1, 0.4],
            "t_since_detection": [0.0, 0.01, 0.02, 0.03],
            "ensemble_std": [0.0, 0.0, 0.3, 0.0],
        }
    )
    actions = predict_action(ThresholdPolicy(0.1, 0.9), X)
    assert actions["action"].tolist() == [
        "retraction",
        "fallback",
        "structure_opening",
        "fallback",  # NaN falls back
    ]
    assert actions["chain"].tolist() == [-1, -1, 1, -1]  # 0-based, -1 for none
    np.testing.assert_allclose(actions["waited"], X["t_since_detection"])
    gated = predict_action(ThresholdPolicy(0.1, 0.9, gates=(("ensemble_std", 0.2),)), X)
    assert gated["action"].iloc[2] == "fallback"
    with pytest.raises(ValueError, match=r"0 <= t_low <= 0\.5 <= t_high <= 1"):
        ThresholdPolicy(0.6, 0.9)


def test_sequential_policy_takes_the_first_reaction_or_falls_back_at_the_deadline():
    X = pd.DataFrame(
        {
            "event_id": [0, 0, 0, 1, 1, 1, 2],
            "t_since_detection": [0.0, 0.02, 0.05, 0.0, 0.05, 0.2, 0.0],
            "p_clamping": [0.6, 0.99, 0.01, 0.6, 0.6, 0.99, 0.02],
            "p_chain_0": 0.8,
            "p_chain_1": 0.1,
            "p_chain_2": 0.1,
        },
        index=[10, 11, 12, 13, 14, 15, 16],
    )
    decided = SequentialPolicy(ThresholdPolicy(0.1, 0.9), deadline=0.1).predict_action(X)
    assert decided.loc[0, "action"] == "structure_opening" and decided.loc[0, "chain"] == 0
    assert decided.loc[0, "waited"] == 0.02 and decided.loc[0, "sample"] == 11
    # event 1 becomes certain only after the deadline: the fallback at the deadline, judged
    # at its last tick in time
    assert decided.loc[1, "action"] == "fallback" and decided.loc[1, "waited"] == 0.1
    assert decided.loc[1, "sample"] == 14
    assert decided.loc[2, "action"] == "retraction" and decided.loc[2, "waited"] == 0.0


def test_conformal_p_values_cover_each_class_at_its_level():
    rng = np.random.default_rng(31)

    def draw(n):
        clamping = rng.uniform(size=n) < 0.3
        z = np.where(clamping, 1.5, -1.0) + rng.normal(0, 1.5, n)
        return pd.DataFrame(
            {"p_clamping": expit(z), "contact_type": np.where(clamping, "clamping", "collision")}
        )

    calibration, test = draw(4000), draw(20000)
    p = conformal_p_values(calibration, test, "p_clamping")
    assert p.shape == (len(test), 2) and (p > 0).all() and (p <= 1).all()
    # the same numbers as crepes' Mondrian conformal classifier without smoothing, with
    # ties between calibration and test scores as rounded probabilities give them
    from crepes import ConformalClassifier

    rounded = calibration.assign(p_clamping=calibration["p_clamping"].round(2))
    rounded.loc[::500, "p_clamping"] = np.nan  # a NaN score is never at least as high
    y_cal = (rounded["contact_type"] == "clamping").to_numpy().astype(int)
    p_cal = rounded["p_clamping"].to_numpy()
    reference = ConformalClassifier().fit(np.where(y_cal == 1, 1 - p_cal, p_cal), bins=y_cal)
    tied = test.iloc[:2000].assign(p_clamping=test["p_clamping"].iloc[:2000].round(2))
    mine = conformal_p_values(rounded, tied, "p_clamping")
    scores = np.column_stack([tied["p_clamping"], 1 - tied["p_clamping"]])
    for c in (0, 1):
        expected = reference.predict_p(scores, np.full(len(tied), c), smoothing=False)[:, c]
        np.testing.assert_array_equal(mine[:, c], expected)
    truth = (test["contact_type"] == "clamping").to_numpy().astype(int)
    for c in (0, 1):
        for epsilon in (0.05, 0.2):
            missed = np.mean(p[truth == c, c] < epsilon)  # the true class left out
            assert missed <= epsilon + 0.015, (c, epsilon, missed)
            assert missed >= epsilon - 0.03  # and not far more conservative
    # read as decisions: the more a class is allowed to be missed, the more it reacts
    X = test.assign(
        conformal_p_collision=p[:, 0],
        conformal_p_clamping=p[:, 1],
        p_chain_0=1.0,
        p_chain_1=0.0,
        p_chain_2=0.0,
        t_since_detection=0.0,
    )
    strict = predict_action(ConformalPolicy(0.01, 0.01), X)["action"]
    loose = predict_action(ConformalPolicy(0.3, 0.3), X)["action"]
    assert (strict == "fallback").mean() > (loose == "fallback").mean()
    with pytest.raises(ValueError, match="both contact types"):
        conformal_p_values(calibration.assign(contact_type="collision"), test, "p_clamping")


def test_learn_then_test_certifies_only_what_the_data_support():
    predictions, danger = synthetic(n=20000, seed=41)
    calibration, test = predictions.iloc[:10000], predictions.iloc[10000:]
    point = certify(calibration, danger, "p_clamping", eps=0.05, delta=0.1)
    assert point is not None
    t_low, t_high = point
    rates = outcome_rates(
        predict_action(ThresholdPolicy(t_low, t_high), test.reset_index(drop=True)),
        test.reset_index(drop=True),
        danger,
    )
    assert rates["R_danger"] <= 0.05  # exchangeable data: the bound holds
    assert rates["R_opt"] > 0.05
    # 200 samples cannot certify a 0.1 % budget at 90 % confidence
    assert certify(calibration.iloc[:200], danger, "p_clamping", eps=0.001, delta=0.1) is None


def test_paper_ratios_count_each_group():
    # eleven samples at t_low = 0.3, t_high = 0.7 (retract below 0.3, open the most
    # probable chain above 0.7); the group comes from the class p > 0.5:
    # FCA (clamping called collision): 0 retracts, harmful (DFCR); 1 and 3 retract,
    #   harmless (LDFCR); 2 (0.4) falls back (SFR)
    # FCB (collision called clamping): 4 opens chain 0, harmful (DFCR); 5 (0.6) falls back
    # WC (clamping called clamping of the wrong chain): 6 opens chain 2, harmless (LDFCR)
    # correct clamping: 7 opens its chain 1, harmless; 8 (0.65) falls back
    # correct collision: 9 retracts, but the table judges that harmful (DFCR); 10 (0.45)
    #   falls back
    predictions = pd.DataFrame(
        {
            "sample": np.arange(100, 111),
            "event_id": np.arange(11),
            "configuration": "a",
            "t_since_detection": 0.0,
            "contact_type": ["clamping"] * 4
            + ["collision"] * 2
            + ["clamping"] * 3
            + ["collision"] * 2,
            "chain": [0, 1, 2, 0, -1, -1, 0, 1, 2, -1, -1],
            "p_clamping": [0.1, 0.2, 0.4, 0.05, 0.9, 0.6, 0.8, 0.95, 0.65, 0.02, 0.45],
            "p_chain_0": [0.6, 0.2, 0.2, 0.2, 0.7, 0.2, 0.1, 0.1, 0.1, 0.4, 0.4],
            "p_chain_1": [0.2, 0.6, 0.2, 0.2, 0.2, 0.7, 0.2, 0.8, 0.1, 0.3, 0.3],
            "p_chain_2": [0.2, 0.2, 0.6, 0.6, 0.1, 0.1, 0.7, 0.1, 0.8, 0.3, 0.3],
        },
        index=np.arange(50, 61),  # any index: the ratios follow the rows
    )
    columns = ["retraction", "structure_opening_1", "structure_opening_2", "structure_opening_3"]
    danger = pd.DataFrame(False, index=np.arange(100, 111), columns=columns)
    danger.loc[100, "retraction"] = True  # sample 0
    danger.loc[104, "structure_opening_1"] = True  # sample 4
    danger.loc[109, "retraction"] = True  # sample 9
    # harmful only for reactions not chosen: must not count
    danger.loc[101, "structure_opening_2"] = True
    danger.loc[106, "structure_opening_1"] = True
    danger.loc[107, "retraction"] = True
    ratios = paper_ratios(ThresholdPolicy(0.3, 0.7), predictions, danger)
    expected = {
        "FCA": (4, 1 / 4, 2 / 4, 1 / 4),
        "FCB": (2, 1 / 2, 0.0, 1 / 2),
        "WC": (1, 0.0, 1.0, 0.0),
        "correct_clamping": (2, 0.0, 0.0, 1 / 2),
        "correct_collision": (2, 1 / 2, 0.0, 1 / 2),
    }
    for group, (n, dfcr, ldfcr, sfr) in expected.items():
        got = [ratios[f"{group}_{k}"] for k in ("n", "DFCR", "LDFCR", "SFR")]
        assert got == pytest.approx([n, dfcr, ldfcr, sfr], abs=1e-12), group
    # p_th = 0.5 reacts on every sample: the fallbacks 2, 5, 8 and 10 react now; 2
    # retracts (LDFCR), 5 opens chain 1 (LDFCR), 8 opens its chain 2, 10 retracts
    ratios = paper_ratios(ThresholdPolicy(0.5, 0.5), predictions, danger)
    assert [ratios[f"FCA_{k}"] for k in ("DFCR", "LDFCR", "SFR")] == [1 / 4, 3 / 4, 0.0]
    assert [ratios[f"FCB_{k}"] for k in ("DFCR", "LDFCR", "SFR")] == [1 / 2, 1 / 2, 0.0]
    assert ratios["correct_clamping_SFR"] == 0.0 and ratios["correct_collision_SFR"] == 0.0
    # never reacting: every group falls back
    strict = paper_ratios(ThresholdPolicy(0.0, 1.0), predictions, danger)
    for group in expected:
        assert strict[f"{group}_SFR"] == 1.0 and strict[f"{group}_DFCR"] == 0.0
    # a group with no sample is NaN, not 0
    alone = paper_ratios(ThresholdPolicy(0.3, 0.7), predictions.iloc[:4], danger)
    assert alone["FCB_n"] == 0 and np.isnan(alone["FCB_DFCR"]) and alone["FCA_n"] == 4


def event_logs(n_events=6, n=200, seed=0):
    rng = np.random.default_rng(seed)
    frames = []
    for e in range(n_events):
        t = np.arange(n) * 1e-3
        clamping = e % 2 == 0
        frames.append(
            pd.DataFrame(
                {
                    "event_id": e,
                    "t": t,
                    "F_ext_hat_x": (200.0 if clamping else 20.0) * t + rng.normal(0, 0.5, n),
                    "F_ext_hat_y": rng.normal(0, 0.5, n),
                    "F_ext_hat_phi": rng.normal(0, 0.05, n),
                    "qp_1": 2.0 - (0.5 if clamping else 0.0) * t,
                    "qp_2": 2.1 + 0.0 * t,
                    "qp_3": 2.2 + 0.1 * t,
                    **{f"qa_{i}": 0.45 + 0.0 * t for i in (1, 2, 3)},
                    **{f"x_hat_{a}": rng.normal(0, 1e-3, n) for a in ("x", "y", "phi")},
                    "contact_type": "clamping" if clamping else "collision",
                    "configuration": "a" if e < 4 else "b",
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def test_time_course_rates_are_causal_window_differences():
    logs = event_logs()
    shuffled = logs.sample(frac=1.0, random_state=0)  # any row order, same rates
    rates = add_time_course(shuffled, window=0.05).loc[logs.index]
    assert list(rates.index) == list(logs.index)
    event = rates[rates.event_id == 0]
    # a ramp's rate once the window is full; zero at the log's first sample
    np.testing.assert_allclose(event["dqp_1_dt"].to_numpy()[60:], -0.5, atol=1e-9)
    np.testing.assert_allclose(event["dqp_3_dt"].to_numpy()[60:], 0.1, atol=1e-9)
    assert event["dqp_1_dt"].iloc[0] == 0.0
    # causal: changing the future of a log leaves the past alone
    changed = logs.copy()
    changed.loc[(changed.event_id == 0) & (changed.t > 0.1), "qp_1"] += 1.0
    after = add_time_course(changed, window=0.05)
    early = (logs.event_id == 0) & (logs.t <= 0.1)
    pd.testing.assert_frame_equal(after.loc[early, list(RATES)], rates.loc[early, list(RATES)])
    with pytest.raises(ValueError, match="qp_2"):
        add_time_course(logs.drop(columns="qp_2"))
    with pytest.raises(ValueError, match="> 0 s"):
        add_time_course(logs, window=0.0)


def test_time_course_model_file_round_trip(tmp_path):
    robot = load_robot(IMES_TOML, "model")
    logs = add_time_course(event_logs(n_events=8))
    y = (logs["contact_type"] == "clamping").to_numpy().astype(int)
    pipe = contact_type_classifier(hidden=(5,), max_iter=200, time_course=True, robot=robot)
    pipe.fit(logs, y)
    assert pipe.score(logs, y) > 0.9  # the rates separate the classes
    path = save_model(tmp_path / "m.json", pipe, "contact_type", {"note": "test"})
    model = load_model(path)
    assert model.features == list(CONTACT_INPUTS["time_course"])
    np.testing.assert_allclose(
        model.predict_proba_features(model_inputs(model, logs, robot)),
        pipe.predict_proba(logs),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="add_time_course first"):
        InputFeatures(CONTACT_INPUTS["time_course"], robot).fit(event_logs())


def test_a_contact_without_a_sample_in_time_falls_back_at_the_deadline():
    X = pd.DataFrame(
        {
            "event_id": [0, 0, 1, 1],
            "t_since_detection": [0.0, 0.05, 0.15, 0.2],
            "p_clamping": [0.01, 0.01, 0.01, 0.01],
            "p_chain_0": 1.0,
            "p_chain_1": 0.0,
            "p_chain_2": 0.0,
        }
    )
    decided = SequentialPolicy(ThresholdPolicy(0.1, 0.9), deadline=0.1).predict_action(X)
    assert list(decided.index) == [0, 1]
    assert decided.loc[0, "action"] == "retraction"
    assert decided.loc[1, "action"] == "fallback" and decided.loc[1, "waited"] == 0.1
    # a tick at the deadline, off by rounding, is still in time
    X.loc[2, "t_since_detection"] = 0.10000000000000009
    again = SequentialPolicy(ThresholdPolicy(0.1, 0.9), deadline=0.1).predict_action(X)
    assert again.loc[1, "action"] == "retraction"


def test_contact_decisions_are_the_rows_behind_the_per_contact_rates():
    predictions, danger = synthetic(n=2000, seed=4)
    rng = np.random.default_rng(5)
    predictions["t_since_detection"] = rng.integers(0, 150, len(predictions)) / 1000.0
    policy = ThresholdPolicy(0.2, 0.8, evidence=True)
    # every sample's retraction frees in 10 ms, an opening in 20 ms, zero-g never
    releases = pd.DataFrame(
        {
            "retraction": 0.01,
            "zero_g": np.nan,
            **{f"structure_opening_{k}": 0.02 for k in (1, 2, 3)},
        },
        index=predictions["sample"].to_numpy(),
    )
    table = contact_decisions(policy, predictions, {"harm": danger, "other": ~danger}, releases)
    assert sorted(table["event_id"]) == sorted(predictions["event_id"].unique())
    # the fallback runs the retraction
    ran = np.where(table["reaction"] == "", "retraction", table["reaction"])
    assert (table["ran"] == ran).all()
    assert (table["t_free"] == np.where(ran == "retraction", 0.01, 0.02)).all()
    rates = sequential_summary(policy, predictions, danger, DEADLINE)
    shares = table["outcome_harm"].value_counts(normalize=True)
    for outcome, key in (
        ("optimal", "E_opt"),
        ("dangerous", "E_danger"),
        ("less dangerous", "E_ldanger"),
        ("fallback", "E_fb"),
    ):
        assert shares.get(outcome, 0.0) == pytest.approx(rates[key], abs=1e-12), outcome
    # the reaction is named as the danger tables' columns, empty for the fallback
    opened = table["action"] == "structure_opening"
    assert (
        table.loc[opened, "reaction"]
        == "structure_opening_" + (table.loc[opened, "chain"] + 1).astype(str)  # 0-based
    ).all()
    assert (table.loc[table["action"] == "fallback", "reaction"] == "").all()
    assert (table["waited"] <= DEADLINE + 1e-9).all()
    # a reaction dangerous by one table is not by its complement
    dangerous = table["outcome_harm"] == "dangerous"
    assert not (table.loc[dangerous, "outcome_other"] == "dangerous").any()
