"""The simulated bench: calibrated contacts, watchdogs, realistic observer error, the
contacts and reactions the seed paper describes, and the single-run command."""

from __future__ import annotations

import json
from dataclasses import replace

import mujoco
import numpy as np
import pandas as pd
import pytest

from prcontact.cli import main
from prcontact.control.config import StackConfig, load_stack
from prcontact.control.reactions import Action
from prcontact.control.stack import RobotStack
from prcontact.data.schema import log_columns
from prcontact.errors import ConfigError, PlantError, ScenarioError
from prcontact.robot import RobotModel, load_robot
from prcontact.sim.bench import ClosedLoop, react_on_detection, run_scenario
from prcontact.sim.config import BenchConfig, RandomizationConfig, WatchdogConfig, load_bench
from prcontact.sim.mjcf import HumanBody
from prcontact.sim.plant import Plant
from prcontact.sim.recording import summarize
from prcontact.sim.scenario import (
    ContactSpec,
    Scenario,
    closing_direction,
    planned_motion,
)

from conftest import IMES_TOML, ROOT

AXES = ("x", "y", "phi")


@pytest.fixture(scope="module")
def sets():
    return load_robot(IMES_TOML, "model"), load_robot(IMES_TOML, "plant")


def test_bench_file_states_the_defaults():
    assert load_bench(ROOT / "configs" / "bench.toml") == BenchConfig()
    assert load_stack(ROOT / "configs" / "stack.toml") == StackConfig()


def test_the_bench_includes_the_stack_file_or_a_stack_table(tmp_path):
    (tmp_path / "robot_side.toml").write_text("[detection]\nthreshold = [5.0, 5.0, 0.5]\n")
    (tmp_path / "bench.toml").write_text('seed = 3\nstack = "robot_side.toml"\n')
    bench = load_bench(tmp_path / "bench.toml")
    assert bench.seed == 3 and bench.stack.detection.threshold == (5.0, 5.0, 0.5)
    (tmp_path / "inline.toml").write_text("[stack.detection]\nthreshold = [6.0, 6.0, 0.6]\n")
    assert load_bench(tmp_path / "inline.toml").stack.detection.threshold == (6.0, 6.0, 0.6)
    (tmp_path / "lost.toml").write_text('stack = "nowhere.toml"\n')
    with pytest.raises(ConfigError, match=r"nowhere\.toml"):
        load_bench(tmp_path / "lost.toml")


@pytest.mark.parametrize("part", ["hand", "lower_arm", "upper_arm"])
def test_contact_pairs_have_the_iso_spring_constants(sets, part):
    # a body part pressed against the platform (and the passive link of leg 1 beside it)
    # by 40 N: every contact's static stiffness is the ISO/TS 15066 spring constant
    _, plant_params = sets
    bench = BenchConfig().ideal()
    # the robot holds still: the momentum observer, whose estimate the push's impact does
    # not spike over the hard limit
    bench = replace(bench, stack=load_stack(ROOT / "configs" / "stack_without_imu.toml"))
    spec = bench.body_parts.get(part)
    human = HumanBody(part, part, spec, (0.13 + spec.radius + 5e-4, 0.0), 300.0, 1.0)
    plant = Plant(plant_params, bench, [human])
    stack = RobotStack(plant_params, bench.stack)
    plant.reset(np.zeros(3))
    body = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, f"human_{part}")
    for _ in range(2000):
        plant.data.xfrc_applied[body, :3] = (-40.0, 0.0, 0.0)
        plant.apply(stack.step(plant.measure()).tau_a)
    d = plant.data
    mujoco.mj_forward(plant.model, d)
    assert d.ncon >= 1
    force = np.zeros(6)
    for i in range(d.ncon):
        mujoco.mj_contactForce(plant.model, d, i, force)
        stiffness = force[0] / -d.contact[i].dist
        assert stiffness == pytest.approx(spec.spring_constant, rel=1e-3)


def _free_runs(sets, bench):
    model, plant = sets
    motions = [
        ((-0.2, -0.1, 0.0), (0.2, 0.1, 0.15)),
        ((0.1, -0.25, -0.2), (-0.1, 0.25, 0.2)),
        ((0.2, 0.2, 0.1), (-0.2, -0.1, -0.1)),
    ]
    frames = []
    for i, (start, goal) in enumerate(motions):
        scenario = Scenario(f"free{i}", start, goal, speed=0.3, duration=2.2, seed=i)
        frames.append(run_scenario(scenario, model, plant, bench).frame())
    return pd.concat(frames)


def test_each_run_draws_its_own_robot_around_the_plant_set(sets):
    _, plant = sets
    bench = BenchConfig()
    r = bench.randomization
    drawn, drawn_bench = r.draw(plant, bench, 1)
    assert r.draw(plant, bench, 1) == (drawn, drawn_bench)  # reproducible
    other, other_bench = r.draw(plant, bench, 2)
    assert other != drawn and other_bench != drawn_bench
    for leg, nominal in zip(drawn.legs, plant.legs, strict=True):
        # the calibrated geometry stays; the dynamics drift within their spreads
        assert (leg.base, leg.psi, leg.l1, leg.l2, leg.coupling) == (
            nominal.base,
            nominal.psi,
            nominal.l1,
            nominal.l2,
            nominal.coupling,
        )
        assert leg.active.mass != nominal.active.mass
        assert abs(leg.active.mass / nominal.active.mass - 1.0) <= r.mass_relative
        ratio = leg.friction_active.coulomb / nominal.friction_active.coulomb
        assert abs(ratio - 1.0) <= r.coulomb_relative
    noise = drawn_bench.drives.torque_noise / bench.drives.torque_noise
    assert abs(noise - 1.0) <= r.torque_noise_relative
    assert drawn_bench.friction.stiction_ratio >= 1.0
    assert Plant(plant, bench, seed=1).params == drawn  # the plant is built from the draw
    assert RandomizationConfig.none().draw(plant, bench, 1) == (plant, bench)
    assert bench.ideal().randomization == RandomizationConfig.none()


def test_a_spread_of_a_whole_value_is_refused():
    with pytest.raises(ConfigError, match=r"randomization\.coulomb_relative = 1\.0 must be < 1"):
        RandomizationConfig(coulomb_relative=1.0)


def test_measured_torques_miss_the_applied_ones_by_the_published_rmse(sets):
    # docs/sources.md: the torque constant of the direct drives is identified with an RMSE of
    # 1.1 N m, so the torque a real robot measures from its currents is off by that much
    model, plant = sets
    bench = BenchConfig()
    error = []
    for i in range(4):
        scenario = Scenario(
            f"free{i}", (-0.2, -0.1, 0.0), (0.2, 0.1, 0.15), speed=0.3, duration=1.5, seed=i
        )
        loop = ClosedLoop(scenario, model, plant, bench)
        applied = None
        for _ in range(loop.n):
            loop.step()
            if applied is not None:
                error.append(loop.measurement.tau_a - applied)
            applied = loop.plant.data.ctrl[:3].copy()
    rms = float(np.sqrt(np.mean(np.square(error))))
    print(f"RMS error of the measured motor torques: {rms:.3f} N m")
    assert 0.9 < rms < 1.3


def test_contact_free_motion_at_0_3_m_s_stays_below_the_detection_thresholds(sets):
    bench = BenchConfig()
    frame = _free_runs(sets, bench)
    F = frame[[f"F_ext_hat_{a}" for a in AXES]].to_numpy()
    eps = np.array(bench.stack.detection.threshold)
    assert np.all(np.abs(F) < eps)
    assert not frame.contact_detected.any()
    # the model really is wrong, as on the real bench: F_ext_hat wanders by newtons
    rms = np.sqrt(np.mean(F**2, axis=0))
    print(f"contact-free F_ext_hat RMS per axis: {rms.round(3)} (N, N, N m)")
    assert np.abs(F[:, :2]).max() > 2.0
    assert np.all(rms[:2] > 0.5)


def test_platform_contact_of_50_n_is_estimated_within_5_n(sets):
    model, plant = sets
    bench = BenchConfig()
    # an upper arm braced against the platform (stiff mount): the platform presses on it
    bench = replace(bench, contact=replace(bench.contact, mount_stiffness=20000.0))
    scenario = Scenario(
        "press",
        (0.0, 0.0, 0.0),
        (-0.15, 0.0, 0.0),
        speed=0.05,
        duration=5.0,
        contact=ContactSpec("collision", "upper_arm", "platform"),
        seed=3,
    )
    path = planned_motion(scenario, bench)
    k = int(np.argmin(np.abs(np.abs(path[:, 1] + 0.15) - 0.03)))  # 30 mm before the goal
    scenario = replace(scenario, contact=replace(scenario.contact, t_contact=k / (len(path) - 1)))
    c = run_scenario(scenario, model, plant, bench).columns
    touching = np.flatnonzero(c["contact_points"] > 0)
    settled = touching[c["t"][touching] > c["t"][touching[0]] + 1.0]
    assert 40.0 < abs(c["F_ext_true_x"][settled].mean()) < 60.0
    error = np.column_stack([c[f"F_ext_hat_{a}"] - c[f"F_ext_true_{a}"] for a in AXES])
    assert np.abs(error[settled, :2]).max() <= 5.0
    assert np.abs(c["contact_force"][settled] - 50.0).max() < 10.0


def _platform_collision(speed=0.4):
    return Scenario(
        "collision",
        (0.0, 0.0, 0.0),
        (-0.3, 0.0, 0.0),
        speed=speed,
        duration=1.0,
        contact=ContactSpec("collision", "lower_arm", "platform", t_contact=0.4),
        seed=1,
    )


def test_collision_is_transient_detected_and_retraction_lowers_the_force(sets):
    model, plant = sets
    bench = BenchConfig()
    scenario = _platform_collision()
    keep = run_scenario(scenario, model, plant, bench)
    retract = run_scenario(scenario, model, plant, bench, react_on_detection(Action.RETRACTION))
    s_keep, s_retract = summarize(keep), summarize(retract)
    delay = s_keep["detection_s"] - s_keep["first_contact_s"]
    release = s_retract["last_contact_s"] - s_retract["detection_s"]
    print(
        f"collision at 0.4 m/s: peak {s_keep['peak_contact_force_N']:.1f} N, detected "
        f"{delay * 1e3:.0f} ms after the first contact, released {release * 1e3:.0f} ms "
        "after detection"
    )
    assert keep.columns["contact_geom"][keep.columns["contact_points"] > 0][0] == 6  # platform
    assert s_keep["first_contact_s"] == pytest.approx(keep.t_contact_planned, abs=0.01)
    # a transient peak of the order the paper saw (<= 70 N at 0.37 m/s), far below the
    # lower arm's transient limit
    assert 40.0 < s_keep["peak_contact_force_N"] < 150.0
    assert s_keep["detection_s"] - s_keep["first_contact_s"] < 0.05
    # the retraction releases the arm quickly; without it the robot keeps pushing
    assert s_retract["last_contact_s"] - s_retract["detection_s"] < 0.1
    after = keep.columns["t"] > s_keep["detection_s"] + 0.15
    assert keep.columns["contact_force"][after].max() > 5.0
    assert retract.columns["contact_force"][after].max() == 0.0


def _clamping(sets, chain=0):
    _, plant = sets
    poses = {0: (0.052, 0.138, 0.435), 1: (0.126, 0.058, -0.425), 2: (-0.141, 0.038, -0.415)}
    x0 = np.array(poses[chain])
    goal = x0 + 0.12 * closing_direction(RobotModel(plant), x0, chain)
    return Scenario(
        f"clamp{chain}",
        tuple(x0),
        tuple(goal),
        speed=0.1,
        duration=2.0,
        seed=2,
        contact=ContactSpec("clamping", "hand", f"leg{chain + 1}", t_contact=0.4),
    )


@pytest.mark.parametrize("chain", [0, 2])
def test_clamping_builds_up_and_structure_opening_of_that_chain_relieves_it(sets, chain):
    model, plant = sets
    bench = BenchConfig()
    scenario = _clamping(sets, chain)
    keep = run_scenario(scenario, model, plant, bench)
    opened = run_scenario(
        scenario, model, plant, bench, react_on_detection(Action.STRUCTURE_OPENING, chain)
    )
    c = keep.columns
    touching = np.flatnonzero(c["contact_points"] > 0)
    detected = np.flatnonzero(c["contact_detected"])[0]
    # quasi-static: the hand is squeezed between both links of the chain over hundreds
    # of ms, the force rising at the pace of the motion
    assert set(np.unique(c["contact_geom"][touching])) <= {2 * chain, 2 * chain + 1}
    assert c["contact_points"].max() == 2
    assert c["t"][detected] - c["t"][touching[0]] > 0.2
    rise = np.diff(c["contact_force"][touching[0] : detected]) / 1e-3
    assert np.percentile(np.abs(rise), 99) < 2000.0  # N/s; the collision rises at ~10^4 N/s
    late = slice(detected + 300, detected + 500)
    relieved = opened.columns["contact_force"][late].mean() / c["contact_force"][late].mean()
    print(f"chain {chain + 1}: structure opening leaves {relieved:.0%} of the clamping force")
    assert relieved < 0.9


def test_watchdogs_stop_a_run_naming_the_scenario(sets, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its MUJOCO_LOG.TXT warning here
    model, plant = sets
    scenario = Scenario("tight", (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), duration=0.5)
    strict = replace(BenchConfig(), watchdog=WatchdogConfig(max_loop_gap=1e-12))
    with pytest.raises(PlantError, match=r"scenario tight: a kinematic loop opened"):
        run_scenario(scenario, model, plant, strict)
    stops = replace(
        BenchConfig(), geometry=replace(BenchConfig().geometry, elbow_limits_deg=(20.0, 123.0))
    )
    with pytest.raises(PlantError, match=r"scenario tight: the elbow of leg \d hit its stop"):
        run_scenario(scenario, model, plant, stops)
    p = Plant(plant, BenchConfig(), name="nan")
    p.reset(np.zeros(3))
    p.measure()
    with pytest.raises(PlantError, match="scenario nan: non-finite torque command"):
        p.apply(np.array([np.nan, 0.0, 0.0]))
    p.data.qpos[7] = np.nan
    with pytest.raises(PlantError, match="scenario nan: the state became NaN"):
        p.measure()


def test_impossible_placements_are_refused(sets):
    model, plant = sets
    blocked = Scenario(
        "blocked",
        (0.0, 0.0, 0.0),
        (0.2, 0.2, 0.0),
        contact=ContactSpec("collision", "lower_arm", "platform"),
    )
    with pytest.raises(ScenarioError, match="would meet the lower_arm"):
        run_scenario(blocked, model, plant, BenchConfig())
    with pytest.raises(ScenarioError, match="must be one of"):
        ContactSpec("clamping", "hand", "leg4")


def test_simulate_one_writes_log_figure_and_summary(tmp_path, capsys):
    out = tmp_path / "one"
    assert (
        main(
            [
                "simulate-one",
                str(ROOT / "configs/scenarios/platform_collision.toml"),
                "--robot",
                str(IMES_TOML),
                "--bench",
                str(ROOT / "configs/bench.toml"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    frame = pd.read_parquet(out / "platform_collision.parquet")
    assert list(frame.columns) == list(log_columns())
    assert len(frame) == 1200 and frame.t.diff().dropna().round(6).eq(0.001).all()
    png = (out / "platform_collision.png").read_bytes()
    assert png[:4] == b"\x89PNG" and len(png) > 50_000
    summary = json.loads((out / "platform_collision.json").read_text())
    assert summary["peak_contact_force_N"] > 20.0
    assert "peak_contact_force_N" in capsys.readouterr().out
    # the reaction frees the hand: below the 5 N release level for 20 ms from the release
    # on, and not at the tick before
    released = summary["detection_s"] + summary["t_free_s"]
    force = frame.set_index(frame["t"].round(6))["contact_force"]
    hold = force[(force.index >= released - 1e-9) & (force.index < released + 0.02 - 1e-9)]
    assert len(hold) == 20 and (hold < 5.0).all()
    assert force[force.index < released - 1e-9].iloc[-1] >= 5.0
    # a bad reaction name is a one-line error
    assert main(["simulate-one", "--reaction", "dance", "--out", str(out)]) == 2


def test_a_forked_loop_continues_exactly_as_the_original(sets):
    model, plant = sets
    from prcontact.sim.bench import ClosedLoop

    loop = ClosedLoop(_platform_collision(), model, plant, BenchConfig())
    for _ in range(420):  # into the contact
        loop.step()
    assert loop.plant.contact_points[0] > 0
    branch = loop.fork()
    # the copy's named views are views of its own buffers (what the compiled tick writes)
    mine, theirs = branch.stack, loop.stack
    assert np.shares_memory(mine.output.x_hat, mine.model.buffer)
    assert np.shares_memory(mine.output.tau_a, mine._state)
    assert not np.shares_memory(mine.model.buffer, theirs.model.buffer)
    assert not np.shares_memory(mine._state, theirs._state)
    for _ in range(100):
        a, b = loop.step(), branch.step()
        np.testing.assert_array_equal(a.tau_a, b.tau_a)
        np.testing.assert_array_equal(loop.plant.F_ext_true, branch.plant.F_ext_true)
    # and the two are independent: a reaction in one leaves the other alone
    branch.stack.command(Action.RETRACTION)
    for _ in range(250):
        loop.step()
        branch.step()
    assert branch.plant.contact_force[0] < loop.plant.contact_force[0]
    assert loop.plant.contact_points[0] > 0


def _loop_state(loop):
    p, s = loop.plant, loop.stack
    return (
        p.data.qpos.copy(),
        p.data.qvel.copy(),
        p.t,
        p.contact_force.copy(),
        s.output.tau_a.copy(),
        s.output.F_ext_hat.copy(),
        int(s.output.mode),
        s.output.contact,
        s.output.hard_limit,
        loop.hard_limit_seen,
        loop.k,
    )


@pytest.mark.parametrize("reaction", [None, Action.RETRACTION, Action.ZERO_G])
def test_compiled_ticks_run_as_the_steps_bit_for_bit(sets, reaction):
    """ClosedLoop.run (the plant and the stack in one compiled call per stretch of ticks
    that keeps the mode) gives what tick-by-tick steps give, exactly: over a reaction's
    start, a hard limit that switches to zero-g, and a new block of sensor noise."""
    from prcontact.sim.bench import ClosedLoop

    model, plant = sets
    bench = BenchConfig()
    low = replace(bench.stack.detection, hard_limit=(30.0, 12.0, 1.5))
    bench = replace(bench, stack=replace(bench.stack, detection=low))
    loop = ClosedLoop(_clamping(sets), model, plant, bench)
    for _ in range(650):  # the hand is touched, not yet squeezed to the hard limit
        loop.step()
    assert loop.plant.contact_points[0] > 0 and not loop.hard_limit_seen
    stepped, compiled = loop.fork(), loop.fork()
    if reaction is not None:
        stepped.stack.command(reaction)
        compiled.stack.command(reaction)
    n = 1200
    by_step = np.zeros(n)
    for k in range(n):
        stepped.step()
        by_step[k] = stepped.plant.contact_force[0]
    by_run = np.zeros(n)
    compiled.run(n, by_run)
    np.testing.assert_array_equal(by_run, by_step)
    for a, b in zip(_loop_state(compiled), _loop_state(stepped), strict=True):
        np.testing.assert_array_equal(a, b)
    if reaction is None:  # the squeeze went on until the hard limit switched to zero-g
        assert stepped.hard_limit_seen and stepped.stack.output.reason.name == "HARD_LIMIT"


def test_logged_compiled_ticks_record_what_the_steps_record(sets):
    """ClosedLoop.run with a recorder writes every column as step and Recorder.record
    do, bit for bit, stops at the first detection after the touch as the steps see it,
    and goes on through a hard limit's switch to zero-g (a tick that Python finishes)."""
    from prcontact.sim.bench import ClosedLoop
    from prcontact.sim.recording import Recorder

    model, plant = sets
    bench = BenchConfig()
    low = replace(bench.stack.detection, hard_limit=(30.0, 12.0, 1.5))
    bench = replace(bench, stack=replace(bench.stack, detection=low))
    stepped = ClosedLoop(_clamping(sets), model, plant, bench)
    logged = ClosedLoop(_clamping(sets), model, plant, bench)
    n, kind, chain = stepped.n, 2, 0
    by_step, by_run = Recorder(n), Recorder(n)
    detected = -1
    for k in range(n):
        out = stepped.step()
        by_step.record(k, stepped.measurement, out, stepped.plant, stepped.iso_limit, kind, 0)
        if detected < 0 and out.contact and by_step.int_matrix[: k + 1, 4].any():
            detected = k
    with pytest.raises(ValueError, match="too few for ticks"):  # kernels do not check bounds
        logged.run(n + 1, log=(by_run, kind, chain))
    done = logged.run(n, log=(by_run, kind, chain), until_detected=True)
    assert 0 < detected == done - 1 and logged.k == done
    logged.run(n - done, log=(by_run, kind, chain))
    assert stepped.hard_limit_seen and logged.hard_limit_seen
    for name, column in by_step.columns().items():
        np.testing.assert_array_equal(by_run.columns()[name], column, err_msg=name)
    for a, b in zip(_loop_state(logged), _loop_state(stepped), strict=True):
        np.testing.assert_array_equal(a, b)


def test_compiled_ticks_stop_at_a_watchdog_as_the_steps_do(sets):
    from prcontact.sim.bench import ClosedLoop

    model, plant = sets
    loop = ClosedLoop(_clamping(sets), model, plant, BenchConfig())
    for _ in range(50):
        loop.step()
    errors = []
    for branch in (loop.fork(), loop.fork()):
        branch.plant._sensing[4] = 2e-9  # the largest loop gap (m): the motion opens more
        with pytest.raises(PlantError, match="a kinematic loop opened") as e:
            if not errors:
                for _ in range(1000):
                    branch.step()
            else:
                branch.run(1000)
        errors.append((str(e.value), branch.k))
    assert errors[0] == errors[1]


def test_true_wrench_is_the_contact_forces_through_the_jacobians(sets):
    """F_ext_true = G^T J_c^T f_c over MuJoCo's own contacts (mj_contactForce in each
    contact's frame, mj_jac at its point on either body) at every touching tick, for a
    clamping between the links and for collisions with each kind of robot body."""
    from prcontact.sim.bench import ClosedLoop
    from prcontact.sim.campaign import catalogue
    from prcontact.sim.runner import load_inputs

    model, plant = sets
    inputs = load_inputs(ROOT / "configs" / "campaign.toml")
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    collisions = [
        next(r.scenario for r in runs if r.scenario.contact.target.endswith(target))
        for target in ("platform", "active", "passive")
    ]
    for scenario in [_clamping(sets), *collisions]:
        loop = ClosedLoop(scenario, model, plant, BenchConfig())
        touching = 0
        for _ in range(loop.n):
            loop.step()
            p = loop.plant
            m, d = p.model, p.data
            if not p.contact_points[0]:
                continue
            touching += 1
            on_joints = np.zeros(m.nv)
            for i in range(d.ncon):
                c = d.contact[i]
                f = np.zeros(6)
                mujoco.mj_contactForce(m, d, i, f)
                world = c.frame.reshape(3, 3).T @ f[:3]  # on geom[1], from geom[0]
                for geom, sign in ((c.geom[0], -1.0), (c.geom[1], 1.0)):
                    jac = np.zeros((3, m.nv))
                    mujoco.mj_jac(m, d, jac, None, c.pos, m.geom_bodyid[geom])
                    on_joints += sign * jac.T @ world
            legs = RobotModel(p.params).jacobian_q_x(p.x_true)[[0, 1, 3, 4, 6, 7]]
            expected = np.vstack([legs, np.eye(3)]).T @ on_joints[:9]  # MuJoCo's dof order
            np.testing.assert_allclose(p.F_ext_true, expected, rtol=1e-9, atol=1e-9)
            if touching == 300:
                break
        assert touching == 300, scenario.name


def test_contact_truth_is_mujocos_contact_force(sets):
    """The contact sensors' truth equals MuJoCo's own contact forces of the step taken."""
    from prcontact.sim.bench import ClosedLoop

    model, plant = sets
    loop = ClosedLoop(_clamping(sets), model, plant, BenchConfig())
    seen = 0
    for _ in range(1200):
        loop.step()
        p = loop.plant
        m, d = p.model, p.data
        human = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "human_hand")
        forces = []
        for i in range(d.ncon):
            if human in d.contact.geom[i]:
                f = np.zeros(6)
                mujoco.mj_contactForce(m, d, i, f)
                forces.append(np.linalg.norm(f[:3]))
        assert p.contact_points[0] == len(forces)
        if forces:
            seen += 1
            assert p.contact_force[0] == pytest.approx(max(forces), rel=1e-12)
            assert p.contact_force_total[0] == pytest.approx(sum(forces), rel=1e-12)
    assert seen > 300
