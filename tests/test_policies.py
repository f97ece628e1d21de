"""Decision policies: fronts, the temperature-scaling self-check, class-wise thresholds."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.special import expit

from prcontact.compare import compare, temperature_self_check
from prcontact.safety.policies import (
    THRESHOLDS,
    best_at,
    exact_threshold_front,
    front,
    monitor_thresholds,
    oracle_summary,
    policy_points,
    reaction_outcomes,
)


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


def test_every_sample_gets_one_outcome_at_every_operating_point():
    predictions, danger = synthetic()
    points = policy_points(predictions, danger)
    total = points[["R_opt", "R_danger", "R_ldanger", "R_fb"]].sum(axis=1)
    np.testing.assert_allclose(total[points.configuration != "worst"], 1.0)
    baseline = points[(points.method == "baseline") & (points.configuration == "all")]
    assert len(baseline) == len(THRESHOLDS)
    assert np.all(np.diff(baseline.sort_values("t_high")["R_fb"].to_numpy()) >= 0)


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


def test_compare_writes_fronts_and_budgets(tmp_path):
    predictions, danger = synthetic()
    evaluation = tmp_path / "evaluation"
    evaluation.mkdir()
    predictions.to_parquet(evaluation / "predictions.parquet")
    for name in ("geometric", "simulated", "harm"):
        danger.reset_index(names="sample").to_parquet(evaluation / f"danger_{name}.parquet")
    result = compare(evaluation, tmp_path / "out")
    table = pd.read_parquet(tmp_path / "out" / "comparison.parquet")
    assert set(table["method"]) == {
        "baseline",
        "temperature",
        "class_wise",
        "temporal",
        "temporal_class_wise",
    }
    assert set(table["eps"]) == {0.01, 0.005, 0.001}
    # without inner predictions nothing is tuned or certified
    assert not (tmp_path / "out" / "certified.parquet").exists()
    assert (tmp_path / "out" / "fronts.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "out" / "fronts.svg").exists()
    check = json.loads((tmp_path / "out" / "self_check.json").read_text())
    assert check["geometric"]["a"]["max_gap"] < 1e-12
    assert result["comparison"]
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
    predictions, danger = synthetic(n=200)
    o = reaction_outcomes(predictions, danger)
    assert (o[["optimal", "dangerous", "less_dangerous"]].sum(axis=1) == 1).all()
    right_class = (predictions["p_clamping"] > 0.5) == (predictions["contact_type"] == "clamping")
    assert not (o["optimal"] & ~right_class).any()


def test_tuned_operating_points_are_chosen_on_training_configurations_only():
    from prcontact.safety.policies import tuned_operating_points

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
    assert set(table["method"]) == {"baseline", "class_wise", "temporal", "temporal_class_wise"}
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
    from prcontact.learn.evaluate import unfamiliarity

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
    inner.to_parquet(evaluation / "inner_predictions.parquet")
    for name in ("geometric", "simulated", "harm"):
        danger.reset_index(names="sample").to_parquet(evaluation / f"danger_{name}.parquet")
    result = compare(evaluation, tmp_path / "out")
    out = tmp_path / "out"
    certified = pd.read_parquet(out / "certified.parquet")
    assert {"class_wise", "temporal_class_wise"} <= set(certified["method"])
    assert set(certified["configuration"]) == {"a", "b", "all", "worst"}
    # an uncertified point always falls back
    never = certified[~certified["certified"] & certified["configuration"].isin(["a", "b"])]
    assert (never["R_fb"] == 1.0).all()
    sequential = pd.read_parquet(out / "sequential.parquet")
    assert (sequential["latency_max"].dropna() <= 0.1 + 1e-12).all()
    np.testing.assert_allclose(
        sequential[["E_opt", "E_danger", "E_ldanger", "E_fb"]].sum(axis=1), 1.0
    )
    ratios = pd.read_parquet(out / "ratios.parquet")
    assert ratios["method"].iloc[0] == "baseline" and len(ratios) == 3 * 6  # definitions
    # the baseline at p_th = 0.5 never falls back
    assert ratios.loc[0, "FCA_SFR"] == 0.0
    monitor = pd.read_parquet(out / "monitor.parquet")
    assert monitor["recommended"].sum() <= 1
    chosen = monitor[monitor["recommended"]]
    if len(chosen):  # a monitor file that loads, with the chosen thresholds
        from prcontact.monitor.config import load_monitor_config

        config = load_monitor_config(out / "monitor.toml")
        assert config.decision.t_high == chosen["t_high"].iloc[0]
        assert (chosen[[c for c in monitor if c.startswith("worst_excess")]] <= 0.005).all(
            axis=None
        )
    # the synthetic tables never judge a correct reaction dangerous: a perfect classifier's
    # floor is zero by every definition
    ladder = pd.read_parquet(out / "ladder.parquet")
    assert len(ladder) and (ladder["oracle_R_danger"] == 0.0).all()
    conformal = pd.read_parquet(out / "points.parquet")
    assert "conformal" in set(conformal["method"])
    assert result["best"]["geometric"] in set(table_methods(out))


def table_methods(out):
    return pd.read_parquet(out / "comparison.parquet")["method"].unique()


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
    # a policy that classifies every contact right adds nothing beyond that floor
    table = monitor_thresholds(predictions, {"harm": harm}, "p_clamping", eps=0.0)
    assert (table["worst_E_danger_harm"] == 0.25).all()
    assert (table["worst_excess_harm"] == 0.0).all() and table["admissible"].all()
    assert table["E_opt"].max() == 0.75
    # a wrong chain's opening where the right one was harmless is an excess
    harm.loc[3, "structure_opening_1"] = True
    predictions.loc[3, ["p_chain_0", "p_chain_2"]] = [0.9, 0.05]
    table = monitor_thresholds(predictions, {"harm": harm}, "p_clamping", eps=0.0)
    opens = table[table["t_high"] < 0.999]  # p(clamping) = 0.999 opens below that threshold
    assert (opens["worst_excess_harm"] == 0.25).all() and not opens["admissible"].any()
