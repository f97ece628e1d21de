"""The table of reactions, their targets, their counterfactual branches and their labels."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from prcontact.control.config import ReactionConfig
from prcontact.control.reactions import (
    CLASS_REACTIONS,
    FALLBACK,
    OPENINGS,
    REACTIONS,
    RETRACTION,
    Action,
    Mode,
    feasible,
    opening_target,
    reaction_for,
    reaction_target,
    retraction_target,
)
from prcontact.robot.config import load_robot_sets
from prcontact.safety.labels import (
    REACTION_COLUMNS,
    commanded_velocity,
    counterfactual_labels,
    geometric_danger,
)
from prcontact.safety.sweep import decisions
from prcontact.sim.bench import ClosedLoop
from prcontact.sim.branches import BranchOutcome, branch_reactions, run_branch
from prcontact.sim.campaign import Counterfactuals
from prcontact.sim.config import load_bench
from prcontact.sim.scenario import ACTION_NAMES, Scenario, load_scenario

X = np.array([0.05, -0.03, 0.2])
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench_inputs():
    """The example clamping scenario with its robot and bench files."""
    scenario, _ = load_scenario(ROOT / "configs" / "scenarios" / "clamping_chain1.toml")
    sets = load_robot_sets(ROOT / "configs" / "imes_3rrr.toml")
    return scenario, sets["model"], sets["plant"], load_bench(ROOT / "configs" / "bench.toml")


@pytest.mark.parametrize("keep", ["orientation", "position"])
@pytest.mark.parametrize("chain", [0, 1, 2])
def test_chain_joint_opening_opens_the_gap_by_the_configured_amount(imes, chain, keep):
    amount = 0.15 if keep == "orientation" else 0.05  # keeping P turns the platform a lot
    config = ReactionConfig(
        opening_passive_angle=amount, opening_active_angle=0.0, opening_keep=keep
    )
    target = opening_target(imes, X, chain, np.zeros(3), config)
    assert target.fraction == 1.0
    before, after = imes.inverse_kinematics(X), imes.inverse_kinematics(target.goal)
    # first priority: the chain's joints exactly (active held, the gap pi - qp opened)
    assert after.qa[chain] == pytest.approx(before.qa[chain], abs=1e-9)
    assert after.qp[chain] == pytest.approx(before.qp[chain] - amount, abs=1e-9)
    if keep == "orientation":
        assert target.goal[2] == pytest.approx(X[2], abs=1e-12)
    else:
        # the platform position as close as the one remaining freedom (a turn about the
        # fixed coupling point C_i) allows: no other orientation keeps it closer
        best = np.linalg.norm(target.goal[:2] - X[:2])
        C = imes.coupling_points(target.goal)[chain]
        b = C - target.goal[:2]
        for dphi in np.linspace(-0.3, 0.3, 61):
            c, s = math.cos(dphi), math.sin(dphi)
            p = C - np.array([c * b[0] - s * b[1], s * b[0] + c * b[1]])
            assert np.linalg.norm(p - X[:2]) >= best - 1e-12


def test_active_joint_moves_with_the_sign_of_the_external_torque(imes):
    config = ReactionConfig(opening_active_angle=0.05)
    F = np.array([30.0, -10.0, 1.0])
    tau_ext = imes.jacobian_x_qa(X).T @ F
    for chain in range(3):
        goal = opening_target(imes, X, chain, F, config).goal
        dqa = imes.inverse_kinematics(goal).qa[chain] - imes.inverse_kinematics(X).qa[chain]
        assert dqa == pytest.approx(0.05 * np.sign(tau_ext[chain]), abs=1e-9)


def test_platform_rotation_opens_the_chain(imes):
    config = ReactionConfig(opening_variant="platform_rotation")
    grad = imes.passive_angle_gradient(X)
    for chain in range(3):
        target = opening_target(imes, X, chain, np.zeros(3), config)
        dx = target.goal - X
        np.testing.assert_allclose(dx[:2], 0.0)
        assert abs(dx[2]) == pytest.approx(math.radians(10))
        assert grad[chain] @ dx < 0.0  # qp_j decreases: the gap opens


def test_retraction_goes_along_the_force_and_is_shortened_at_the_workspace_edge(imes):
    config = ReactionConfig(retraction_distance=0.3, workspace_radius=0.25)
    inside = retraction_target(
        imes, np.zeros(3), np.array([0.0, 20.0, 0.5]), replace(config, retraction_distance=0.2)
    )
    np.testing.assert_allclose(inside.goal, [0.0, 0.2, 0.0])
    assert inside.fraction == 1.0
    # from (0.1, 0, 0) along +x the edge |p| = 0.25 lies 0.15 m away: half the motion
    edge = retraction_target(imes, np.array([0.1, 0.0, 0.0]), np.array([20.0, 0.0, 0.0]), config)
    assert edge.fraction == pytest.approx(0.5)
    np.testing.assert_allclose(edge.goal, [0.25, 0.0, 0.0])
    assert feasible(imes, edge.goal, config)
    assert not feasible(imes, np.array([0.26, 0.0, 0.0]), config)
    none = retraction_target(imes, np.zeros(3), np.zeros(3), config)
    assert np.isnan(none.goal).all() and none.fraction == 0.0


def test_path_retraction_retraces_the_commanded_motion_rotation_included(imes):
    config = ReactionConfig(retraction_distance=0.1, retraction_direction="path")
    r = 0.107  # the coupling radius of configs/imes_3rrr.toml: a rotation's length
    xd_d = np.array([0.12, 0.0, 0.5 * 0.12 / r])  # half as much rotation as translation
    F = np.array([0.0, 30.0, 0.0])  # the force points elsewhere: the path decides
    target = retraction_target(imes, X, F, config, xd_d=xd_d)
    dx = target.goal - X
    assert target.fraction == 1.0
    np.testing.assert_allclose(np.cross(dx, xd_d), 0.0, atol=1e-12)  # along the path,
    assert dx @ xd_d < 0.0  # backwards,
    assert math.hypot(dx[0], dx[1], r * dx[2]) == pytest.approx(0.1, rel=1e-3)  # d_retr
    # standing still (or no commanded velocity at all): along the force, orientation held
    still = retraction_target(imes, X, F, config, xd_d=np.array([0.001, 0.0, 0.0]))
    np.testing.assert_allclose(still.goal, X + [0.0, 0.1, 0.0])
    np.testing.assert_allclose(retraction_target(imes, X, F, config).goal, still.goal)
    # and shortened at the workspace edge like any other retraction
    edge = retraction_target(
        imes,
        np.array([-0.1, 0.0, 0.0]),
        F,
        replace(config, workspace_radius=0.155),
        xd_d=np.array([0.2, 0.0, 0.0]),
    )
    assert edge.fraction == pytest.approx(0.5)
    np.testing.assert_allclose(edge.goal, [-0.15, 0.0, 0.0])


def test_an_opening_out_of_reach_is_shortened_not_left_to_the_watchdogs(imes):
    config = ReactionConfig(opening_passive_angle=0.9, opening_keep="orientation")
    for chain in range(3):
        target = opening_target(imes, X, chain, np.zeros(3), config)
        assert 0.0 < target.fraction < 1.0
        assert feasible(imes, target.goal, config)


def _sample(x_hat, x_true, F_hat, F_true, kind, chain, event=0, t=0.0, x_d=None):
    x_d = x_hat if x_d is None else x_d
    return {
        "event_id": event,
        "t": t,
        "mode": int(Mode.MOVE),
        **dict(zip(["x_d_x", "x_d_y", "x_d_phi"], x_d, strict=True)),
        **dict(zip(["x_hat_x", "x_hat_y", "x_hat_phi"], x_hat, strict=True)),
        **dict(zip(["x_true_x", "x_true_y", "x_true_phi"], x_true, strict=True)),
        **dict(zip(["F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi"], F_hat, strict=True)),
        **dict(zip(["F_ext_true_x", "F_ext_true_y", "F_ext_true_phi"], F_true, strict=True)),
        "contact_type": kind,
        "chain": chain,
    }


@pytest.mark.parametrize("direction", ["path", "force", "joint_torque"])
def test_the_compiled_goal_of_the_deciding_tick_is_the_batched_one(direction):
    # the stack's goal (compiled, one pose) against reaction_target (numpy, batched) in
    # states of the closed loop: moving or holding, every chain, both ways to keep the
    # platform, the active joint held or moved, shortened where the motion leaves reach
    sets = load_robot_sets(ROOT / "configs" / "imes_3rrr.toml")
    bench = load_bench(ROOT / "configs" / "bench.toml")
    rng = np.random.default_rng(7)
    compared = shortened = 0
    for trial in range(12):
        goal = (*rng.uniform(-0.12, 0.12, 2), rng.uniform(-0.4, 0.4))
        scenario = Scenario("goals", (0.0, 0.0, 0.0), goal, speed=0.3, duration=1.0)
        loop = ClosedLoop(scenario, sets["model"], sets["plant"], bench)
        loop.run(int(rng.integers(50, 900)))
        stack = loop.stack
        stack.output.F_ext_hat[:] = rng.normal(0.0, 15.0, 3) * [1.0, 1.0, 0.1]
        # the contact began up to 0.15 m back: some retractions go beyond d_retr
        stack.onset_pose[:] = stack.model.x - rng.uniform(0.0, 0.15, 3) * [1.0, 1.0, 0.5]
        for keep in ("orientation", "position"):
            reactions = replace(
                bench.stack.reactions,
                retraction_direction=direction,
                opening_keep=keep,
                opening_active_angle=0.02 * (trial % 2),
                retraction_distance=0.1 + 0.2 * (trial % 3 == 0),
            )
            stack.config = replace(stack.config, reactions=reactions)
            for reaction in [r for r in REACTIONS if r.class_specific]:
                got = stack.reaction_goal(reaction.action, reaction.chain)
                want = reaction_target(
                    reaction,
                    stack.batch_model,
                    stack.model.x,
                    stack.output.F_ext_hat,
                    reactions,
                    stack.model.J_x_qa,
                    stack.path_velocity,
                    stack.onset_pose,
                )
                if got is None:
                    assert not np.isfinite(want.goal).all()
                    continue
                assert got.fraction == float(want.fraction)
                np.testing.assert_allclose(got.goal, want.goal, rtol=0, atol=1e-12)
                compared += 1
                shortened += 0.0 < got.fraction < 1.0
    assert compared >= 80 and shortened > 0


def test_a_path_retraction_goes_beyond_the_contact_onset(imes):
    config = ReactionConfig(retraction_distance=0.1, retraction_direction="path")
    xd_d = np.array([0.2, 0.0, 0.0])
    F = np.array([0.0, 30.0, 0.0])
    for moved, d in ((0.002, 0.1), (0.08, 0.13), (0.12, 0.17)):  # max(d_retr, moved + 0.05)
        onset = X - [moved, 0.0, 0.0]
        target = retraction_target(imes, X, F, config, xd_d=xd_d, x_onset=onset)
        np.testing.assert_allclose(target.goal, X - [d, 0.0, 0.0], atol=1e-12)
    # a rotation counts with the coupling radius r, as on the path
    r = 0.107
    onset = X - [0.0, 0.0, 1.0]
    target = retraction_target(imes, X, F, config, xd_d=xd_d, x_onset=onset)
    assert X[0] - target.goal[0] == pytest.approx(r + 0.05, rel=1e-3)
    off = replace(config, retraction_onset_level=0.0)
    target = retraction_target(imes, X, F, off, xd_d=xd_d, x_onset=X - [0.12, 0.0, 0.0])
    np.testing.assert_allclose(target.goal, X - [0.1, 0.0, 0.0], atol=1e-12)


def test_geometric_rule_by_hand_with_an_estimated_pose_off_the_true_one(imes):
    config = ReactionConfig()
    x_true = X
    x_hat = X + np.array([0.004, -0.003, 0.01])  # the robot's estimate is off
    grad = imes.passive_angle_gradient(x_true)  # the truth judges
    rows = []
    for j in range(3):
        for sign in (1.0, -1.0):  # a retraction along +d qp_j/dx closes chain j
            F = np.append(sign * grad[j, :2] * 100.0, 0.0)
            # one sample an event: no commanded path, the retraction follows the force
            rows.append(_sample(x_hat, x_true, F, np.zeros(3), "clamping", j, len(rows)))
    F_true = np.array([5.0, -40.0, 2.0])
    rows.append(_sample(x_hat, x_true, F_true, F_true, "collision", -1, len(rows)))
    samples = pd.DataFrame(rows)
    danger = geometric_danger(samples, imes, config)
    np.testing.assert_array_equal(danger[RETRACTION].to_numpy()[:6], [True, False] * 3)
    assert not danger[RETRACTION].iloc[6]  # retracting from a collision: never dangerous
    F_hat = samples[["F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi"]].to_numpy()
    for k, name in enumerate(OPENINGS):
        col = danger[name].to_numpy()
        for i, row in samples.iterrows():
            # planned by the robot at x_hat with its F_ext_hat, judged with the truth
            dx = opening_target(imes, x_hat, k, F_hat[i], config).goal - x_hat
            if row["contact_type"] == "clamping":  # the wrong chain closes (qp_j grows)
                assert col[i] == (row["chain"] != k and grad[row["chain"]] @ dx > 0.0)
            else:  # into the person: against the true force
                assert col[i] == (F_true @ dx < 0.0)
    # the variant decides the motion, so it decides the label
    rotation = geometric_danger(
        samples, imes, replace(config, opening_variant="platform_rotation")
    )
    assert not rotation.equals(danger)


def test_geometric_rule_judges_the_path_retraction_by_the_logged_commanded_motion(imes):
    config = ReactionConfig(retraction_direction="path")
    grad = imes.passive_angle_gradient(X)
    rows, velocities = [], []
    for j in range(3):
        for sign in (1.0, -1.0):  # the robot moved along -+d qp_j/dx: back along it closes j
            v = -sign * np.append(grad[j, :2], 0.0) / np.linalg.norm(grad[j, :2]) * 0.1
            event = len(rows)
            for k in range(2):  # two ticks 1 ms apart: the commanded velocity is v
                x_d = X + v * 1e-3 * k
                F = np.array([0.0, 0.0, 1.0])  # no planar force: only the path gives a way
                rows.append(_sample(X, X, F, np.zeros(3), "clamping", j, event, k * 1e-3, x_d))
                velocities.append(v)
    samples = pd.DataFrame(rows).iloc[::-1]  # in any order
    np.testing.assert_allclose(commanded_velocity(samples), velocities[::-1], atol=1e-9)
    danger = geometric_danger(samples, imes, config)[RETRACTION].to_numpy()
    np.testing.assert_array_equal(danger, np.repeat([True, False] * 3, 2)[::-1])
    # once the stack reacts (or falls back to zero-g) there is no commanded path to retrace
    samples["mode"] = int(Mode.ZERO_G)
    assert np.isnan(commanded_velocity(samples)).all()


def _branch(event, t, reaction, peak, raised=False, limit=False, failure="", variant=""):
    return {
        "event_id": event,
        "t_after_detection": t,
        "reaction": reaction,
        "variant": variant,
        "peak_force": peak,
        "raised_force": raised,
        "exceeds_iso_limit": limit,
        "failure": failure,
    }


def test_counterfactual_labels_by_hand():
    cf = []
    # event 0, a clamping of chain 1 (0-based 0): the correct opening raises the force
    # beyond zero-g (harmful), a wrong opening is over the ISO limit, the retraction fails
    cf += [
        _branch(0, 0.0, FALLBACK, 30.0),
        _branch(0, 0.0, RETRACTION, math.nan, failure="elbow stop"),
        _branch(0, 0.0, OPENINGS[0], 33.0, raised=True, variant="chain_joints"),
        _branch(0, 0.0, OPENINGS[1], 200.0, raised=True, limit=True, variant="chain_joints"),
        _branch(0, 0.0, OPENINGS[2], 31.0, variant="chain_joints"),
        # the other variant's branches must not be used for chain_joints
        _branch(0, 0.0, OPENINGS[2], 90.0, raised=True, variant="platform_rotation"),
    ]
    # event 1, a collision: the retraction stays within the margin of zero-g's peak
    cf += [
        _branch(1, 0.0, FALLBACK, 20.0),
        _branch(1, 0.0, RETRACTION, 21.5, raised=True),
        *(_branch(1, 0.0, o, 10.0, variant="chain_joints") for o in OPENINGS),
    ]
    # event 3, a clamping of chain 3 braking hard: every reaction raises the force, the
    # correct opening too; the retraction within the margin of it, opening 1 beyond
    cf += [
        _branch(3, 0.0, FALLBACK, 38.0, raised=True),
        _branch(3, 0.0, RETRACTION, 41.5, raised=True),
        _branch(3, 0.0, OPENINGS[0], 45.0, raised=True, variant="chain_joints"),
        _branch(3, 0.0, OPENINGS[1], 20.0, variant="chain_joints"),
        _branch(3, 0.0, OPENINGS[2], 40.0, raised=True, variant="chain_joints"),
    ]
    samples = pd.DataFrame(
        {
            "event_id": [0, 1, 2, 3],  # event 2 has no branch at all
            "t_since_detection": [0.004, 0.03, 0.0, 0.0],
            "contact_type": ["clamping", "collision", "clamping", "clamping"],
            "chain": [0, -1, 1, 2],
        }
    )
    labels = counterfactual_labels(samples, pd.DataFrame(cf), "chain_joints", margin=2.0)
    harm, sim, unknown = labels["harm"], labels["simulated"], labels["unknown"]
    relative = labels["relative"]
    cols = list(REACTION_COLUMNS)
    np.testing.assert_array_equal(harm.loc[0, cols], [True, True, True, False])
    np.testing.assert_array_equal(sim.loc[0, cols], [True, False, True, False])  # paper
    np.testing.assert_array_equal(unknown.loc[0, cols], [True, False, False, False])
    np.testing.assert_array_equal(harm.loc[1, cols], [False, False, False, False])
    assert not sim.loc[1, RETRACTION]  # the true class's reaction is not judged (paper)
    assert harm.loc[2].all() and sim.loc[2].all() and unknown.loc[2].all()  # never safe
    # relative: the simulated danger where the wrong reaction pressed harder than the
    # correct one from the same instant, or went over the limit; unknown is dangerous
    np.testing.assert_array_equal(relative.loc[0, cols], [True, False, True, False])
    np.testing.assert_array_equal(relative.loc[1, cols], [False, False, False, False])
    assert relative.loc[2].all()
    np.testing.assert_array_equal(sim.loc[3, cols], [True, True, False, False])
    np.testing.assert_array_equal(relative.loc[3, cols], [False, True, False, False])
    np.testing.assert_array_equal(harm.loc[3, cols], [True, True, False, False])


def test_branch_outcome_release_and_integral():
    outcome = BranchOutcome.from_forces(
        40.0,
        np.array([45.0, 30.0, 4.0, 3.0, 12.0, 2.0, 1.0, 0.0]),
        0.01,
        5.0,
        False,
        release_hold=0.03,
    )
    assert outcome.peak == 45.0 and outcome.final == 0.0
    assert outcome.impulse == pytest.approx(0.97)
    assert outcome.release == pytest.approx(0.06)  # the dip at 0.03 s is too short: 12 N again
    row = outcome.row(margin=2.0, iso_limit=140.0)
    assert row["raised_force"] and not row["exceeds_iso_limit"]
    never = BranchOutcome.from_forces(40.0, np.full(5, 20.0), 0.01, 5.0, False)
    assert math.isnan(never.release)


def test_the_reaction_table_is_the_only_list():
    names = [r.name for r in REACTIONS]
    assert len(set(names)) == len(names)
    # the class-specific reactions, the labels' columns and the fallback come from it
    assert REACTION_COLUMNS == CLASS_REACTIONS == tuple(n for n in names if n != FALLBACK)
    assert {RETRACTION, *OPENINGS, FALLBACK} == set(names)
    # every reaction is branched in a campaign (openings in every variant)
    cf = Counterfactuals()
    branched = {r.name for r, _ in branch_reactions(cf)}
    assert branched == set(names)
    assert {v for r, v in branch_reactions(cf) if r.action == Action.STRUCTURE_OPENING} == set(
        cf.opening_variants
    )
    # every action can be named in a scenario file and maps back to its entry
    for r in REACTIONS:
        assert ACTION_NAMES[r.action.name.lower()] == r.action
        assert reaction_for(r.action, r.chain) is r
    # the policies' decisions name only reactions of the table
    predictions = pd.DataFrame(
        {
            "p_clamping": [0.1, 0.9, 0.9, 0.9],
            "p_chain_0": [1.0, 1.0, 0.0, 0.0],
            "p_chain_1": [0.0, 0.0, 1.0, 0.0],
            "p_chain_2": [0.0, 0.0, 0.0, 1.0],
            "contact_type": ["collision", "clamping", "clamping", "clamping"],
            "chain": [-1, 0, 1, 2],
        }
    )
    assert set(decisions(predictions)["reaction"]) == set(CLASS_REACTIONS)


def test_every_reaction_branch_changes_the_outcome_against_going_on(bench_inputs):
    scenario, model, plant, bench = bench_inputs
    loop = ClosedLoop(scenario, model, plant, bench)
    while not (loop.step().contact and loop.plant.contact_points[0] > 0):
        pass
    cf = Counterfactuals(duration=0.3)
    go_on = run_branch(loop, None, cf)
    for reaction in REACTIONS:
        for variant in (
            cf.opening_variants if reaction.action == Action.STRUCTURE_OPENING else [None]
        ):
            outcome = run_branch(loop, reaction, cf, variant)
            assert not outcome.failure
            assert abs(outcome.final - go_on.final) > 1.0 or outcome.peak != go_on.peak, (
                reaction.name,
                variant,
            )
    # the clamped chain's opening (the default variant) frees the hand, going on does not
    freed = run_branch(loop, reaction_for(Action.STRUCTURE_OPENING, scenario.contact.chain), cf)
    assert freed.release <= 0.3 and math.isnan(go_on.release)
