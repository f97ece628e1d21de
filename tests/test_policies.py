"""Decision policies: fronts, the temperature-scaling self-check, class-wise thresholds."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.special import expit

from prcontact.monitor.networks import TICK_STATE
from prcontact.pipeline.compare import compare
from prcontact.safety.budgets import DEFINITIONS
from prcontact.safety.fronts import (
    THRESHOLDS,
    best_at,
    exact_threshold_front,
    front,
    policy_points,
    reaction_outcomes,
    temperature_self_check,
)
from prcontact.safety.per_contact import DEADLINE, monitor_thresholds, oracle_summary


def synthetic(n=3000, seed=0):
    """Held-out predictions of two configurations and a danger table."""
    rng = np.random.default_rng(seed)
    clamping = rng.uniform(size=n) < 0.4
    z = np.where(clamping, 1.0, -1.2) + rng.normal(0, 1.5, n)  # logit of p(clamping)
    chain = np.where(clamping, rng.integers(0, 3, n), -1)
    p_chain = rng.dirichlet([1, 1, 1], n)
    p_chain[clamping, chain[clamping]] += 1.0
    p_chain /= p_chain.sum(axis=1, keepdims=True)
    configuration = np.where(rng.uniform(size=n) < 0.5, "a", "b")
    temperature = np.where(configuration == "a", 1.7, 0.6)  # a different one per config
    predictions = pd.DataFrame(
        {
            "sample": np.arange(n),
            "event_id": rng.integers(0, 60, n),
            "configuration": configuration,
            "t_since_detection": 0.0,
            "contact_type": np.where(clamping, "clamping", "collision"),
            "chain": chain,
            "p_clamping": expit(z),
            "p_clamping_temperature": expit(z / temperature),
            **{f"p_chain_{j}": p_chain[:, j] for j in range(3)},
            # the tick state the outcome policy learns from (no law in it here)
            **{c: rng.normal(0.0, 1.0, n) for c in TICK_STATE[1:]},
        }
    )
    danger = pd.DataFrame(
        rng.uniform(size=(n, 4)) < 0.5,
        columns=[
            "retraction",
            "structure_opening_1",
            "structure_opening_2",
            "structure_opening_3",
        ],
    )
    # as the paper's labels: the reaction of the true class (and chain) is never dangerous
    danger.loc[~clamping, "retraction"] = False
    for j in range(3):
        danger.loc[clamping & (chain == j), f"structure_opening_{j + 1}"] = False
    return predictions, danger


DANGER_COLUMNS = [
    "retraction",
    "structure_opening_1",
    "structure_opening_2",
    "structure_opening_3",
]


def hand_case():
    """Eight samples (one event each) of two configurations, worked out by hand.

    Sample: truth, p(clamping), most probable chain -> what reacting does:

    - 0 (a): collision, 0.05 -> retraction, right and harmless: optimal
    - 1 (a): collision, 0.3 -> retraction, right but harmful (the table judges correct
      reactions too): dangerous
    - 2 (a): clamping of chain 0, 0.95, chain 0 -> opening 1, right: optimal
    - 3 (a): clamping of chain 1, 0.7, chain 2 -> opening 3 (wrong chain), dangerous
    - 4 (b): clamping of chain 2, 0.2 -> retraction (FCA), harmless: less dangerous
    - 5 (b): collision, 0.92, chain 1 -> opening 2 (FCB), dangerous
    - 6 (b): collision, 0.5 -> not above 0.5: retraction, right: optimal (but no
      threshold in [0.5, 1] ever reacts on it)
    - 7 (b): clamping of chain 0, 0.85, chain 1 -> opening 2 (wrong chain), harmless:
      less dangerous

    The ``sample`` ids (10-17) differ from the row positions, as the danger table's index.
    """
    p_chain = [  # rows: samples; the most probable chain as above
        [1 / 3, 1 / 3, 1 / 3],
        [1 / 3, 1 / 3, 1 / 3],
        [0.8, 0.1, 0.1],
        [0.1, 0.2, 0.7],
        [0.3, 0.3, 0.4],
        [0.2, 0.6, 0.2],
        [1 / 3, 1 / 3, 1 / 3],
        [0.3, 0.6, 0.1],
    ]
    predictions = pd.DataFrame(
        {
            "sample": np.arange(10, 18),
            "event_id": np.arange(8),
            "configuration": ["a"] * 4 + ["b"] * 4,
            "t_since_detection": 0.0,
            "contact_type": [
                "collision",
                "collision",
                "clamping",
                "clamping",
                "clamping",
                "collision",
                "collision",
                "clamping",
            ],
            "chain": [-1, -1, 0, 1, 2, -1, -1, 0],
            "p_clamping": [0.05, 0.3, 0.95, 0.7, 0.2, 0.92, 0.5, 0.85],
            **{f"p_chain_{j}": [row[j] for row in p_chain] for j in range(3)},
        }
    )
    danger = pd.DataFrame(False, index=np.arange(10, 18), columns=DANGER_COLUMNS)
    danger.loc[11, "retraction"] = True  # sample 1: the right reaction harms
    danger.loc[13, "structure_opening_3"] = True  # sample 3
    danger.loc[15, "structure_opening_2"] = True  # sample 5
    # dangerous only for reactions that p_clamping never picks: must not count
    danger.loc[10, "structure_opening_1"] = True
    danger.loc[14, ["structure_opening_1", "structure_opening_2", "structure_opening_3"]] = True
    danger.loc[17, "structure_opening_1"] = True
    return predictions, danger


def test_operating_points_count_each_outcome_as_worked_out_by_hand():
    predictions, danger = hand_case()
    points = policy_points(predictions, danger, thresholds=np.array([0.6, 0.9]))

    def rates(method, config, t_low, t_high):
        row = points[
            (points.method == method)
            & (points.configuration == config)
            & np.isclose(points.t_low, t_low)
            & np.isclose(points.t_high, t_high)
        ]
        assert len(row) == 1, (method, config, t_low, t_high)
        return row[["R_opt", "R_danger", "R_ldanger", "R_fb"]].iloc[0].tolist()

    # p_th = 0.6 retracts below 0.4 (0, 1, 4) and opens above 0.6 (2, 3, 5, 7); 6 falls
    # back: optimal 0, 2; dangerous 1, 3, 5; less dangerous 4, 7
    assert rates("baseline", "all", 0.4, 0.6) == [2 / 8, 3 / 8, 2 / 8, 1 / 8]
    # per configuration: a = {0, 2 optimal; 1, 3 dangerous}; b = {5 dangerous; 4, 7 less
    # dangerous; 6 falls back}
    assert rates("baseline", "a", 0.4, 0.6) == [0.5, 0.5, 0.0, 0.0]
    assert rates("baseline", "b", 0.4, 0.6) == [0.0, 0.25, 0.5, 0.25]
    # worst: each rate's worst configuration, not one configuration's rates
    assert rates("baseline", "worst", 0.4, 0.6) == [0.0, 0.5, 0.5, 0.25]
    # p_th = 0.9 reacts only on 0 (optimal), 2 (optimal) and 5 (dangerous)
    assert rates("baseline", "all", 0.1, 0.9) == [2 / 8, 1 / 8, 0.0, 5 / 8]
    # class-wise, retract below 0.4, open above 0.9: 0, 2 optimal; 1, 5 dangerous; 4 less
    # dangerous; 3, 6, 7 fall back
    assert rates("class_wise", "all", 0.4, 0.9) == [2 / 8, 2 / 8, 1 / 8, 3 / 8]
    # retract below 0.1, open above 0.6: 0, 2 optimal; 3, 5 dangerous; 7 less dangerous
    assert rates("class_wise", "all", 0.1, 0.6) == [2 / 8, 2 / 8, 1 / 8, 3 / 8]
    assert rates("class_wise", "b", 0.1, 0.6) == [0.0, 0.25, 0.25, 0.5]
    # one sample per event: the evidence is the sample's own probability
    assert rates("temporal_class_wise", "all", 0.4, 0.9) == [2 / 8, 2 / 8, 1 / 8, 3 / 8]
    # R_kept: optimal kept over the optimal available (0, 2 and 6 classified right and
    # harmless): 2 of 3
    kept = points[(points.method == "baseline") & (points.configuration == "all")]
    assert kept.loc[np.isclose(kept.t_high, 0.6), "R_kept"].item() == pytest.approx(2 / 3)


def test_fallbacks_only_grow_with_the_threshold():
    predictions, danger = synthetic()
    points = policy_points(predictions, danger)
    baseline = points[(points.method == "baseline") & (points.configuration == "all")]
    assert len(baseline) == len(THRESHOLDS)
    assert np.all(np.diff(baseline.sort_values("t_high")["R_fb"].to_numpy()) >= 0)
    # p_th = 1.0 never reacts
    assert baseline.loc[baseline.t_high == 1.0, "R_fb"].item() == 1.0


def test_temperature_scaling_keeps_every_configurations_front():
    predictions, danger = synthetic()
    check = temperature_self_check(predictions, danger)
    assert set(check) == {"a", "b"}
    for config in check.values():
        assert config["max_gap"] < 1e-12
    # while a reordering of the confidences would move it
    shuffled = predictions.assign(
        p_clamping_temperature=np.random.default_rng(1).permutation(
            predictions["p_clamping"].to_numpy()
        )
    )
    assert max(c["max_gap"] for c in temperature_self_check(shuffled, danger).values()) > 1e-3


def test_class_wise_thresholds_never_do_worse_than_one_threshold():
    predictions, danger = synthetic()
    points = policy_points(predictions, danger)
    for config in ("a", "b", "all"):
        sel = points[points.configuration == config]
        baseline = front(sel[sel.method == "baseline"])
        class_wise = sel[sel.method == "class_wise"]
        for _, point in baseline.iterrows():  # the family contains the single threshold
            better = class_wise[
                (class_wise.R_danger <= point.R_danger + 1e-12)
                & (class_wise.R_opt >= point.R_opt - 1e-12)
            ]
            assert not better.empty


def test_front_and_budget():
    points = pd.DataFrame(
        {
            "R_danger": [0.0, 0.01, 0.01, 0.02, 0.005],
            "R_opt": [0.1, 0.3, 0.2, 0.25, 0.05],
            "t_low": 0.0,
            "t_high": 1.0,
        }
    )
    f = front(points)
    assert f["R_danger"].tolist() == [0.0, 0.01] and f["R_opt"].tolist() == [0.1, 0.3]
    assert best_at(points, 0.01)["R_opt"] == 0.3
    assert best_at(points, 0.001)["R_opt"] == 0.1
    assert best_at(points.iloc[1:4], 0.001) is None
    outcomes = pd.DataFrame(
        {
            "optimal": [True, False, True],
            "dangerous": [False, True, False],
            "less_dangerous": False,
            "configuration": "a",
        }
    )
    exact = exact_threshold_front(np.array([0.9, 0.8, 0.7]), outcomes)
    np.testing.assert_allclose(exact, [[0.0, 1 / 3], [1 / 3, 2 / 3]])


def write_releases(evaluation, danger):
    """A release table for the evaluation directory: random release times per sample,
    every sample at the detection instant."""
    rng = np.random.default_rng(1)
    releases = pd.DataFrame(
        rng.uniform(0.0, 0.4, size=(len(danger), 5)),
        columns=[*danger.columns, "zero_g"],
    ).assign(instant=0.0)
    releases.reset_index(names="sample").to_parquet(evaluation / "release.parquet")


def check_monitor_settings(result, out):
    """The monitor's settings: classified at detection only, so the deadline is 0."""
    chosen = result.recommended
    assert chosen["deadline"] == 0.0 and chosen["fallback"] in ("retraction", "zero_g")
    text = (out / "monitor.toml").read_text()
    assert "deadline = 0.0" in text and f'fallback = "{chosen["fallback"]}"' in text
    decisions = pd.read_parquet(out / "decisions.parquet")
    assert decisions["t_free"].notna().all()
    # the outcome policy: its model for the monitor, its prices scored held out
    from prcontact.monitor.config import load_monitor_config
    from prcontact.monitor.networks import load_model
    from prcontact.safety.per_contact import OUTCOME_PRICES

    assert load_model(out / "outcome_model.json").kind == "outcome"
    prices = pd.read_parquet(out / "monitor_outcome.parquet")
    # every price at every deadline and fallback the thresholds are tuned over
    monitor = pd.read_parquet(out / "monitor.parquet")
    assert set(prices["price"]) == set(OUTCOME_PRICES)
    assert set(prices["deadline"]) == set(monitor["deadline"])
    assert set(prices["fallback"]) == set(monitor["fallback"])
    assert (
        len(prices)
        == len(OUTCOME_PRICES) * prices[["deadline", "fallback"]].drop_duplicates().shape[0]
    )
    held_out = pd.read_parquet(out / "outcome_held_out.parquet")
    assert len(held_out) == len(pd.read_parquet(out.parent / "evaluation" / "predictions.parquet"))
    assert held_out.drop(columns="row").notna().all().all()
    if result.recommended_outcome is None:
        assert not prices["admissible"].any()
        return
    config = load_monitor_config(out / "monitor_outcome.toml")
    assert config.decision.kind == "outcome" and config.decision.price == pytest.approx(
        result.recommended_outcome["price"]
    )
    assert (out.parent / "models" / config.outcome_model).resolve() == (
        out / "outcome_model.json"
    ).resolve()


def test_compare_writes_fronts_and_budgets(tmp_path):
    predictions, danger = synthetic()
    evaluation = tmp_path / "evaluation"
    evaluation.mkdir()
    predictions.to_parquet(evaluation / "predictions.parquet")
    (evaluation / "evaluation.json").write_text(
        json.dumps({"training": {"ensemble_members": 3, "random_state": 0}})
    )
    for name in DEFINITIONS:
        danger.reset_index(names="sample").to_parquet(evaluation / f"danger_{name}.parquet")
    write_releases(evaluation, danger)
    result = compare(evaluation, tmp_path / "out")
    check_monitor_settings(result, tmp_path / "out")
    table = pd.read_parquet(tmp_path / "out" / "comparison.parquet")
    assert set(table["method"]) == {
        "baseline",
        "temperature",
        "class_wise",
        "temporal",
        "temporal_class_wise",
        "expected_harm",
        "temporal_expected_harm",
    }
    assert set(table["eps"]) == {0.01, 0.005, 0.001}
    # the monitor runs the threshold and expected-harm families on the paper's network;
    # temperature scaling is scored offline only
    runs = table.groupby("method")["monitor_models"].first()
    assert runs["class_wise"] == runs["temporal"] == "contact_type.json"
    assert runs["expected_harm"] == "contact_type.json"
    assert runs["temperature"] == ""
    # without inner predictions nothing is tuned or certified
    assert not (tmp_path / "out" / "certified.parquet").exists()
    assert (tmp_path / "out" / "fronts.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "out" / "fronts.svg").exists()
    check = json.loads((tmp_path / "out" / "self_check.json").read_text())
    assert check["geometric"]["a"]["max_gap"] < 1e-12
    pd.testing.assert_frame_equal(result.comparison, table)
    with pytest.raises(Exception, match="run prcontact evaluate"):
        compare(tmp_path / "nothing", tmp_path / "out2")


def test_temporal_evidence_is_causal_and_accumulates():
    from prcontact.monitor.policy import running_evidence

    predictions = pd.DataFrame(
        {
            "event_id": [0, 0, 0, 1, 1],
            "t_since_detection": [0.002, 0.0, 0.001, 0.0, 0.001],
            "p_clamping": [expit(3.0), expit(-1.0), expit(1.0), 0.5, 0.5],
        }
    )
    p = running_evidence(
        predictions["p_clamping"], predictions["event_id"], predictions["t_since_detection"]
    )
    # event 0 in time order: z = -1, 1, 3 -> running means -1, 0, 1
    np.testing.assert_allclose(p, [expit(1.0), expit(-1.0), expit(0.0), 0.5, 0.5])


def test_reaction_outcomes_follow_the_decision():
    predictions, danger = hand_case()
    # in the order of the predictions, whatever it is
    order = [5, 0, 7, 2, 4, 1, 6, 3]
    o = reaction_outcomes(predictions.iloc[order], danger)
    # labels of hand_case, per sample: O optimal, D dangerous, L less dangerous
    expected = dict(enumerate("ODODLDOL"))
    labels = [expected[i] for i in order]
    assert o["optimal"].tolist() == [label == "O" for label in labels]
    assert o["dangerous"].tolist() == [label == "D" for label in labels]
    assert o["less_dangerous"].tolist() == [label == "L" for label in labels]
    assert o["configuration"].tolist() == predictions["configuration"].iloc[order].tolist()
    # decided on another column: sample 4 (a clamping of chain 2, now 0.8) gets the right
    # opening 3, but the table judges it harmful: dangerous, not optimal; sample 1 (a
    # collision, now 0.7) is opened at chain 0 (a tie: the first): less dangerous
    other = predictions.assign(p_other=[0.05, 0.7, 0.95, 0.7, 0.8, 0.92, 0.5, 0.85])
    o = reaction_outcomes(other, danger, "p_other")
    assert o["optimal"].tolist() == [True, False, True, False, False, False, True, False]
    assert o["dangerous"].tolist() == [False, False, False, True, True, True, False, False]
    assert o["less_dangerous"].tolist() == [False, True, False, False, False, False, False, True]


def test_tuned_operating_points_are_chosen_on_training_configurations_only():
    from prcontact.safety.operating_points import tuned_operating_points

    predictions, danger = synthetic(n=4000, seed=2)
    # inner predictions: the same kind of data, but not the held-out samples themselves
    inner_a, _ = synthetic(n=4000, seed=3)
    inner = pd.concat(
        [
            inner_a.assign(configuration="b", outer="a"),
            inner_a.assign(configuration="a", outer="b"),
        ],
        ignore_index=True,
    )
    inner["sample"] = np.arange(len(inner)) % len(danger)
    table = tuned_operating_points(inner, predictions, danger)
    assert set(table["configuration"]) == {"a", "b", "all", "worst"}
    assert set(table["method"]) == {
        "baseline",
        "class_wise",
        "temporal",
        "temporal_class_wise",
        "expected_harm",
        "temporal_expected_harm",
    }
    assert set(table["eps"]) == {0.01, 0.005, 0.001}
    per_config = table[table["configuration"].isin(["a", "b"])]
    # a tighter budget never reacts more
    for _, group in per_config.groupby(["method", "configuration"]):
        by_eps = group.set_index("eps")
        assert by_eps.loc[0.001, "R_opt"] <= by_eps.loc[0.01, "R_opt"] + 1e-12
    worst = table[table["configuration"] == "worst"].set_index(["method", "eps"])
    pooled = table[table["configuration"] == "all"].set_index(["method", "eps"])
    assert (worst["R_danger"] >= pooled["R_danger"] - 1e-12).all()
    held_everywhere = per_config.groupby(["method", "eps"])["held"].all()
    assert (worst["held"].sort_index() == held_everywhere.sort_index()).all()


def test_the_tuned_budget_holds_in_each_training_configuration_not_just_its_block():
    """A block of two training poses: at one, a few collisions look like clampings
    (p = 0.96) and opening would harm them. Diluted in the block they stay within 1 %;
    at their own pose they do not, so the tuned t_high must pass them by."""
    from prcontact.safety.operating_points import tuned_operating_points

    predictions, danger = synthetic(n=2000, seed=2)
    n, m = len(predictions), 10000
    clamping = np.arange(m) >= 50  # the first 50: the confident collisions, at pose q
    inner = pd.DataFrame(
        {
            "sample": n + np.arange(m),
            "event_id": 100 + np.arange(m) // 100,
            "configuration": "b",
            "pose_configuration": np.where(np.arange(m) < 1000, "q", "p"),
            "t_since_detection": 0.0,
            "contact_type": np.where(clamping, "clamping", "collision"),
            "chain": np.where(clamping, 0, -1),
            "p_clamping": np.where(clamping, 0.9, 0.96),
            "p_chain_0": 0.8,
            "p_chain_1": 0.1,
            "p_chain_2": 0.1,
            "outer": "a",
        }
    )
    inner_danger = pd.DataFrame(
        {
            "retraction": clamping,
            "structure_opening_1": ~clamping,
            "structure_opening_2": True,
            "structure_opening_3": True,
        },
        index=inner["sample"],
    )
    danger = pd.concat([danger, inner_danger.set_axis(inner["sample"].to_numpy())])

    def t_high(table):
        row = table[(table["method"] == "class_wise") & (table["configuration"] == "a")]
        return row.set_index("eps").loc[0.01, "t_high"]

    per_pose = tuned_operating_points(inner, predictions, danger, methods=("class_wise",))
    per_block = tuned_operating_points(
        inner.drop(columns="pose_configuration"), predictions, danger, methods=("class_wise",)
    )
    assert t_high(per_block) < 0.9  # 0.5 % of the block: within 1 %, it opens them all
    assert t_high(per_pose) >= 0.96  # 5 % at pose q: it must not open at 0.96


def test_ensemble_families_and_the_disagreement_gate():
    predictions, danger = synthetic(n=2000, seed=5)
    rng = np.random.default_rng(6)
    predictions["p_clamping_ensemble"] = predictions["p_clamping"]
    predictions["ensemble_std"] = rng.uniform(0.0, 0.2, len(predictions))
    points = policy_points(predictions, danger)
    methods = set(points["method"])
    assert {
        "ensemble",
        "ensemble_class_wise",
        "ensemble_disagreement",
        "ensemble_temporal_class_wise",
    } <= methods
    gated = points[(points.method == "ensemble_disagreement") & (points.configuration == "all")]
    plain = points[(points.method == "ensemble") & (points.configuration == "all")]
    # without a limit on disagreement the gate is the plain ensemble; a limit only adds
    # fallbacks
    open_gate = gated[np.isinf(gated["gate_level"])].sort_values("t_high")
    np.testing.assert_allclose(open_gate["R_opt"], plain.sort_values("t_high")["R_opt"])
    for level, group in gated.groupby("gate_level"):
        merged = group.merge(open_gate, on="t_high", suffixes=("", "_open"))
        assert (merged["R_fb"] >= merged["R_fb_open"] - 1e-12).all(), level


def test_unfamiliar_inputs_score_high_and_the_gate_only_adds_fallbacks():
    from prcontact.learn.uncertainty import unfamiliarity

    rng = np.random.default_rng(8)
    train = pd.DataFrame(
        rng.normal(0.0, 1.0, (2000, 3)), columns=["F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi"]
    )
    typical = pd.DataFrame(np.zeros((1, 3)), columns=train.columns)
    strange = pd.DataFrame([[8.0, -8.0, 8.0]], columns=train.columns)
    assert unfamiliarity(train, typical)[0] < 0.1
    assert unfamiliarity(train, strange)[0] == 1.0
    predictions, danger = synthetic(n=2000, seed=9)
    predictions["unfamiliarity"] = rng.uniform(size=len(predictions))
    points = policy_points(predictions, danger)
    gate = points[(points.method == "familiarity_gate") & (points.configuration == "all")]
    base = points[(points.method == "baseline") & (points.configuration == "all")]
    open_gate = gate[gate.gate_level == 1.0].sort_values("t_high")
    np.testing.assert_allclose(open_gate["R_opt"], base.sort_values("t_high")["R_opt"])
    assert (gate.groupby("gate_level")["R_fb"].min().diff().dropna() <= 1e-12).all()


def test_compare_tunes_certifies_and_ranks_with_inner_predictions(tmp_path):
    predictions, danger = synthetic(n=3000, seed=11)
    inner_a, _ = synthetic(n=3000, seed=12)
    inner = pd.concat(
        [
            inner_a.assign(configuration="b", outer="a"),
            inner_a.assign(configuration="a", outer="b"),
        ],
        ignore_index=True,
    )
    inner["sample"] = np.arange(len(inner)) % len(danger)
    evaluation = tmp_path / "evaluation"
    evaluation.mkdir()
    predictions.to_parquet(evaluation / "predictions.parquet")
    (evaluation / "evaluation.json").write_text(
        json.dumps({"training": {"ensemble_members": 3, "random_state": 0}})
    )
    inner.to_parquet(evaluation / "inner_predictions.parquet")
    for name in DEFINITIONS:
        danger.reset_index(names="sample").to_parquet(evaluation / f"danger_{name}.parquet")
    write_releases(evaluation, danger)
    result = compare(evaluation, tmp_path / "out")
    check_monitor_settings(result, tmp_path / "out")
    out = tmp_path / "out"
    certified = pd.read_parquet(out / "certified.parquet")
    assert {"class_wise", "temporal_class_wise"} <= set(certified["method"])
    assert set(certified["configuration"]) == {"a", "b", "all", "worst"}
    # each held-out configuration calibrates on every tenth of its 3000 inner samples:
    # 300. Even a point with no dangerous reaction in calibration has a Hoeffding-Bentkus
    # p-value of (1 - eps)^300 >= 0.99^300 = 0.049, above delta / 144 = 0.1 / 144 (the
    # first Bonferroni-Holm step over the 12 x 12 grid): no budget can be certified
    per_config = certified[certified["configuration"].isin(["a", "b"])]
    # (the expected-harm families calibrate on half of them: the other half learns the
    # table)
    thresholds = per_config["method"].str.endswith("class_wise")
    assert (per_config.loc[thresholds, "calibration_samples"] == 300).all()
    assert (per_config.loc[~thresholds, "calibration_samples"] < 300).all()
    assert (per_config["delta"] == 0.1).all()
    assert ((1.0 - per_config["eps"]) ** 300 > 0.1 / 144).all()
    assert not certified["certified"].any()
    sequential = pd.read_parquet(out / "sequential.parquet")
    assert (sequential["latency_max"].dropna() <= 0.1 + 1e-12).all()
    # the per-sample families' contacts, decided again by hand from the tuned thresholds
    tuned = pd.read_parquet(out / "tuned.parquet")
    tuned = tuned[tuned["definition"] == "geometric"].set_index(["method", "eps", "configuration"])
    assert set(sequential["point"]) == {"tuned", "certified"}
    geometric = sequential[
        (sequential["definition"] == "geometric") & (sequential["point"] == "tuned")
    ]
    checked = 0
    for method, column in (("baseline", "p_clamping"), ("class_wise", "p_clamping")):
        for eps in (0.01, 0.005, 0.001):
            totals = np.zeros(4)
            for config in ("a", "b"):
                point = tuned.loc[(method, eps, config)]
                held_out = predictions[predictions["configuration"] == config]
                counts = first_reactions_by_hand(
                    held_out, danger, column, point["t_low"], point["t_high"]
                )
                row = geometric[
                    (geometric["method"] == method)
                    & (geometric["eps"] == eps)
                    & (geometric["configuration"] == config)
                ].iloc[0]
                assert row["events"] == counts.sum()
                np.testing.assert_allclose(
                    row[["E_opt", "E_danger", "E_ldanger", "E_fb"]].to_numpy(dtype=float),
                    counts / counts.sum(),
                    atol=1e-12,
                    err_msg=f"{method} {eps} {config}",
                )
                totals += counts
                checked += 1
            pooled = geometric[
                (geometric["method"] == method)
                & (geometric["eps"] == eps)
                & (geometric["configuration"] == "all")
            ].iloc[0]
            np.testing.assert_allclose(
                pooled[["E_opt", "E_danger", "E_ldanger", "E_fb"]].to_numpy(dtype=float),
                totals / totals.sum(),
                atol=1e-12,
            )
    assert checked == 12
    ratios = pd.read_parquet(out / "ratios.parquet")
    assert ratios["method"].iloc[0] == "baseline" and len(ratios) == len(DEFINITIONS) * 6
    # the baseline at p_th = 0.5 never falls back
    assert ratios.loc[0, "FCA_SFR"] == 0.0
    monitor = pd.read_parquet(out / "monitor.parquet")
    assert monitor["recommended"].sum() <= 1
    chosen = monitor[monitor["recommended"]]
    if len(chosen):  # a monitor file that loads, with the chosen thresholds
        from prcontact.monitor.config import load_monitor_config

        config = load_monitor_config(out / "monitor.toml")
        assert config.decision.t_high == chosen["t_high"].iloc[0]
        assert config.contact_models == ("contact_type.json",)  # the synthetic p_clamping
        assert (chosen[[c for c in monitor if c.startswith("worst_excess")]] <= 0.005).all(
            axis=None
        )
    # the expected-harm policy: its monitor file runs the table compare reports
    harm = json.loads((out / "expected_harm.json").read_text())
    priced = pd.read_parquet(out / "monitor_expected_harm.parquet")
    assert priced["recommended"].sum() == 1  # the synthetic data admit a price
    from prcontact.monitor.config import load_monitor_config
    from prcontact.monitor.policy import ExpectedHarmPolicy

    policy = load_monitor_config(out / "monitor_expected_harm.toml").decision.policy()
    assert isinstance(policy, ExpectedHarmPolicy)
    assert policy.price == priced.loc[priced["recommended"], "price"].iloc[0]
    np.testing.assert_allclose(policy.harm, harm["harm_table"], atol=1e-6)
    tuned = pd.read_parquet(out / "tuned.parquet")
    by_hand = tuned[
        (tuned["method"] == "expected_harm") & ~tuned["configuration"].isin(["all", "worst"])
    ]
    assert len(by_hand) and (by_hand["harm_table"].str.len() > 0).all()
    # the synthetic tables never judge a correct reaction dangerous: a perfect classifier's
    # floor is zero by every definition
    ladder = pd.read_parquet(out / "ladder.parquet")
    assert len(ladder) and (ladder["oracle_R_danger"] == 0.0).all()
    conformal = pd.read_parquet(out / "points.parquet")
    assert "conformal" in set(conformal["method"])
    assert result.best["geometric"] in set(table_methods(out))


def table_methods(out):
    return pd.read_parquet(out / "comparison.parquet")["method"].unique()


def first_reactions_by_hand(held_out, danger, column, t_low, t_high):
    """Optimal, dangerous, less dangerous and fallback contacts of a per-sample threshold
    policy, one decision per contact: each contact's first sample in time that is below
    ``t_low`` (retraction) or above ``t_high`` (opening of its most probable chain), its
    own truth and danger entry judging it; no such sample: the fallback."""
    counts = np.zeros(4)
    for _, event in held_out.groupby("event_id"):
        event = event.sort_values("t_since_detection", kind="stable")
        for s in event.itertuples():
            if s.t_since_detection > DEADLINE + 1e-9:
                continue
            p = getattr(s, column)
            chain = int(np.argmax([s.p_chain_0, s.p_chain_1, s.p_chain_2]))
            if p < t_low:
                reaction, right = "retraction", s.contact_type == "collision"
            elif p > t_high:
                reaction = f"structure_opening_{chain + 1}"
                right = s.contact_type == "clamping" and chain == s.chain
            else:
                continue
            if danger.loc[s.sample, reaction]:
                counts[1] += 1
            elif right:
                counts[0] += 1
            else:
                counts[2] += 1
            break
        else:
            counts[3] += 1
    return counts


def test_harm_of_the_correct_reactions_is_the_floor_the_monitor_is_judged_beyond():
    # four contacts, one sample each at detection; the correct retraction harms contact 1
    predictions = pd.DataFrame(
        {
            "sample": np.arange(4),
            "event_id": np.arange(4),
            "configuration": "a",
            "t_since_detection": 0.0,
            "contact_type": ["collision", "collision", "clamping", "clamping"],
            "chain": [-1, -1, 0, 2],
            "p_clamping": [0.01, 0.01, 0.999, 0.999],
            "p_chain_0": [1 / 3, 1 / 3, 0.9, 0.05],
            "p_chain_1": [1 / 3, 1 / 3, 0.05, 0.05],
            "p_chain_2": [1 / 3, 1 / 3, 0.05, 0.9],
        }
    )
    columns = ["retraction", "structure_opening_1", "structure_opening_2", "structure_opening_3"]
    harm = pd.DataFrame(False, index=np.arange(4), columns=columns)
    harm.loc[1, "retraction"] = True
    oracle = oracle_summary(predictions, harm)
    assert oracle["E_danger"] == 0.25 and oracle["E_opt"] == 0.75
    releases = pd.DataFrame(0.05, index=np.arange(4), columns=[*columns, "zero_g"])
    # a policy that classifies every contact right adds nothing beyond that floor
    table = monitor_thresholds(predictions, {"harm": harm}, "p_clamping", releases, eps=0.0)
    assert (table["worst_E_danger_harm"] == 0.25).all()
    assert (table["worst_excess_harm"] == 0.0).all() and table["admissible"].all()
    assert table["E_opt"].max() == 0.75
    # a wrong chain's opening where the right one was harmless is an excess
    harm.loc[3, "structure_opening_1"] = True
    predictions.loc[3, ["p_chain_0", "p_chain_2"]] = [0.9, 0.05]
    table = monitor_thresholds(predictions, {"harm": harm}, "p_clamping", releases, eps=0.0)
    opens = table[table["t_high"] < 0.999]  # p(clamping) = 0.999 opens below that threshold
    assert (opens["worst_excess_harm"] == 0.25).all() and not opens["admissible"].any()


def test_the_monitor_is_admitted_by_the_danger_a_misclassification_caused():
    # two clampings, both opened on the wrong chain: the paper's literal label marks the
    # wrong openings (the robot braking raised the force), relative marks one of them
    predictions = pd.DataFrame(
        {
            "sample": np.arange(2),
            "event_id": np.arange(2),
            "configuration": "a",
            "t_since_detection": 0.0,
            "contact_type": "clamping",
            "chain": [0, 0],
            "p_clamping": 0.999,
            "p_chain_0": 0.05,
            "p_chain_1": 0.9,
            "p_chain_2": 0.05,
        }
    )
    columns = ["retraction", "structure_opening_1", "structure_opening_2", "structure_opening_3"]
    none = pd.DataFrame(False, index=np.arange(2), columns=columns)
    simulated = none.copy()
    simulated["structure_opening_2"] = True
    releases = pd.DataFrame(0.05, index=np.arange(2), columns=[*columns, "zero_g"])

    def opening(relative):
        dangers = {"geometric": none, "simulated": simulated, "relative": relative, "harm": none}
        table = monitor_thresholds(predictions, dangers, "p_clamping", releases, eps=0.0)
        return table[table["t_high"] < 0.999]  # the points that open

    opens = opening(none)
    assert (opens["worst_E_danger_simulated"] == 1.0).all()  # reported
    assert opens["admissible"].all()
    relative = none.copy()
    relative.loc[1, "structure_opening_2"] = True
    opens = opening(relative)
    assert (opens["worst_excess_relative"] == 0.5).all() and not opens["admissible"].any()


def curve_tables(rng, points=(2, 4), every=6):
    """Learning-curve predictions of two held-out units, 40 contacts each, whose network
    gets better with more training configurations (perfect at the last point); the
    correct reaction is never dangerous, every wrong one is."""
    held, inner, rows = [], [], 0
    for n, noise in [*((k, 0.6 / k) for k in points), (every, 0.0)]:
        for unit in ("a", "b"):
            for table, configuration in ((held, unit), (inner, f"in_{unit}")):
                clamping = np.repeat(rng.uniform(size=40) < 0.5, 5)
                chain = np.where(clamping, np.repeat(rng.integers(0, 3, 40), 5), -1)
                p = np.where(clamping, 0.99, 0.01)
                flip = rng.uniform(size=200) < noise
                p = np.where(flip, 1.0 - p, p)
                table.append(
                    pd.DataFrame(
                        {
                            "sample": np.arange(rows, rows + 200),
                            "event_id": np.repeat(np.arange(rows, rows + 200, 5), 5),
                            "configuration": configuration,
                            "t_since_detection": np.tile(np.arange(5) * 0.01, 40),
                            "contact_type": np.where(clamping, "clamping", "collision"),
                            "chain": chain,
                            **{f"p_chain_{j}": (chain == j).astype(float) for j in range(3)},
                            "p_clamping_time_course": p,
                            "training_configurations": n,
                            "every_configuration": n == every,
                        }
                    ).assign(**({"outer": unit} if table is inner else {}))
                )
                rows += 200
    held, inner = pd.concat(held, ignore_index=True), pd.concat(inner, ignore_index=True)
    every_sample = pd.concat([held, inner])
    danger = pd.DataFrame(True, index=every_sample["sample"].to_numpy(), columns=DANGER_COLUMNS)
    collision = (every_sample["contact_type"] == "collision").to_numpy()
    danger.loc[collision, "retraction"] = False
    for j in range(3):
        danger.loc[(every_sample["chain"] == j).to_numpy(), f"structure_opening_{j + 1}"] = False
    return held, inner, {"simulated": danger, "harm": danger}


def test_the_learning_curve_scores_and_answers_how_many_configurations():
    from prcontact.safety.learning_curve import configurations_needed, learning_curve

    held, inner, dangers = curve_tables(np.random.default_rng(3))
    curve = learning_curve(held, inner, dangers, 0.005, DEADLINE, n_boot=50)
    wide = curve.pivot_table(index="point", columns="metric", values="value")
    assert list(curve["point"].unique()) == ["2", "4", "all"]
    # the perfect network: every contact its optimal reaction, none dangerous
    assert wide.loc["all", "E_opt"] == 1.0 and wide.loc["all", "E_danger"] == 0.0
    assert wide.loc["all", "balanced_accuracy"] == 1.0
    assert wide.loc["2", "balanced_accuracy"] < wide.loc["4", "balanced_accuracy"] < 1.0
    assert (curve["ci_low"] <= curve["value"] + 1e-12).all()
    assert (curve["value"] <= curve["ci_high"] + 1e-12).all()
    assert set(curve.loc[curve["point"] == "all", "events"]) == {80}
    answer = configurations_needed(curve, 0.005)
    assert answer["last_E_opt"] == 1.0 and answer["last_configurations"] == 6.0
    below = curve.pivot_table(index="point", columns="metric", values="worst")
    first_good = next(
        p
        for p in ("2", "4", "all")
        if below.loc[p, "E_danger"] <= 0.005 and wide.loc[p, "E_opt"] >= 0.98
    )
    assert answer["configurations"] == {"2": 2.0, "4": 4.0, "all": 6.0}[first_good]
