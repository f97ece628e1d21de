"""Classifiers, features, model files, danger labels and the p_th sweep."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone
from sklearn.dummy import DummyClassifier
from sklearn.model_selection import GridSearchCV, LeaveOneGroupOut, cross_val_score

from prcontact.data.predictions import TABLES as PREDICTION_TABLES
from prcontact.data.predictions import check_prediction_columns
from prcontact.errors import ConfigError, DatasetError, ModelFileError
from prcontact.learn.ablation import (
    COLLISION,
    SEEDS,
    VARIANTS,
    ablation_summary,
    feature_ablation,
)
from prcontact.learn.blocks import SpatialBlocks
from prcontact.learn.classifiers import chain_classifier, contact_type_classifier, paper_grid
from prcontact.learn.config import TrainingConfig
from prcontact.learn.evaluate import leave_one_unit_out
from prcontact.learn.features import InputFeatures, line_of_action_distances, pose_features
from prcontact.learn.model_file import model_inputs, save_model
from prcontact.learn.search import Fit, SearchResult, fit_unique
from prcontact.learn.training import run_searches, search_plan
from prcontact.learn.units import UNIT, held_out_units
from prcontact.monitor.networks import CHAIN_INPUTS, CONTACT_INPUTS, load_model
from prcontact.robot import RobotModel, load_robot
from prcontact.safety.sweep import P_TH, sweep

from conftest import IMES_TOML


@pytest.fixture(scope="module")
def robot():
    return load_robot(IMES_TOML, "model")


def synthetic_samples(n=600, seed=0, configurations=("a", "b")):
    """Samples whose class is readable from F_ext_hat (clamping: M_z > 0)."""
    rng = np.random.default_rng(seed)
    clamping = rng.uniform(size=n) < 0.5
    F = rng.normal(0.0, 12.0, (n, 3))
    F[:, 2] = np.where(clamping, 1.5, -0.2) + rng.normal(0.0, 0.5, n)
    chain = np.where(clamping, rng.integers(0, 3, n), -1)
    return pd.DataFrame(
        {
            "F_ext_hat_x": F[:, 0],
            "F_ext_hat_y": F[:, 1],
            "F_ext_hat_phi": F[:, 2],
            "x_hat_x": rng.uniform(-0.1, 0.1, n),
            "x_hat_y": rng.uniform(-0.1, 0.1, n),
            "x_hat_phi": rng.uniform(-0.2, 0.2, n),
            "contact_type": np.where(clamping, "clamping", "collision"),
            "chain": chain,
            "configuration": rng.choice(configurations, n),
            "event_id": rng.integers(0, 40, n),
            "t": np.arange(n) * 1e-3,
            **{f"qa_{i}": rng.uniform(0.3, 0.6, n) for i in (1, 2, 3)},
            **{f"qp_{i}": rng.uniform(1.9, 2.3, n) for i in (1, 2, 3)},
            "contact_detected": True,
            "contact_points": 1,
            "t_since_detection": 0.0,
        }
    )


def test_pipelines_are_scikit_learn_estimators(robot):
    X = synthetic_samples()
    y = (X["contact_type"] == "clamping").to_numpy().astype(int)
    pipe = contact_type_classifier(hidden=(5,), max_iter=100)
    assert clone(pipe).get_params()["mlp__hidden_layer_sizes"] == (5,)
    grid = {"mlp__alpha": [1e-4, 1e-2]}
    search = GridSearchCV(pipe, grid, cv=2).fit(X, y)
    assert search.best_estimator_.score(X, y) > 0.8
    chain = clone(chain_classifier(robot, hidden=(5,), max_iter=100))
    clamped = X[X["contact_type"] == "clamping"]
    chain.fit(clamped, clamped["chain"])
    assert chain.predict_proba(clamped).shape == (len(clamped), 3)
    assert len(paper_grid()["mlp__alpha"]) * len(paper_grid()["mlp__hidden_layer_sizes"]) == 200


def test_line_of_action_distances_are_those_of_the_force_line(robot):
    model = RobotModel(robot)
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-0.1, 0.1, (50, 2)), rng.uniform(-0.3, 0.3, 50)])
    C = model.coupling_points(x)
    point = C[:, 0] + rng.uniform(-0.05, 0.05, (50, 2))  # where the force acts
    f = rng.normal(0.0, 20.0, (50, 2))
    r = point - x[:, :2]
    M = r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]
    d = line_of_action_distances(model, np.column_stack([f, M]), x)
    u = f / np.linalg.norm(f, axis=1, keepdims=True)
    for i in range(3):
        v = C[:, i] - point
        np.testing.assert_allclose(
            d[:, i], np.abs(v[:, 0] * u[:, 1] - v[:, 1] * u[:, 0]), atol=1e-12
        )


def test_pose_features_are_the_statics_of_the_estimated_wrench(robot):
    model = RobotModel(robot)
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.uniform(-0.1, 0.1, (40, 2)), rng.uniform(-0.3, 0.3, 40)])
    joints = model.inverse_kinematics(x)
    F = rng.normal(0.0, 20.0, (40, 3))
    samples = pd.DataFrame(
        {
            **{f"F_ext_hat_{a}": F[:, i] for i, a in enumerate(["x", "y", "phi"])},
            **{f"x_hat_{a}": x[:, i] for i, a in enumerate(["x", "y", "phi"])},
            **{f"qa_{i + 1}": joints.qa[:, i] for i in range(3)},
            **{f"qp_{i + 1}": joints.qp[:, i] for i in range(3)},
        }
    )
    f = pose_features(model, samples)
    tau = f[["tau_ext_1", "tau_ext_2", "tau_ext_3"]].to_numpy()
    # virtual work: the motor torques that balance F_ext_hat give it back
    np.testing.assert_allclose(model.platform_forces(x, tau), F, atol=1e-9)
    np.testing.assert_allclose(tau, model.actuator_torques(x, F), atol=1e-9)
    for i in (1, 2, 3):
        axial, normal = f[f"F_axial_{i}"], f[f"F_normal_{i}"]
        np.testing.assert_allclose(axial**2 + normal**2, F[:, 0] ** 2 + F[:, 1] ** 2)
        # the passive link points from the elbow to the coupling point
        link = model.coupling_points(x)[:, i - 1] - model.elbows(joints.qa)[:, i - 1]
        u = link / np.linalg.norm(link, axis=1, keepdims=True)
        np.testing.assert_allclose(axial, np.sum(F[:, :2] * u, axis=1), atol=1e-9)
        np.testing.assert_allclose(f[f"q_cl_{i}"], np.pi - joints.qp[:, i - 1])
    with pytest.raises(ValueError, match="pose features need the robot"):
        InputFeatures(("tau_ext_1",)).fit(samples)
    with pytest.raises(ValueError, match=r"unknown input features \['torque'\]"):
        InputFeatures(("torque",), robot).fit(samples)


def test_the_ablation_scores_every_variant_on_held_out_units(robot):
    samples = synthetic_samples(n=1200, configurations=("a", "b", "c"))
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(decimate=1, n_jobs=1, cv_blocks=0)
    # opening any chain on a collision is dangerous (the history rows have no label)
    detected = samples[samples["contact_detected"]]
    danger = pd.DataFrame(
        {"retraction": False, **{f"structure_opening_{c}": True for c in (1, 2, 3)}},
        index=with_history.index[len(history) :],
    )
    table = feature_ablation(with_history, robot, config, danger)
    assert set(table["held_out"]) == {"a", "b", "c"}
    for network, variants in VARIANTS.items():
        rows = table[table["network"] == network]
        on_collisions = rows[rows["label"] == COLLISION]
        rows = rows[rows["label"] != COLLISION]
        assert set(rows["variant"]) == set(variants)
        counted = rows.groupby(["variant", "seed"])["samples"].sum()
        expected = (
            (detected["contact_type"] == "clamping").sum() if network == "chain" else len(detected)
        )
        assert (counted == expected).all()  # every held-out sample once per variant and fit
        assert rows["seed"].nunique() == SEEDS
        if network == "chain":  # every held-out collision once per variant and fit
            collisions = on_collisions.groupby(["variant", "seed"])["samples"].sum()
            assert (collisions == (detected["contact_type"] == "collision").sum()).all()
            assert (on_collisions["correct"] == 0).all()
        else:
            assert on_collisions.empty
    summary = {(s["network"], s["variant"]): s for s in ablation_summary(table)}
    paper = summary[("contact_type", "paper (F_ext_hat)")]
    assert paper["balanced_accuracy"] > 0.9  # M_z tells the classes apart
    assert 0.0 <= paper["worst_balanced_accuracy"] <= paper["balanced_accuracy"]
    for variant in VARIANTS["chain"]:
        assert summary[("chain", variant)]["safe_openings_on_collisions"] == 0.0
    assert summary[("contact_type", "time course")]["safe_openings_on_collisions"] is None
    reference = summary[("contact_type", "time course")]
    assert reference["balanced_accuracy_change"] == 0.0
    # the ablation scores the default inputs
    assert CONTACT_INPUTS["time_course"] in VARIANTS["contact_type"].values()
    assert CHAIN_INPUTS in VARIANTS["chain"].values()


def test_model_files_round_trip_and_refuse_tampering(tmp_path, robot):
    X = synthetic_samples()
    y = (X["contact_type"] == "clamping").to_numpy().astype(int)
    pipe = contact_type_classifier(hidden=(7, 4), max_iter=150).fit(X, y)
    path = save_model(tmp_path / "m.json", pipe, "contact_type", {"dataset": "synthetic"})
    model = load_model(path)
    np.testing.assert_allclose(
        model.predict_proba_features(model_inputs(model, X)), pipe.predict_proba(X), atol=1e-12
    )
    assert model.metadata == {"dataset": "synthetic"}
    clamped = X[X["contact_type"] == "clamping"]
    chain = chain_classifier(robot, hidden=(6,), max_iter=150).fit(clamped, clamped["chain"])
    chain_model = load_model(save_model(tmp_path / "c.json", chain, "chain", {}))
    np.testing.assert_allclose(
        chain_model.predict_proba_features(model_inputs(chain_model, clamped, robot)),
        chain.predict_proba(clamped),
        atol=1e-12,
    )
    document = json.loads(path.read_text())
    document["payload"]["layers"][0]["weights"][0][0] += 0.1
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match="edited or damaged"):
        load_model(edited)
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"weights": [1, 2]}))
    with pytest.raises(ModelFileError, match="not a prcontact model file"):
        load_model(foreign)
    (tmp_path / "pickle.json").write_bytes(b"\x80\x04\x95")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(tmp_path / "pickle.json")


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.pop("hidden_activation"),  # a key missing
        lambda p: p["layers"][-1].update(biases=[]),  # a layer's biases of the wrong size
        lambda p: p.update(layers=[]),  # no layer
        lambda p: p["scaler"].update(scale=p["scaler"]["scale"][:2]),  # the scaler too short
        lambda p: p.update(classes=[0, 1, 2]),  # one logistic unit for three classes
    ],
)
def test_model_files_with_a_valid_hash_but_inconsistent_content_are_refused(tmp_path, damage):
    """A file that hashes right but cannot be evaluated (written by another tool, say) is
    refused before any network reads past its arrays."""
    from prcontact.monitor.networks import digest

    X = synthetic_samples()
    y = (X["contact_type"] == "clamping").to_numpy().astype(int)
    pipe = contact_type_classifier(hidden=(4,), max_iter=50).fit(X, y)
    document = json.loads(save_model(tmp_path / "m.json", pipe, "contact_type", {}).read_text())
    damage(document["payload"])
    document["sha256"] = digest(document["payload"])
    path = tmp_path / "inconsistent.json"
    path.write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match="does not match the model schema"):
        load_model(path)


def test_sweep_counts_outcomes_exactly():
    # four samples of four events: an FCA that would be dangerous (confidence 0.9), an FCA
    # that would not (0.6), a correct collision (0.95), a correct clamping (0.55)
    predictions = pd.DataFrame(
        {
            "sample": [0, 1, 2, 3],
            "event_id": [0, 1, 2, 3],
            "configuration": "a",
            "t_since_detection": 0.0,
            "contact_type": ["clamping", "clamping", "collision", "clamping"],
            "chain": [0, 1, -1, 2],
            "p_clamping": [0.1, 0.4, 0.05, 0.55],
            "p_chain_0": [0.9, 0.1, 0.3, 0.1],
            "p_chain_1": [0.05, 0.8, 0.3, 0.1],
            "p_chain_2": [0.05, 0.1, 0.4, 0.8],
        }
    )
    danger = pd.DataFrame(
        {
            "retraction": [True, False, False, False],
            "structure_opening_1": False,
            "structure_opening_2": False,
            "structure_opening_3": False,
        }
    )
    table = sweep(predictions, {"geometric": danger}, n_boot=20)
    value = table[table.configuration == "all"].set_index(["p_th", "metric"])["value"]
    assert value[(0.5, "FCA_DFCR")] == 0.5 and value[(0.5, "FCA_LDFCR")] == 0.5
    assert value[(0.5, "R_danger")] == 0.25 and value[(0.5, "R_opt")] == 0.5
    assert value[(0.7, "FCA_DFCR")] == 0.5 and value[(0.7, "FCA_SFR")] == 0.5
    assert value[(0.7, "correct_clamping_SFR")] == 1.0 and value[(0.7, "R_fb")] == 0.5
    assert value[(0.99, "R_fb")] == 1.0
    assert sorted(table["p_th"].unique()) == list(P_TH)


def test_leave_one_unit_out_predicts_unseen_configurations(robot):
    samples = synthetic_samples(n=900, configurations=("a", "b", "c"))
    # each event's log starts 0.1 s before its first classified sample, as a campaign's do
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(decimate=1, n_jobs=1)
    with pytest.raises(ValueError, match="record more before the contact"):
        leave_one_unit_out(samples, robot, config)
    samples = with_history[with_history["contact_detected"]]
    result = leave_one_unit_out(with_history, robot, config)
    p = result.predictions
    assert len(p) == len(samples) and set(p["configuration"]) == {"a", "b", "c"}
    assert p["p_clamping"].between(0, 1).all()
    np.testing.assert_allclose(p[["p_chain_0", "p_chain_1", "p_chain_2"]].sum(axis=1), 1.0)
    # readable classes are read: well above chance on every unseen configuration
    for _, g in p.groupby("configuration"):
        right = (g["p_clamping"] > 0.5) == (g["contact_type"] == "clamping")
        assert right.mean() > 0.85
    chosen = result.searches[result.searches.chosen]
    assert set(chosen["held_out"]) == {"a", "b", "c"}
    danger = {
        "geometric": pd.DataFrame(
            False,
            index=samples.index,
            columns=[
                "retraction",
                "structure_opening_1",
                "structure_opening_2",
                "structure_opening_3",
            ],
        )
    }
    table = sweep(p, danger, n_boot=20)
    pooled = table[table.configuration == "all"].pivot(
        index="p_th", columns="metric", values="value"
    )
    # the rates counted directly from the predictions: a sample reacts where its
    # confidence max(p, 1 - p) exceeds p_th; nothing is dangerous in this table, so a
    # reaction is optimal where class (and a clamping's most probable chain) are right,
    # else less dangerous
    clamping = (p["contact_type"] == "clamping").to_numpy()
    called_clamping = p["p_clamping"].to_numpy() > 0.5
    chain = p[["p_chain_0", "p_chain_1", "p_chain_2"]].to_numpy().argmax(axis=1)
    right = np.where(
        clamping, called_clamping & (chain == p["chain"].to_numpy()), ~called_clamping
    )
    confidence = np.maximum(p["p_clamping"], 1.0 - p["p_clamping"]).to_numpy()
    react = confidence[:, None] > P_TH[None, :]
    np.testing.assert_allclose(pooled["R_danger"], 0.0)
    np.testing.assert_allclose(pooled["R_opt"], (react & right[:, None]).mean(axis=0))
    np.testing.assert_allclose(pooled["R_ldanger"], (react & ~right[:, None]).mean(axis=0))
    np.testing.assert_allclose(pooled["R_fb"], (~react).mean(axis=0))
    assert 0.0 < pooled["R_ldanger"].iloc[0] < pooled["R_opt"].iloc[0]  # both kinds occur
    assert np.all(np.diff(pooled["R_fb"].to_numpy()) >= 0)
    worst = table[table.configuration == "worst"].pivot(
        index="p_th", columns="metric", values="value"
    )
    assert np.all(worst["R_opt"] <= pooled["R_opt"] + 1e-12)
    with pytest.raises(DatasetError, match="at least two configurations"):
        leave_one_unit_out(with_history.assign(configuration="a"), robot, config)


def test_each_training_draw_refits_the_monitors_networks_held_out(robot):
    """A further training draw: the monitor's networks (chain, time-course ensemble)
    refitted for every held-out unit with the draw's seeds and thinning phase, predicting
    the same held-out samples, differently and as well."""
    samples = synthetic_samples(n=900, configurations=("a", "b", "c"))
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(
        decimate=2,
        n_jobs=1,
        draws=2,
        ensemble_members=2,
        learning_curve=(),
        feature_ablation=False,
    )
    result = leave_one_unit_out(with_history, robot, config)
    p, drawn = result.predictions, result.draw_predictions
    assert set(drawn["draw"]) == {1}
    merged = p.merge(drawn, on="sample", suffixes=("", "_drawn"))
    assert len(merged) == len(p) == len(drawn)
    assert (merged["configuration"] == merged["configuration_drawn"]).all()
    column = "p_clamping_time_course_ensemble"
    assert not np.allclose(merged[column], merged[f"{column}_drawn"])
    for table in (p, drawn):
        right = (table[column] > 0.5) == (table["contact_type"] == "clamping")
        assert right.mean() > 0.85
    np.testing.assert_allclose(drawn[["p_chain_0", "p_chain_1", "p_chain_2"]].sum(axis=1), 1.0)


def test_planned_searches_choose_and_score_as_grid_search_cv(robot):
    """Searches sharing one pool score, rank and choose as scikit-learn's GridSearchCV,
    its refit is theirs, and their fold networks are the fits without each unit."""
    samples = synthetic_samples(n=500, configurations=("a", "b", "c"))
    y = (samples["contact_type"] == "clamping").to_numpy().astype(int)
    groups = samples["configuration"].to_numpy()
    config = TrainingConfig(n_jobs=2, cv_blocks=0)
    pipe = contact_type_classifier(max_iter=40)
    clamped = samples[y == 1]
    plans = [
        search_plan(pipe, samples, y, groups, robot, config),
        search_plan(
            chain_classifier(robot, max_iter=40),
            clamped,
            clamped["chain"],
            groups[y == 1],
            robot,
            config,
        ),
    ]
    results = run_searches(plans, config)
    for plan, result in zip(plans, results, strict=True):
        reference = GridSearchCV(
            plan.pipeline, plan.grid, scoring="balanced_accuracy", cv=LeaveOneGroupOut()
        ).fit(plan.X, plan.y, groups=plan.groups)
        np.testing.assert_array_equal(result.mean_scores, reference.cv_results_["mean_test_score"])
        np.testing.assert_array_equal(result.ranks, reference.cv_results_["rank_test_score"])
        assert result.best_params == reference.best_params_
        refit = clone(result.best_estimator()).fit(plan.X, plan.y)
        np.testing.assert_array_equal(
            refit.predict_proba(plan.X), reference.best_estimator_.predict_proba(plan.X)
        )
        assert plan.fold_names == ["a", "b", "c"]
        kept = plan.X["configuration"] != "b"
        without_b = clone(result.best_estimator()).fit(plan.X[kept], plan.y[kept.to_numpy()])
        np.testing.assert_array_equal(
            result.fold_model("b").predict_proba(plan.X), without_b.predict_proba(plan.X)
        )
    table = results[0].table("all", "contact_type")
    assert table["chosen"].sum() >= 1 and len(table) == len(plans[0].candidates)


def test_identical_fits_are_made_once():
    """Fits that agree in parameters, samples and labels are one fit; any difference in
    the three is another."""
    X = synthetic_samples(n=300)
    y = (X["contact_type"] == "clamping").to_numpy().astype(int)
    rows = np.arange(0, 300, 2)
    net = contact_type_classifier(max_iter=20)
    fits = [
        Fit(clone(net), X, y),
        Fit(clone(net), X.copy(), y.copy()),  # the same content in other objects
        Fit(clone(net).set_params(mlp__random_state=1), X, y),
        Fit(clone(net), X, y[rows], rows),
        Fit(clone(net), X.iloc[rows], y[rows]),  # the same samples, taken before
        Fit(clone(net), X, 1 - y),
        # the same values under other column names: another table
        Fit(
            clone(net),
            X.rename(columns={"F_ext_hat_x": "F_ext_hat_y", "F_ext_hat_y": "F_ext_hat_x"}),
            y,
        ),
    ]
    fitted = fit_unique(fits, n_jobs=1)
    assert fitted[0] is fitted[1] and fitted[3] is fitted[4]
    assert len({id(f) for f in fitted}) == 5
    alone = clone(net).fit(X.iloc[rows], y[rows])
    np.testing.assert_array_equal(fitted[3].predict_proba(X), alone.predict_proba(X))


def test_a_failed_candidate_ranks_with_the_worst_as_in_grid_search_cv():
    scores = np.array([[0.5, 0.5], [np.nan, 0.6], [0.7, 0.7], [0.5, 0.5]])
    result = SearchResult(None, scores, [])
    np.testing.assert_array_equal(result.ranks, [2, 4, 1, 2])
    assert result.best_index == 2
    assert (SearchResult(None, np.full((2, 2), np.nan), []).ranks == 1).all()


@pytest.mark.slow
def test_grid_search_runs_on_a_dask_cluster(robot):
    distributed = pytest.importorskip("distributed")

    X = synthetic_samples(n=400)
    y = (X["contact_type"] == "clamping").to_numpy().astype(int)
    groups = X["configuration"].to_numpy()
    pipe = contact_type_classifier(max_iter=60)
    (local,) = run_searches(
        [search_plan(pipe, X, y, groups, robot, TrainingConfig(n_jobs=1))],
        TrainingConfig(n_jobs=1),
    )
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        config = TrainingConfig(scheduler=cluster.scheduler_address)
        (remote,) = run_searches([search_plan(pipe, X, y, groups, robot, config)], config)
    assert remote.best_params == local.best_params
    np.testing.assert_allclose(remote.mean_scores, local.mean_scores)


def test_spatial_blocks_group_nearby_configurations(robot):
    # six configurations: three around (-0.1, 0), three around (+0.1, 0.05, 10 deg)
    centres = {
        "a": (-0.1, 0.0, 0.0),
        "b": (-0.09, 0.01, 0.02),
        "c": (-0.11, -0.01, -0.02),
        "d": (0.1, 0.05, 0.17),
        "e": (0.11, 0.06, 0.19),
        "f": (0.09, 0.04, 0.15),
    }
    rng = np.random.default_rng(0)
    configuration = np.repeat(list(centres), 50)
    poses = np.array([centres[c] for c in configuration]) + rng.normal(0.0, 0.002, (300, 3))
    samples = pd.DataFrame(poses, columns=["x_hat_x", "x_hat_y", "x_hat_phi"])
    splitter = SpatialBlocks(2, robot)
    blocks = splitter.blocks(samples, configuration)
    by_configuration = pd.Series(blocks).groupby(configuration).unique()
    assert all(len(b) == 1 for b in by_configuration)  # a configuration stays whole
    left, right = {by_configuration[c][0] for c in "abc"}, {by_configuration[c][0] for c in "def"}
    assert len(left) == len(right) == 1 and left != right
    # as a scikit-learn splitter: one fold per block, its configurations held out whole
    folds = list(splitter.split(samples, groups=configuration))
    assert len(folds) == splitter.get_n_splits() == 2
    held_out = [set(configuration[test]) for _, test in folds]
    assert sorted(map(sorted, held_out)) == [list("abc"), list("def")]
    for train, test in folds:
        assert not set(configuration[train]) & set(configuration[test])
        assert len(train) + len(test) == len(samples)
    scores = cross_val_score(
        DummyClassifier(), samples, configuration, groups=configuration, cv=splitter
    )
    assert len(scores) == 2
    with pytest.raises(ConfigError, match="3 spatial blocks of 2 configurations"):
        SpatialBlocks(3, robot).blocks(samples.iloc[:100], configuration[:100])


def test_spatial_blocks_scale_the_rotation_by_the_robots_coupling_radius(robot):
    """Two pairs of configurations, apart in position by 0.02 m and in rotation by 0.1
    rad: blocks pair them by position where a rotation counts with a small coupling
    radius, by rotation where with a large one."""
    centres = {"a": (0.0, 0.0), "b": (0.02, 0.0), "c": (0.0, 0.1), "d": (0.02, 0.1)}
    configuration = np.repeat(list(centres), 10)
    poses = np.array([centres[c] for c in configuration])
    samples = pd.DataFrame({"x_hat_x": poses[:, 0], "x_hat_y": 0.0, "x_hat_phi": poses[:, 1]})
    assert robot.coupling_radius == pytest.approx(0.107, abs=1e-6)  # configs/imes_3rrr.toml

    def pairs(radius):
        legs = tuple(
            replace(leg, coupling=radius / 0.107 * np.asarray(leg.coupling)) for leg in robot.legs
        )
        blocks = SpatialBlocks(2, robot.with_changes(legs=legs)).blocks(samples, configuration)
        by_configuration = pd.Series(blocks).groupby(configuration).first()
        return sorted(sorted(g.index) for _, g in by_configuration.groupby(by_configuration))

    assert pairs(0.107) == [["a", "c"], ["b", "d"]]  # 0.0107 m of rotation < 0.02 m
    assert pairs(1.0) == [["a", "b"], ["c", "d"]]  # 0.1 m of rotation > 0.02 m


def test_grid_search_folds_by_block_when_asked(robot):
    samples = synthetic_samples(n=600, configurations=("a", "b", "c", "d", "e", "f"))
    y = (samples["contact_type"] == "clamping").to_numpy().astype(int)
    configurations = samples["configuration"].to_numpy()
    plan = search_plan(
        contact_type_classifier(), samples, y, configurations, robot, TrainingConfig(cv_blocks=3)
    )
    assert len(plan.splits) == 3 and all(n.startswith("block_") for n in plan.fold_names)
    plan = search_plan(
        contact_type_classifier(), samples, y, configurations, robot, TrainingConfig(cv_blocks=0)
    )
    assert plan.fold_names == list("abcdef")  # one fold per configuration, as the paper
    one = samples.assign(configuration="a")
    plan = search_plan(
        contact_type_classifier(), one, y, one["configuration"], robot, TrainingConfig()
    )
    assert plan.fold_names == ["events_0", "events_1"]  # one configuration: whole events
    for train, test in plan.splits:
        assert not set(one["event_id"].iloc[train]) & set(one["event_id"].iloc[test])


def test_held_out_blocks_keep_each_samples_configuration(robot):
    """With cv_blocks the held-out unit is a block of nearby configurations: each block
    is predicted by models that saw none of its configurations."""
    configurations = {"a": -0.1, "b": -0.09, "c": -0.11, "d": 0.1, "e": 0.09, "f": 0.11}
    samples = synthetic_samples(n=900, configurations=tuple(configurations))
    samples["x_hat_x"] = samples["configuration"].map(configurations) + 0.001 * np.sin(
        np.arange(len(samples))
    )
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(decimate=1, n_jobs=1, ensemble_members=0, cv_blocks=2)
    units = held_out_units(with_history, robot, config)
    assert units.by_blocks and units.names == ("block_0", "block_1")
    own = units.samples["configuration"]  # a sample's unit beside it, not in its place
    pd.testing.assert_series_equal(own, with_history.loc[own.index, "configuration"])
    assert units.samples.groupby(UNIT)["configuration"].nunique().tolist() == [3, 3]
    p = leave_one_unit_out(with_history, robot, config).predictions
    assert set(p["configuration"]) == {"block_0", "block_1"}
    members = p.groupby("configuration")["pose_configuration"].unique().map(set)
    assert sorted(map(sorted, members)) == [["a", "b", "c"], ["d", "e", "f"]]
    assert p["p_clamping"].between(0, 1).all()


def test_the_learning_curve_trains_on_nested_subsets_of_the_training_poses(robot):
    """Each point's networks saw ``n`` of the training configurations only (the first
    ``n`` of one permutation), predict the held-out unit, and are tuned on blocks of
    those ``n``; the last point is the evaluation itself."""
    configurations = {"a": -0.1, "b": -0.09, "c": 0.0, "d": 0.01, "e": 0.1, "f": 0.11}
    samples = synthetic_samples(n=1800, configurations=tuple(configurations))
    samples["x_hat_x"] = samples["configuration"].map(configurations)
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(
        decimate=1, n_jobs=1, ensemble_members=0, cv_blocks=3, learning_curve=(1, 2, 3, 7)
    )
    result = leave_one_unit_out(with_history, robot, config)
    curve, inner = result.curve_predictions, result.curve_inner_predictions
    points = curve.groupby("every_configuration")["training_configurations"].unique()
    # 1: nothing to tune on; 7 > 4: more than there are
    assert sorted(points[False]) == [2, 3] and list(points[True]) == [4]
    for (unit, n), group in curve.groupby(["configuration", "training_configurations"]):
        own = result.predictions[result.predictions["configuration"] == unit]
        assert sorted(group["sample"]) == sorted(own["sample"])
        if n == 4:  # the evaluation's own predictions
            assert np.array_equal(
                group["p_clamping_time_course"].to_numpy(),
                own["p_clamping_time_course"].to_numpy(),
            )
    pose = with_history["configuration"]
    for (outer, n), group in inner.groupby(["outer", "training_configurations"]):
        held_out_poses = set(
            result.predictions.loc[result.predictions["configuration"] == outer, "sample"]
            .map(pose)
            .unique()
        )
        tuned_on = set(pose.loc[group["sample"]].unique())
        assert not tuned_on & held_out_poses
        assert len(tuned_on) == n
    seen = inner.groupby(["outer", "training_configurations"])["sample"].agg(
        lambda rows: set(pose.loc[rows])
    )
    for outer in seen.index.get_level_values("outer").unique():
        assert seen[(outer, 2)] < seen[(outer, 3)] < seen[(outer, 4)]  # nested


def test_every_column_the_evaluation_writes_is_in_the_prediction_schema(robot):
    """With blocks, deep ensembles, inner predictions and a further draw, the evaluation
    writes every column of each prediction table's schema and no other."""
    configurations = {"a": -0.1, "b": -0.09, "c": 0.0, "d": 0.01, "e": 0.1, "f": 0.11}
    samples = synthetic_samples(n=900, configurations=tuple(configurations))
    samples["x_hat_x"] = samples["configuration"].map(configurations)
    events = samples.groupby("event_id").head(1)
    history = events.assign(t=events["t"] - 0.1, contact_detected=False, contact_points=0)
    with_history = pd.concat([history, samples]).reset_index(drop=True)
    config = TrainingConfig(
        decimate=2,
        n_jobs=1,
        ensemble_members=2,
        cv_blocks=3,
        draws=2,
        learning_curve=(),
        feature_ablation=False,
    )
    result = leave_one_unit_out(with_history, robot, config)
    written = {
        "predictions": result.predictions,
        "inner_predictions": result.inner_predictions,
        "draw_predictions": result.draw_predictions,
    }
    for name, table in written.items():
        check_prediction_columns(table, name, name)
        assert list(table.columns) == [c.name for c in PREDICTION_TABLES[name].columns], name
