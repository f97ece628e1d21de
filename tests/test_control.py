"""The robot-side stack: observer dynamics, filter, trajectories, control, modes, fail-safe."""

from __future__ import annotations

import ast
import dataclasses
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from prcontact.control.config import MotionLimits, ObserverConfig
from prcontact.control.interface import Measurement, Reason
from prcontact.control.kernels import differentiate_lowpass, symmetric_sqrt3
from prcontact.control.reactions import Action, Mode
from prcontact.control.stack import RobotStack
from prcontact.control.trajectory import PointToPoint, jerk_segments
from prcontact.robot import RobotModel, load_robot
from prcontact.robot.parameters import BPX, BPY
from prcontact.sim.config import BenchConfig
from prcontact.sim.plant import Plant

from conftest import IMES_TOML

SRC = Path(__file__).resolve().parents[1] / "src" / "prcontact"


@pytest.fixture(scope="module")
def model_params():
    return load_robot(IMES_TOML, "model")


def closed_loop(plant, stack, n, on_tick=None):
    """Run n ticks; return F_ext_hat, true F_ext and true pose per tick."""
    F_hat, F_true, x = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        if on_tick is not None:
            on_tick(k, plant, stack)
        out = stack.step(plant.measure())
        plant.apply(out.tau_a)
        F_hat[k], F_true[k], x[k] = out.F_ext_hat, plant.F_ext_true, plant.x_true
    return F_hat, F_true, x


def step_response(params, stack_config, wrench, n=1200, k_step=300):
    bench = BenchConfig().ideal()
    plant = Plant(params, bench)
    stack = RobotStack(params, stack_config)
    plant.reset(np.array([0.05, -0.03, 0.1]))

    def on_tick(k, plant, stack):
        if k == k_step:
            plant.set_external_wrench(wrench)

    F_hat, F_true, _ = closed_loop(plant, stack, n, on_tick)
    return F_hat[k_step:], F_true[k_step:]


@pytest.mark.parametrize(
    ("cutoff", "tolerance"), [(None, 0.05), (30.0, 0.08)], ids=["raw-difference", "30Hz-filter"]
)
def test_observer_step_response_is_first_order_with_the_configured_time_constant(
    model_params, cutoff, tolerance
):
    # plant = model without friction (static friction is not observable), exact sensors.
    # With exact sensors the velocity needs no filter: the observer alone is within 5 %;
    # the 30 Hz filter's lag on the momentum shortens the rise by about 6 % (measured).
    params = model_params.frictionless()
    momentum = ObserverConfig(kind="momentum")
    config = replace(BenchConfig().stack, observer=momentum, velocity_cutoff_hz=cutoff)
    tau = 1.0 / config.observer.gain[0]
    for axis, wrench in enumerate(([20.0, 0.0, 0.0], [0.0, 20.0, 0.0], [0.0, 0.0, 1.5])):
        F_hat, F_true = step_response(params, config, wrench)
        y = F_hat[:, axis] / wrench[axis]
        t = np.arange(len(y)) * config.dt
        t63 = t[np.argmax(y >= 1.0 - math.exp(-1.0))]
        assert t63 == pytest.approx(tau, rel=tolerance), f"axis {axis}: t63 = {t63}"
        # the whole response is the first-order one, and it converges to the true value
        assert np.sqrt(np.mean((y - (1.0 - np.exp(-t / tau))) ** 2)) < 0.02
        np.testing.assert_allclose(F_hat[-1], F_true[-1], atol=0.01 * abs(wrench[axis]))


def test_observer_gains_are_per_axis(model_params):
    params = model_params.frictionless()
    gains = (10.0, 20.0, 40.0)
    config = replace(
        BenchConfig().stack,
        observer=ObserverConfig(kind="momentum", gain=gains),
        velocity_cutoff_hz=None,
    )
    F_hat, _ = step_response(params, config, [20.0, 20.0, 1.5])
    t = np.arange(len(F_hat)) * config.dt
    for axis, gain in enumerate(gains):
        y = F_hat[:, axis] / [20.0, 20.0, 1.5][axis]
        t63 = t[np.argmax(y >= 1.0 - math.exp(-1.0))]
        assert t63 == pytest.approx(1.0 / gain, rel=0.06)


def test_velocity_filter_has_its_cut_off_at_30_hz():
    dt, fc = 1e-3, 30.0
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * dt)
    for f, expected in ((fc, 1 / math.sqrt(2)), (1.0, 1.0), (150.0, 0.2)):
        t = np.arange(0, 2.0, dt)
        q = np.sin(2 * np.pi * f * t)
        q_prev, q_dot = np.zeros(3), np.zeros(3)
        out = np.zeros(len(t))
        for k in range(len(t)):
            differentiate_lowpass(np.full(3, q[k]), q_prev, q_dot, alpha, dt)
            out[k] = q_dot[0]
        gain = np.abs(out[len(t) // 2 :]).max() / (2 * np.pi * f)
        assert gain == pytest.approx(expected, rel=0.06 if f < 100 else 0.25), f


@pytest.mark.parametrize("xd0", [None, [0.25, -0.1, 0.4]], ids=["from-rest", "moving"])
def test_trajectories_are_jerk_limited_and_end_at_rest(xd0):
    limits = MotionLimits((0.3, 0.3, 1.0), (2.0, 2.0, 6.0), (40.0, 40.0, 120.0))
    x0, goal = np.array([0.0, 0.05, 0.1]), np.array([0.2, -0.1, -0.2])
    traj = PointToPoint(x0, goal, limits, xd0=None if xd0 is None else np.array(xd0))
    dt = 1e-3
    t = np.arange(0.0, traj.duration + 0.05, dt)
    x, xd, xdd = (np.zeros((len(t), 3)) for _ in range(3))
    for k, tk in enumerate(t):
        traj.sample(tk, x[k], xd[k], xdd[k])
    np.testing.assert_allclose(x[0], x0, atol=1e-12)
    np.testing.assert_allclose(x[-1], goal, atol=1e-9)
    np.testing.assert_allclose(xd[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.gradient(x, dt, axis=0)[1:-1], xd[1:-1], atol=2e-3)
    assert np.all(np.abs(xdd) <= np.array(limits.acceleration) * (1 + 1e-9))
    jerk = np.abs(np.diff(xdd, axis=0)) / dt
    assert np.all(jerk <= np.array(limits.jerk) * (1 + 1e-6))
    if xd0 is None:
        assert np.all(np.abs(xd) <= np.array(limits.velocity) * (1 + 1e-9))


def _ruckig(x0, goal, limits, synchronization):
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    inp = InputParameter(3)
    inp.current_position, inp.target_position = list(x0), list(goal)
    inp.max_velocity, inp.max_acceleration = list(limits.velocity), list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    inp.synchronization = synchronization
    trajectory = Trajectory(3)
    assert Ruckig(3).calculate(inp, trajectory) == Result.Working
    return trajectory


@pytest.mark.parametrize(
    "goal",
    [[0.2, -0.1, -0.2], [0.004, -0.002, 0.001], [0.02, 0.01, -0.05]],
    ids=["cruising", "jerk-only", "at-the-acceleration-limit"],
)
def test_a_motion_from_rest_is_ruckigs_phase_synchronised_line(goal):
    """From rest the stack plans in compiled code (rest_to_rest); where one axis is the
    tightest on every limit, Ruckig's phase-synchronised trajectory is the same."""
    from ruckig import Synchronization

    limits = MotionLimits((0.3, 0.3, 1.0), (2.0, 2.0, 6.0), (40.0, 40.0, 120.0))
    x0, goal = np.array([0.0, 0.05, 0.1]), np.array(goal) + [0.0, 0.05, 0.1]
    traj = PointToPoint(x0, goal, limits)
    assert not hasattr(traj, "_trajectory")  # not Ruckig's
    ruckig = _ruckig(x0, goal, limits, Synchronization.Phase)
    assert traj.duration == pytest.approx(ruckig.duration, rel=1e-12)
    x, xd, xdd = np.zeros(3), np.zeros(3), np.zeros(3)
    for t in np.linspace(0.0, traj.duration * 1.1, 997):
        traj.sample(t, x, xd, xdd)
        p, v, a = (np.array(s) for s in ruckig.at_time(min(t, ruckig.duration)))
        np.testing.assert_allclose(x, p, rtol=0, atol=1e-13)
        np.testing.assert_allclose(xd, v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xdd, a, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(x, goal)  # the end state holds, exactly the goal


def test_a_motion_from_rest_keeps_every_axis_within_its_limits_on_a_straight_line():
    # each axis the tightest on another limit: the line's profile keeps all three, and no
    # synchronised trajectory is faster than Ruckig's time-optimal one
    from ruckig import Synchronization

    limits = MotionLimits((0.1, 0.3, 1.0), (2.0, 0.5, 6.0), (40.0, 40.0, 5.0))
    x0, goal = np.array([0.0, 0.05, 0.1]), np.array([0.1, -0.05, 0.05])
    traj = PointToPoint(x0, goal, limits)
    t = np.arange(0.0, traj.duration + 0.01, 1e-4)
    states = traj.sample_times(t)
    along = (states[:, :3] - x0) / (goal - x0)
    np.testing.assert_allclose(along, along[:, :1].repeat(3, 1), atol=1e-12)  # one line
    for k, name in enumerate(("velocity", "acceleration")):
        peak = np.abs(states[:, 3 * (k + 1) : 3 * (k + 2)]).max(0)
        assert np.all(peak <= np.array(getattr(limits, name)) * (1 + 1e-9)), name
    jerk = np.abs(np.diff(states[:, 6:], axis=0)).max(0) / 1e-4
    assert np.all(jerk <= np.array(limits.jerk) * (1 + 1e-6))
    fastest = _ruckig(x0, goal, limits, Synchronization.Time).duration
    assert fastest <= traj.duration < 1.5 * fastest


def test_the_compiled_sampler_follows_ruckig():
    """The tick samples the trajectory's table of constant-jerk segments; Ruckig's own
    evaluation gives the same states (a start beyond the limits brakes first)."""
    limits = MotionLimits((0.3, 0.3, 1.0), (2.0, 2.0, 6.0), (40.0, 40.0, 120.0))
    xd0 = [0.9, -0.6, 2.5]
    traj = PointToPoint(np.array([0.0, 0.05, 0.1]), np.array([0.2, -0.1, -0.2]), limits, xd0=xd0)
    assert any(p.brake.duration > 0 for p in traj._trajectory.profiles[0])
    x, xd, xdd = np.zeros(3), np.zeros(3), np.zeros(3)
    for t in np.linspace(0.0, traj.duration, 997):
        traj.sample(t, x, xd, xdd)
        p, v, a = (np.array(s) for s in traj._trajectory.at_time(t))
        np.testing.assert_allclose(x, p, rtol=0, atol=1e-14)
        np.testing.assert_allclose(xd, v, rtol=0, atol=1e-13)
        np.testing.assert_allclose(xdd, a, rtol=0, atol=1e-11)
    traj.sample(traj.duration + 1.0, x, xd, xdd)
    np.testing.assert_array_equal(x, traj.segments[:, -1, 1])  # the end state holds
    np.testing.assert_array_equal(xdd, traj.segments[:, -1, 3])


def test_a_hold_at_rest_is_ruckigs_table_without_ruckig():
    """The stack's first tick holds the pose: the table it builds is the one Ruckig
    computes for a motion of zero length from rest, bit for bit."""
    from ruckig import InputParameter, Ruckig, Trajectory

    x, limits = np.array([0.0123, -0.04, 0.3]), MotionLimits()
    hold = PointToPoint(x, x.copy(), limits)
    assert not hasattr(hold, "_trajectory") and hold.duration == 0.0
    inp = InputParameter(3)
    inp.current_position, inp.target_position = list(x), list(x)
    inp.max_velocity, inp.max_acceleration = list(limits.velocity), list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    trajectory = Trajectory(3)
    Ruckig(3).calculate(inp, trajectory)
    np.testing.assert_array_equal(hold.segments, jerk_segments(trajectory))


def test_the_symmetric_square_root_squares_to_the_matrix():
    # M = V diag(1, 4, 9) V^T with V a rotation: the root is V diag(1, 2, 3) V^T
    c, s = math.cos(0.4), math.sin(0.4)
    V = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    )
    M = V @ np.diag([1.0, 4.0, 9.0]) @ V.T
    root, work = np.zeros((3, 3)), np.zeros((2, 3, 3))
    symmetric_sqrt3(M, root, work)
    np.testing.assert_allclose(root, V @ np.diag([1.0, 2.0, 3.0]) @ V.T, atol=1e-14)
    symmetric_sqrt3(np.diag([4.0, 0.25, 1e-6]), root, work)  # already diagonal
    np.testing.assert_array_equal(root, np.diag([2.0, 0.5, 1e-3]))


def test_a_repeated_encoder_value_filters_to_exactly_zero():
    """At rest a quantised encoder repeats itself: the rate decays to zero, never through
    subnormal numbers (each product on them costs about a hundred cycles)."""
    q, q_prev, q_dot = np.full(3, 0.3), np.full(3, 0.3), np.array([1e-3, -2.0, 5.0])
    for _ in range(20_000):
        differentiate_lowpass(q, q_prev, q_dot, 0.27, 1e-3)
        assert not np.any((q_dot != 0.0) & (np.abs(q_dot) < np.finfo(float).tiny))
    np.testing.assert_array_equal(q_dot, 0.0)


def test_factorization_damping_gives_a_critically_damped_response(model_params):
    params = model_params.frictionless()
    plant = Plant(params, BenchConfig().ideal())
    stack = RobotStack(params, replace(BenchConfig().stack, velocity_cutoff_hz=None))
    x0 = np.array([0.05, -0.03, 0.1])
    plant.reset(x0)

    def on_tick(k, plant, stack):
        if k == 100:
            plant.set_external_wrench([20.0, -10.0, 0.5])

    _, _, x = closed_loop(plant, stack, 1500, on_tick)
    dx = x - x0
    steady = np.array([20.0 / 2000.0, -10.0 / 2000.0, 0.5 / 85.0])
    # the static deflection is F / K_d, reached without overshoot
    np.testing.assert_allclose(dx[-1], steady, rtol=0.03, atol=2e-5)
    for axis in range(3):
        assert np.abs(dx[:, axis]).max() <= abs(steady[axis]) * 1.03 + 2e-5


def test_retraction_moves_along_the_estimated_force(model_params):
    params = model_params.frictionless()
    plant = Plant(params, BenchConfig().ideal())
    stack = RobotStack(params, BenchConfig().stack)
    x0 = np.array([0.0, 0.05, 0.0])
    plant.reset(x0)
    seen = {}

    def on_tick(k, plant, stack):
        if k == 100:
            plant.set_external_wrench([12.0, 9.0, 0.0])
        if stack.output.contact and "k" not in seen:
            seen["k"], seen["F"] = k, stack.output.F_ext_hat[:2].copy()
            plant.set_external_wrench([0.0, 0.0, 0.0])
            stack.command(Action.RETRACTION)

    _, _, x = closed_loop(plant, stack, 1200, on_tick)
    assert stack.output.mode == Mode.RETRACTION
    n_f = seen["F"] / np.linalg.norm(seen["F"])
    moved = stack.output.x_d[:2] - x[seen["k"], :2]
    d_retr = BenchConfig().stack.reactions.retraction_distance
    np.testing.assert_allclose(moved, d_retr * n_f, atol=1e-3)
    np.testing.assert_allclose(x[-1, :2], stack.output.x_d[:2], atol=1e-3)


def test_a_retraction_goes_beyond_the_pose_where_the_contact_began(model_params):
    # a force rising slowly over 0.8 s pushes the held robot aside before it is detected;
    # the onset is the last pose whose estimate was below 0.3 of the threshold on every
    # axis, and the retraction goes the distance from there plus the margin
    params = model_params.frictionless()
    plant = Plant(params, BenchConfig().ideal())
    config = BenchConfig().stack
    reactions = replace(config.reactions, retraction_distance=0.002, retraction_onset_margin=0.03)
    stack = RobotStack(
        params,
        replace(
            config,
            reactions=reactions,
            impedance=replace(config.impedance, stiffness=(300.0, 300.0, 85.0)),
        ),
    )
    plant.reset(np.array([0.0, 0.05, 0.0]))
    seen = {"quiet": None}

    def on_tick(k, plant, stack):
        out = stack.output  # the previous tick's
        if k > 0 and np.all(np.abs(out.F_ext_hat) < 0.3 * out.threshold):
            seen["quiet"] = out.x_hat.copy()
        plant.set_external_wrench([20.0 * min(1.0, max(0.0, (k - 100) / 800)), 0.0, 0.0])
        if out.contact and "goal" not in seen:
            np.testing.assert_array_equal(stack.onset_pose, seen["quiet"])
            seen["x"], seen["goal"] = out.x_hat.copy(), stack.reaction_goal(Action.RETRACTION)

    closed_loop(plant, stack, 1100, on_tick)
    moved = seen["x"] - seen["quiet"]
    assert moved[0] > 0.015  # pushed along before the detection
    legs = RobotModel(params).packed.legs
    r = np.hypot(legs[:, BPX], legs[:, BPY]).mean()  # a rotation's length: the coupling radius
    back = seen["goal"].goal - seen["x"]
    assert np.hypot(*back[:2]) == pytest.approx(math.hypot(*moved[:2], r * moved[2]) + 0.03)
    assert back[0] > 0.0  # no commanded motion to retrace: along the estimated force
    # without an onset the retraction is d_retr alone
    stack.config = replace(stack.config, reactions=replace(reactions, retraction_onset_level=0.0))
    fixed = stack.reaction_goal(Action.RETRACTION).goal - stack.output.x_hat
    assert np.hypot(*fixed[:2]) == pytest.approx(0.002)


@pytest.mark.parametrize("chain", [0, 1, 2])
def test_platform_rotation_opening_opens_the_chain(model_params, chain):
    # poses where the platform rotation acts on the chain's clamping angle (|dqp/dphi| ~ 0.14)
    pose = {0: [0.052, 0.138, 0.435], 1: [0.126, 0.058, -0.425], 2: [-0.141, 0.038, -0.415]}
    x0 = np.array(pose[chain])
    plant = Plant(model_params, BenchConfig().ideal())
    config = BenchConfig().stack
    config = replace(
        config, reactions=replace(config.reactions, opening_variant="platform_rotation")
    )
    stack = RobotStack(model_params, config)
    plant.reset(x0)
    model = RobotModel(model_params)

    def on_tick(k, plant, stack):
        if k == 50:
            stack.command(Action.STRUCTURE_OPENING, chain)

    _, _, x = closed_loop(plant, stack, 1500, on_tick)
    assert stack.output.mode == Mode.STRUCTURE_OPENING and stack.output.chain == chain
    dphi = x[-1, 2] - x0[2]
    assert abs(dphi) == pytest.approx(math.radians(10.0), abs=math.radians(0.5))
    np.testing.assert_allclose(x[-1, :2], x0[:2], atol=1e-3)
    opened = model.clamping_angles(x[-1])[chain] - model.clamping_angles(x0)[chain]
    assert opened > math.radians(1.0)


def test_the_hard_limit_stops_the_task_in_zero_g_but_not_a_reaction(model_params):
    plant = Plant(model_params, BenchConfig().ideal())
    stack = RobotStack(model_params, BenchConfig().stack)
    plant.reset(np.zeros(3))
    stack.move_to(np.array([0.1, 0.0, 0.0]))
    seen = {}

    def on_tick(k, plant, stack):
        out = stack.output
        if k == 300:  # moving along +x at 0.3 m/s: pushed back hard
            plant.set_external_wrench([-75.0, 0.0, 0.0])
        if out.hard_limit and "k" not in seen:  # the person stops once the robot gives way
            seen["k"] = k
            plant.set_external_wrench([0.0, 0.0, 0.0])
        if k == 500:  # the task may not resume
            stack.move_to(np.array([0.1, 0.0, 0.0]))
        if k == 520:
            seen["before"] = (out.mode, out.reason)
            seen["path"] = stack.path_velocity.copy()  # the motion the hard limit stopped
            stack.command(Action.RETRACTION)  # a reaction is run
        if k == 600:  # pushed past the hard limit again, in the reaction: it goes on
            plant.set_external_wrench([0.0, 75.0, 0.0])
        if 600 < k <= 640:
            seen["over"] = seen.get("over", False) or out.hard_limit
        if k == 640:
            plant.set_external_wrench([0.0, 0.0, 0.0])

    _, _, x = closed_loop(plant, stack, 1400, on_tick)
    assert seen["before"] == (Mode.ZERO_G, Reason.HARD_LIMIT)
    assert seen["path"][0] > 0.05  # it was moving along +x
    assert seen["over"]  # the reaction's estimate passed the hard limit
    out = stack.output
    assert out.mode == Mode.RETRACTION and out.reason == Reason.COMMANDED
    assert out.x_d[0] < x[521, 0] - 0.09  # back along the stopped path, d_retr
    stack.reset()
    out = stack.step(plant.measure())
    assert out.mode == Mode.MOVE


def test_model_failure_falls_back_to_zero_g_without_raising(model_params):
    stack = RobotStack(model_params, BenchConfig().stack)
    home = RobotModel(model_params).inverse_kinematics(np.zeros(3))
    at_rest = np.zeros(3)  # the IMU's sample
    out = stack.step(Measurement(0.0, home.qa, home.qp, np.zeros(3), at_rest))
    assert out.mode == Mode.MOVE
    bad = home.qa.copy()
    bad[1] = np.nan
    out = stack.step(Measurement(0.001, bad, home.qp, np.zeros(3)))
    assert out.mode == Mode.ZERO_G and out.reason == Reason.MODEL_FAILURE
    np.testing.assert_array_equal(out.tau_a, 0.0)


def test_a_forked_stack_ticks_on_buffers_of_its_own(model_params):
    plant = Plant(model_params, BenchConfig())
    stack = RobotStack(model_params, BenchConfig().stack)
    plant.reset(np.zeros(3))
    stack.move_to(np.array([0.05, 0.0, 0.0]))
    for _ in range(50):  # under way
        plant.apply(stack.step(plant.measure()).tau_a)
    fork = stack.fork()
    data, original = fork.data, stack.data
    model_arrays = (data.legs, data.platform, data.model_settings, data.model, data.info)
    assert all(a is b for a, b in zip(fork.model.kernel_arrays, model_arrays, strict=True))
    # the fork's estimates are views of its own tick buffers...
    assert np.shares_memory(fork.output.x_hat, data.model)
    assert np.shares_memory(fork.output.tau_a, data.state)
    arrays = (*model_arrays, data.state, data.settings, data.flags)
    originals = (*stack.model.kernel_arrays, original.state, original.settings, original.flags)
    # ...none of the original's, which its ticks leave as they were
    assert not any(np.shares_memory(a, b) for a, b in zip(arrays, originals, strict=True))
    before = [a.copy() for a in originals]
    fork.step(plant.measure())
    for a, b in zip(originals, before, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(fork.output.x_hat, stack.output.x_hat)


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_the_stack_reads_no_simulation_truth(model_params):
    # the robot side imports nothing of the simulator...
    for package in ("control", "robot"):
        for path in (SRC / package).rglob("*.py"):
            bad = {n for n in _imports(path) if n.startswith(("prcontact.sim", "mujoco"))}
            assert not bad, f"{path} imports {bad}"
    # ...is stepped with exactly what a robot measures...
    fields = [f.name for f in dataclasses.fields(Measurement)]
    assert fields == ["t", "qa", "qp", "tau_a", "imu"]  # the IMU: a sensor on the platform
    # ...and its outputs are a function of the measurements alone: a replay through a
    # fresh stack reproduces them bit for bit
    plant = Plant(model_params, BenchConfig())
    stack = RobotStack(model_params, BenchConfig().stack)
    plant.reset(np.zeros(3))
    stack.move_to(np.array([0.1, 0.05, 0.1]))
    measurements, outputs = [], []
    for k in range(400):
        m = plant.measure()
        out = stack.step(m)
        if k == 200:
            stack.command(Action.STRUCTURE_OPENING, 1)
        plant.apply(out.tau_a)
        measurements.append(m)
        outputs.append(np.concatenate([out.tau_a, out.F_ext_hat, out.x_hat]))
    replay = RobotStack(model_params, BenchConfig().stack)
    replay.move_to(np.array([0.1, 0.05, 0.1]))
    for k, m in enumerate(measurements):
        out = replay.step(m)
        if k == 200:
            replay.command(Action.STRUCTURE_OPENING, 1)
        np.testing.assert_array_equal(
            np.concatenate([out.tau_a, out.F_ext_hat, out.x_hat]), outputs[k]
        )


@pytest.mark.parametrize("chain", [0, 1, 2])
def test_chain_joint_opening_opens_the_gap_in_closed_loop(model_params, chain):
    x0 = np.array([0.02, -0.01, 0.05])
    plant = Plant(model_params, BenchConfig().ideal())
    reactions = BenchConfig().stack.reactions
    stack = RobotStack(model_params, BenchConfig().stack)
    plant.reset(x0)
    model = RobotModel(model_params)

    def on_tick(k, plant, stack):
        if k == 50:
            stack.command(Action.STRUCTURE_OPENING, chain)

    _, _, x = closed_loop(plant, stack, 1000, on_tick)
    assert stack.output.mode == Mode.STRUCTURE_OPENING and stack.output.reaction_fraction == 1.0
    before, after = model.inverse_kinematics(x0), model.inverse_kinematics(x[-1])
    # the gap pi - qp of the chain opens by the configured amount, its motor moves at most
    # by the configured active angle, the orientation is kept (opening_keep = orientation)
    opened = before.qp[chain] - after.qp[chain]
    assert opened == pytest.approx(reactions.opening_passive_angle, abs=2e-3)
    assert abs(after.qa[chain] - before.qa[chain]) <= reactions.opening_active_angle + 2e-3
    assert x[-1, 2] == pytest.approx(x0[2], abs=2e-3)
