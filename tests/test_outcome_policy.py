"""The outcome policy: its model's targets from the branches, its model file read by the
monitor without scikit-learn, its choice among the reactions, and its tuning."""

import json

import numpy as np
import pandas as pd
import pytest

from prcontact.control.reactions import Action
from prcontact.errors import ConfigError, ModelFileError
from prcontact.learn.outcome_model import (
    fit_outcome_model,
    outcome_targets,
    save_outcome_model,
    training_rows,
)
from prcontact.monitor.config import DecisionConfig, MonitorConfig, require_model_files
from prcontact.monitor.networks import (
    OUTCOME_INPUTS,
    TICK_STATE,
    digest,
    load_model,
)
from prcontact.monitor.policy import (
    OUTCOME_REACTIONS,
    OUTCOME_TARGETS,
    OutcomePolicy,
    outcome_choices,
    outcome_costs,
)
from prcontact.safety.per_contact import OUTCOME_PRICES, monitor_outcome_prices
from test_outcome_tuning import contacts

N_REACTIONS = len(OUTCOME_REACTIONS)


def synthetic_table(n=1500, seed=0):
    """Classified samples of contacts of three samples each, with every input of the
    outcome model and their branches' outcomes by a law of the true class: the retraction
    frees a collision at once and harms a clamping; the opening of the clamped chain frees
    it, any other opening harms; zero-g frees only where the robot is pushed along -x. The
    probabilities say clamping above 0.5 for clampings, and the clamped chain, mostly."""
    rng = np.random.default_rng(seed)
    event = np.arange(n) // 3
    contacts = event[-1] + 1
    clamping = (rng.uniform(size=contacts) < 0.5)[event]
    chain = np.where(clamping, rng.integers(0, 3, contacts)[event], -1)
    p_clamping = np.where(clamping, rng.uniform(0.4, 0.99, n), rng.uniform(0.01, 0.6, n))
    p_chain = rng.dirichlet(np.ones(3), n)
    p_chain[clamping, chain[clamping]] += 2.0
    p_chain /= p_chain.sum(axis=1, keepdims=True)
    table = pd.DataFrame(
        {
            "sample": np.arange(n),
            "event_id": event,
            "configuration": rng.choice(["a", "b", "c"], contacts)[event],
            "t_since_detection": np.tile([0.0, 0.02, 0.04], n // 3 + 1)[:n],
            "contact_type": np.where(clamping, "clamping", "collision"),
            "chain": chain,
            "p_clamping": p_clamping,
            **{f"p_chain_{j}": p_chain[:, j] for j in range(3)},
            "F_ext_hat_x": rng.normal(0, 20, n),
            "F_ext_hat_y": rng.normal(0, 20, n),
            "F_ext_hat_phi": rng.normal(0, 2, n),
            "x_hat_x": rng.uniform(-0.1, 0.1, n),
            "x_hat_y": rng.uniform(-0.1, 0.1, n),
            "x_hat_phi": rng.uniform(-0.3, 0.3, n),
        }
    )
    soft = table["F_ext_hat_x"].to_numpy() < 0
    t = table["t_since_detection"].to_numpy()
    opens = {k: clamping & (chain == k - 1) for k in (1, 2, 3)}
    releases = pd.DataFrame(
        {
            "retraction": np.where(clamping, np.nan, t + 0.02),
            **{f"structure_opening_{k}": np.where(opens[k], t + 0.05, np.nan) for k in opens},
            "zero_g": np.where(soft, t + 0.1, np.nan),
            "instant": 0.0,
        },
        index=table["sample"],
    )
    harm = pd.DataFrame(
        {"retraction": clamping, **{f"structure_opening_{k}": ~opens[k] for k in opens}},
        index=table["sample"],
    )
    return table, harm, releases


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    table, harm, releases = synthetic_table()
    targets = outcome_targets(table, harm, releases)
    pipeline = fit_outcome_model(*training_rows(table, targets), random_state=0)
    path = save_outcome_model(
        tmp_path_factory.mktemp("outcome") / "outcome_model.json", pipeline, {"test": True}
    )
    return table, targets, pipeline, path


def test_the_targets_are_what_each_branch_did():
    samples = pd.DataFrame({"sample": [1, 2, 3]})
    releases = pd.DataFrame(
        {
            "retraction": [0.1, 0.2, 0.05],
            "structure_opening_1": [np.nan, 0.13, 0.05],
            "structure_opening_2": [0.31, 0.3, 0.05],
            "structure_opening_3": 0.05,
            "zero_g": [np.nan, 0.05, 0.05],
            "instant": [0.0, 0.02, np.nan],  # sample 3's event has no branches
        },
        index=[1, 2, 3],
    )
    harm = pd.DataFrame(False, index=[1, 2, 3], columns=list(OUTCOME_REACTIONS[:-1]))
    harm.loc[2, "structure_opening_1"] = True
    Y = pd.DataFrame(outcome_targets(samples, harm, releases), columns=list(OUTCOME_TARGETS))
    assert Y.loc[0, "late_130ms_retraction"] == 0 and Y.loc[0, "late_300ms_retraction"] == 0
    # never released within the branch: late by both deadlines
    assert Y.loc[0, "late_130ms_structure_opening_1"] == 1
    assert Y.loc[0, "late_300ms_structure_opening_1"] == 1
    assert Y.loc[0, "late_300ms_structure_opening_2"] == 1  # 310 ms
    assert Y.loc[1, "late_130ms_retraction"] == 1 and Y.loc[1, "late_300ms_retraction"] == 0
    assert Y.loc[1, "late_300ms_structure_opening_2"] == 0  # at 300 ms is within it
    assert Y.loc[1, "danger_structure_opening_1"] == 1 and Y.loc[1, "danger_retraction"] == 0
    assert Y.loc[0, "late_130ms_zero_g"] == 1 and Y.loc[1, "late_130ms_zero_g"] == 0
    assert Y.loc[2].isna().all()


def test_the_monitor_reads_the_model_file_to_the_offline_probabilities(fitted):
    table, _, pipeline, path = fitted
    model = load_model(path)
    assert model.kind == "outcome" and tuple(model.classes) == OUTCOME_TARGETS
    assert tuple(model.features) == OUTCOME_INPUTS
    X, _, _ = training_rows(table, outcome_targets(table, *synthetic_table()[1:]))
    np.testing.assert_allclose(
        model.predict_proba_features(X), pipeline.predict_proba(X), rtol=0, atol=1e-12
    )


def test_the_model_learns_what_each_reaction_does(fitted):
    """On new samples of the same law, the model ranks the outcomes it was taught."""
    _, _, pipeline, _ = fitted
    table, harm, releases = synthetic_table(seed=1)
    X, Y, _ = training_rows(table, outcome_targets(table, harm, releases))
    predicted = pipeline.predict_proba(X)
    accuracy = ((predicted > 0.5) == (Y == 1)).mean(axis=0)
    assert accuracy.min() > 0.85, dict(zip(OUTCOME_TARGETS, accuracy.round(3), strict=True))


def test_streaming_the_policy_decides_as_the_table(fitted):
    table, _, _, path = fitted
    policy = OutcomePolicy(load_model(path), price=1.0, probability="p_clamping")
    action, chain = policy.decide(table)
    order = table.sort_values(["event_id", "t_since_detection"], kind="stable")
    seen = set()
    for event, rows in order.groupby("event_id"):
        policy.reset()
        for i, row in rows.iterrows():
            state = row[list(TICK_STATE)].to_numpy(dtype=float)
            got, got_chain = policy.update(
                row["p_clamping"], row[["p_chain_0", "p_chain_1", "p_chain_2"]].to_numpy(), state
            )
            assert (int(got), got_chain) == (action[i], chain[i]), (event, i)
            seen.add(int(got))
    assert seen >= {int(Action.RETRACTION), int(Action.STRUCTURE_OPENING)}
    # without the tick's state, or with a value that is not finite: no reaction
    policy.reset()
    assert policy.update(0.9, np.array([1.0, 0.0, 0.0]))[0] == Action.NONE
    bad = np.full(7, np.nan)
    assert policy.update(0.9, np.array([1.0, 0.0, 0.0]), bad)[0] == Action.NONE


def test_the_choice_weighs_the_missed_deadlines_against_harm():
    # retraction: frees by 130 ms but harms for sure; opening 1: frees only by 300 ms,
    # harmless; zero-g never frees; the other openings never free and harm
    late_130 = [0.0, 1.0, 1.0, 1.0, 1.0]
    late_300 = [0.0, 0.0, 1.0, 1.0, 1.0]
    harm = [1.0, 0.0, 1.0, 1.0]
    predicted = np.array([late_130 + late_300 + harm])
    np.testing.assert_allclose(outcome_costs(predicted, 0.5)[0], [0.5, 1.0, 2.5, 2.5, 2.0])
    chosen = outcome_choices(predicted, [0.0, 0.5, 0.99, 1.01, 1e4])[0]
    assert list(chosen) == [0, 0, 0, 1, 1]
    # only zero-g is harmless: at a high price it is chosen
    predicted = np.array([[0.0] * 5 + [0.0] * 5 + [1.0] * 4])
    assert list(outcome_choices(predicted, [0.0, 10.0])[0]) == [0, N_REACTIONS - 1]
    # ties go to the first; a probability that is not finite chooses nothing
    assert outcome_choices(np.zeros((1, 14)), [1.0])[0, 0] == 0
    assert outcome_choices(np.full((1, 14), np.nan), [1.0])[0, 0] == -1


def test_the_outcome_policy_is_tuned_like_the_thresholds():
    """With outcome probabilities that know the branches, the policy opens the clamped
    chain at detection: every contact free by 60 ms, none harmed (the thresholds must wait
    40 ms for the evidence and free the clamping at 100 ms)."""
    predictions, harm, releases = contacts()
    known = pd.DataFrame(
        outcome_targets(predictions, harm, releases),
        index=predictions.index,
        columns=list(OUTCOME_TARGETS),
    )
    table = monitor_outcome_prices(
        predictions, {"harm": harm}, "p", known, releases, (0.0, 0.04), ("zero_g",), eps=0.0
    )
    assert list(table["price"]) == list(np.repeat(OUTCOME_PRICES, 2))  # at both deadlines
    at = table.set_index(["price", "deadline"])
    # price 0 minds only the release: the retraction frees the clamping sooner, and harms
    assert at.loc[(0.0, 0.0), "harmed"] == 0.5 and not at.loc[(0.0, 0.0), "admissible"]
    chosen = table[table["recommended"]].iloc[0]
    assert chosen["price"] == max(OUTCOME_PRICES)  # ties: the larger price
    assert chosen["released_130ms"] == 1.0 and chosen["harmed"] == 0.0
    assert chosen["t_free_max"] == pytest.approx(0.06)  # decided at detection, either deadline


def test_a_model_for_other_targets_is_refused(fitted, tmp_path):
    _, _, pipeline, _ = fitted
    path = save_outcome_model(tmp_path / "m.json", pipeline, {})
    model = load_model(path)
    other = model.__class__(**{**model.__dict__, "classes": np.array(OUTCOME_TARGETS[::-1])})
    with pytest.raises(ValueError, match="learn it again with prcontact compare"):
        OutcomePolicy(other, 1.0)
    with pytest.raises(ValueError, match="must be finite"):
        OutcomePolicy(model, np.inf)
    # an outcome model's inputs are not a classifier's: a foreign input is refused on load
    document = json.loads(path.read_text())
    document["payload"]["features"][0] = "qp_1"
    document["sha256"] = digest(document["payload"])
    path.write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match="does not match the model schema"):
        load_model(path)


def test_the_monitor_file_of_an_outcome_policy_is_checked(tmp_path):
    with pytest.raises(ConfigError, match=r"needs decision\.price"):
        DecisionConfig(kind="outcome")
    with pytest.raises(ConfigError, match="needs outcome_model"):
        MonitorConfig(decision=DecisionConfig(kind="outcome", price=1.0))
    config = MonitorConfig(
        decision=DecisionConfig(kind="outcome", price=1.0), outcome_model="outcome.json"
    )
    assert config.model_files()[-1] == "outcome.json"
    for name in config.model_files()[:-1]:
        (tmp_path / name).write_text("{}")
    with pytest.raises(ConfigError, match=r"outcome\.json: no model file"):
        require_model_files(tmp_path, config)
    # a job refuses a damaged file too (the monitor itself would fall back at every tick)
    (tmp_path / "outcome.json").write_text("{}")
    first = config.model_files()[0]
    with pytest.raises(ModelFileError, match=rf"{first}: not a prcontact model file"):
        require_model_files(tmp_path, config)
