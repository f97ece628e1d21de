"""The expected-harm policy: streamed equal to offline, the Bayes decision of its
Lagrangian, its harm table, its configuration and its tuning on training data."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.special import expit

from prcontact.control.reactions import CLASS_REACTIONS, Action
from prcontact.errors import ConfigError
from prcontact.monitor.config import (
    CheckConfig,
    DecisionConfig,
    HarmTable,
    MonitorConfig,
    load_monitor_config,
)
from prcontact.monitor.policy import HARM_CLASSES, ExpectedHarmPolicy
from prcontact.safety.certify import LTT_PRICES, certify_price
from prcontact.safety.decision import SequentialPolicy, outcome_rates, predict_action
from prcontact.safety.expected_harm import PRICES, decode_harm_table, harm_table
from prcontact.safety.fronts import policy_points
from prcontact.safety.operating_points import tuned_operating_points

# what each reaction does to each class (rows collision, clamping of chain 1-3): a
# retraction often closes a clamping, an opening of the wrong chain sometimes, and the
# correct reaction seldom harms
HARM = np.array(
    [
        [0.02, 0.10, 0.15, 0.30],
        [0.60, 0.05, 0.40, 0.10],
        [0.50, 0.30, 0.05, 0.30],
        [0.70, 0.05, 0.40, 0.05],
    ]
)


def calibrated(n, seed, harm=HARM):
    """Samples whose class is drawn from the stated probabilities and whose reactions harm
    it as often as ``harm`` says (the harm definition: the correct reaction too)."""
    rng = np.random.default_rng(seed)
    p = expit(rng.normal(0.0, 2.0, n))
    p_chain = rng.dirichlet([1.0, 1.0, 1.0], n)
    P = np.column_stack([1.0 - p, p[:, None] * p_chain])
    row = (rng.uniform(size=n)[:, None] > np.cumsum(P, axis=1)).sum(axis=1).clip(0, 3)
    danger = pd.DataFrame(rng.uniform(size=(n, 4)) < harm[row], columns=list(CLASS_REACTIONS))
    predictions = pd.DataFrame(
        {
            "sample": np.arange(n),
            "event_id": np.arange(n) // 10,
            "configuration": np.where(np.arange(n) % 2 == 0, "a", "b"),
            "t_since_detection": (np.arange(n) % 10) * 0.01,
            "contact_type": np.where(row > 0, "clamping", "collision"),
            "chain": row - 1,
            "p_clamping": p,
            **{f"p_chain_{j}": p_chain[:, j] for j in range(3)},
        }
    )
    return predictions, danger


def test_streaming_a_contact_decides_as_the_table_does():
    predictions, _ = calibrated(600, seed=1)
    for evidence in (False, True):
        for price in (0.0, 0.3, 2.0, 30.0, np.inf):
            policy = ExpectedHarmPolicy(HARM, price, evidence=evidence)
            action, chain = policy.decide(predictions)
            for event, rows in predictions.groupby("event_id"):
                policy.reset()
                for i, row in rows.iterrows():
                    p_chain = row[["p_chain_0", "p_chain_1", "p_chain_2"]].to_numpy(float)
                    got = policy.update(row["p_clamping"], p_chain)
                    assert got == (Action(action[i]), chain[i]), (event, price, evidence)
    # price 0: the most probable optimal reaction always; inf: never a reaction
    action, _ = ExpectedHarmPolicy(HARM, 0.0).decide(predictions)
    assert np.all(action != Action.NONE)
    action, _ = ExpectedHarmPolicy(HARM, np.inf).decide(predictions)
    assert np.all(action == Action.NONE)


def test_ties_break_the_same_way_streamed_and_in_a_table():
    """Rounded probabilities and tables make exact ties (the prior's 0.5, a saturated or
    even chain vote); the scalar tick and the table round apart, and must not decide apart."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        harm = rng.choice([0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0], size=(4, 4))
        p = rng.choice([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0], size=20)
        p_chain = rng.choice([0.1, 0.2, 1 / 3, 0.5, 0.7], size=(20, 3))
        p_chain /= p_chain.sum(axis=1, keepdims=True)
        X = pd.DataFrame({"p_clamping": p, **{f"p_chain_{j}": p_chain[:, j] for j in range(3)}})
        for price in (0.0, 0.3, 0.7, 1.0, 3.0):
            policy = ExpectedHarmPolicy(harm, price)
            action, chain = policy.decide(X)
            for i in range(len(X)):
                got = policy.update(p[i], p_chain[i])
                assert got == (Action(action[i]), chain[i]), (harm, p[i], p_chain[i], price)


def test_it_opens_the_safer_chain_where_the_likelier_one_harms():
    # clamping almost sure, chain 2 a bit likelier than chain 1, but opening chain 2
    # harms a clamping of chain 1 (0.4) far more than opening chain 1 harms chain 2 (0.3)
    # ... and chain 3's opening harms neither much
    harm = HARM.copy()
    harm[1:, 2] = [0.9, 0.05, 0.9]
    policy = ExpectedHarmPolicy(harm, 1.0)
    action, chain = policy.update(0.99, np.array([0.45, 0.5, 0.05]))
    assert action == Action.STRUCTURE_OPENING and chain == 0  # not the likeliest, 1
    assert policy.cost_ < 0.0 and policy.score_ == 0.99
    assert policy.update(np.nan, np.array([0.45, 0.5, 0.05])) == (Action.NONE, -1)


def test_it_is_the_bayes_decision_of_optimal_minus_price_times_harm():
    """On calibrated probabilities, no class-wise threshold pair earns more R_opt - price *
    R_danger than the expected-harm policy with the learned harm table (even chosen in
    hindsight on the same samples), and by a wide margin where harm is dear."""
    predictions, danger = calibrated(60_000, seed=2)
    learned = harm_table(predictions, danger)
    np.testing.assert_allclose(learned, HARM, atol=0.03)  # it learns what the data do
    points = policy_points(predictions, danger)
    pooled = points[points["configuration"] == "all"]
    thresholds = pooled[pooled["method"] == "class_wise"]
    # prices of the family's grid, so that its points are the same policy
    for price in PRICES[[9, 10, 12, 14, 16]]:  # 0.32, 0.46, 1, 2.2, 4.6
        rates = outcome_rates(
            predict_action(ExpectedHarmPolicy(learned, price), predictions), predictions, danger
        )
        ours = rates["R_opt"] - price * rates["R_danger"]
        best = (thresholds["R_opt"] - price * thresholds["R_danger"]).max()
        assert ours > best + (0.01 if price >= 2.0 else 0.0), price
        # and its own family's point at that price is the same policy
        family = pooled[pooled["method"] == "expected_harm"].set_index("price")
        for key in ("R_opt", "R_danger", "R_fb"):
            assert family.loc[price, key] == pytest.approx(rates[key], abs=1e-12)


def test_the_harm_table_counts_each_class_with_a_prior():
    samples = pd.DataFrame(
        {
            "sample": [0, 1, 2, 3],
            "contact_type": ["collision", "collision", "clamping", "clamping"],
            "chain": [-1, -1, 0, 0],
        }
    )
    danger = pd.DataFrame(
        [[False, True, True, False], [False, False, True, False]]
        + [[True, False, True, True], [True, False, False, True]],
        columns=list(CLASS_REACTIONS),
    )
    table = harm_table(samples, danger)
    # (harmed + 1/2) / (samples + 1)
    np.testing.assert_allclose(table[0], np.array([0, 1, 2, 0]) / 3 + 0.5 / 3)
    np.testing.assert_allclose(table[1], np.array([2, 0, 1, 2]) / 3 + 0.5 / 3)
    np.testing.assert_allclose(table[2:], 0.5)  # no sample: as likely harmful as not


def test_bad_tables_and_prices_are_refused_with_their_reason():
    with pytest.raises(ValueError, match=r"4 rows \(collision, clamping_1"):
        ExpectedHarmPolicy(np.zeros((3, 4)), 1.0)
    with pytest.raises(ValueError, match=r"every entry in \[0, 1\]"):
        ExpectedHarmPolicy(HARM * 2.0, 1.0)
    with pytest.raises(ValueError, match=r"price = -1\.0 must be >= 0"):
        ExpectedHarmPolicy(HARM, -1.0)
    with pytest.raises(ConfigError, match=r"needs a \[decision\.harm\] table and decision\.price"):
        DecisionConfig(kind="expected_harm", price=3.0)
    with pytest.raises(ConfigError, match=r"harm.clamping_2 = \[0.1, 1.5, 0.1, 0.1\]"):
        HarmTable(*HARM[:2], (0.1, 1.5, 0.1, 0.1), HARM[3])


def test_a_monitor_file_names_the_expected_harm_policy(tmp_path):
    rows = "\n".join(
        f"{name} = {values.tolist()}" for name, values in zip(HARM_CLASSES, HARM, strict=True)
    )
    path = tmp_path / "monitor.toml"
    path.write_text(
        f'[decision]\nkind = "expected_harm"\nprice = 4.0\n\n[decision.harm]\n{rows}\n'
    )
    policy = load_monitor_config(path).decision.policy()
    assert isinstance(policy, ExpectedHarmPolicy) and policy.price == 4.0
    np.testing.assert_array_equal(policy.harm, HARM)
    assert policy.evidence  # the monitor's default
    path.write_text(f'[decision]\nkind = "expected_harm"\n\n[decision.harm]\n{rows}\n')
    with pytest.raises(ConfigError, match=r"decision\.price"):
        load_monitor_config(path)


@pytest.mark.parametrize(
    "decision",
    [
        DecisionConfig(),
        DecisionConfig(t_low=0.2, t_high=0.95, evidence=False, deadline=0.0, fallback="zero_g"),
        DecisionConfig(
            kind="expected_harm",
            price=3162.2776601683795,
            harm=HarmTable(*(tuple(float(h) for h in row) for row in HARM)),
        ),
        DecisionConfig(kind="outcome", price=10.0, deadline=0.02),
    ],
    ids=["defaults", "threshold", "expected_harm", "outcome"],
)
def test_a_monitor_file_written_reads_back_equal(decision, tmp_path):
    config = MonitorConfig(
        decision=decision,
        checks=CheckConfig(passive_range_deg=(3.0, 177.0), coupling_tolerance=0.002),
        contact_models=("a.json", "b.json"),
        outcome_model="../compare/outcome_model.json" if decision.kind == "outcome" else "",
    )
    path = tmp_path / "monitor.toml"
    path.write_text(config.to_toml("chosen by a test\nsecond line"))
    assert path.read_text().startswith("# chosen by a test\n# second line\n")
    assert load_monitor_config(path) == config


def test_tuning_learns_the_harm_table_and_price_on_the_training_configurations():
    """Tuned on configurations where the openings are harmless, the policy opens freely;
    a held-out configuration where they harm collisions breaks the budget, as it should
    be told (the table is what training saw, not what the test holds)."""
    safe = HARM.copy()
    safe[0, 1:] = 0.0
    train, train_danger = calibrated(20_000, seed=3, harm=safe)
    test, test_danger = calibrated(4_000, seed=4, harm=HARM)
    test["sample"] += len(train)
    test["configuration"] = "held_out"
    danger = pd.concat([train_danger, test_danger], ignore_index=True)
    inner = train.assign(outer="held_out")
    tuned = tuned_operating_points(inner, test, danger, eps=(0.05,), methods=("expected_harm",))
    row = tuned[tuned["configuration"] == "held_out"].iloc[0]
    learned = decode_harm_table(row["harm_table"])
    np.testing.assert_allclose(learned[0, 1:], 0.0, atol=0.002)
    assert np.isfinite(row["price"]) and row["price"] > 0
    assert not row["held"] and row["R_danger"] > 0.05
    # the per-contact decision goes through the same object
    policy = ExpectedHarmPolicy(learned, row["price"], evidence=False)
    decided = SequentialPolicy(policy, 0.1).predict_action(test)
    assert len(decided) == test["event_id"].nunique()


def test_learn_then_test_certifies_a_price_whose_budget_holds_on_fresh_samples():
    calibration, danger = calibrated(20_000, seed=5)
    fresh, fresh_danger = calibrated(20_000, seed=6)
    policy = ExpectedHarmPolicy(harm_table(calibration, danger), np.inf)
    price = certify_price(calibration, danger, policy, eps=0.02, delta=0.1)
    assert price is not None and price in LTT_PRICES
    rates = outcome_rates(
        predict_action(ExpectedHarmPolicy(policy.harm, price), fresh), fresh, fresh_danger
    )
    assert rates["R_danger"] <= 0.02 and rates["R_opt"] > 0.1
    # a looser budget certifies a price no higher (more reactions)
    loose = certify_price(calibration, danger, policy, eps=0.05, delta=0.1)
    assert loose is not None and loose <= price
    # 50 samples cannot certify 0.5 %
    assert certify_price(calibration.iloc[:50], danger, policy, eps=0.005, delta=0.1) is None
