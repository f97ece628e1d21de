"""Kinematics: published check values, round trips, finite-difference Jacobians, errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from prcontact.errors import ForwardKinematicsError, SingularPoseError, UnreachablePoseError
from prcontact.robot import RobotModel, load_robot, wrap_angle

from conftest import IMES_TOML, poses, twists

H = 1e-6  # central finite-difference step (m, rad)


def fd(f, x, direction):
    """Central difference of f at x along direction."""
    return (np.asarray(f(x + H * direction)) - np.asarray(f(x - H * direction))) / (2 * H)


def test_inverse_kinematics_check_values_at_home(imes):
    # docs/sources.md: measured base joints and identified link lengths at x = 0
    angles = imes.inverse_kinematics(np.zeros(3))
    np.testing.assert_allclose(np.rad2deg(angles.qa), [25.5184, 25.9632, 24.3787], atol=1e-4)
    np.testing.assert_allclose(np.rad2deg(angles.qp), [122.3049, 121.7747, 124.6086], atol=1e-4)


def test_nominal_link_lengths_move_home_angles_by_at_most_five_hundredths_degree(imes):
    nominal = imes.params.with_changes(
        legs=tuple(replace(leg, l1=0.5816, l2=0.6198) for leg in imes.params.legs)
    )
    a = imes.inverse_kinematics(np.zeros(3))
    b = RobotModel(nominal).inverse_kinematics(np.zeros(3))
    shift = np.rad2deg(np.abs(np.concatenate([a.qa - b.qa, a.qp - b.qp])))
    assert 0.005 < shift.max() <= 0.05


@given(x=poses)
def test_joint_angles_close_every_loop(model, x):
    angles = model.inverse_kinematics(x)
    E = model.elbows(angles.qa)
    L = model.packed.legs
    t2 = angles.qa + angles.qp + L[:, 2]
    C_leg = E + L[:, 4, None] * np.stack([np.cos(t2), np.sin(t2)], -1)
    np.testing.assert_allclose(C_leg, model.coupling_points(x), atol=1e-12)
    # coupling angle closes the rotation: psi + qa + qp + qc = phi (mod 2 pi)
    np.testing.assert_allclose(wrap_angle(t2 + angles.qc - x[2]), 0.0, atol=1e-12)
    assert np.all((angles.qp > 0) & (angles.qp < np.pi))  # default working mode


@given(x=poses, noise=st.floats(-2e-3, 2e-3))
def test_forward_kinematics_inverts_inverse_kinematics(model, x, noise):
    angles = model.inverse_kinematics(x)
    # start from passive encoders that are off by up to 2 mrad, as real encoders may be
    fk = model.forward_kinematics(angles.qa, qp=angles.qp + noise)
    # a loop-closure error of 1e-7 m is up to 1e-6 rad over the 0.1 m platform radius
    np.testing.assert_allclose(fk.x, x, atol=20 * model.fk_tolerance)
    assert fk.residual <= model.fk_tolerance
    assert fk.iterations <= 4


@given(x=poses, offset=twists)
def test_forward_kinematics_from_previous_pose(model, x, offset):
    angles = model.inverse_kinematics(x)
    fk = model.forward_kinematics(angles.qa, x0=x + 0.01 * offset)  # up to 5 mm, 15 mrad off
    np.testing.assert_allclose(fk.x, x, atol=20 * model.fk_tolerance)


def test_batched_shapes_are_kept(model):
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(-0.2, 0.2, (10, 2)), rng.uniform(-0.3, 0.3, 10)])
    xb = x.reshape(2, 5, 3)
    assert model.inverse_kinematics(xb).qa.shape == (2, 5, 3)
    assert model.jacobian_q_x(xb).shape == (2, 5, 9, 3)
    assert model.mass_matrix(xb).shape == (2, 5, 3, 3)
    a = model.inverse_kinematics(xb)
    fk = model.forward_kinematics(a.qa, qp=a.qp)
    assert fk.x.shape == (2, 5, 3)
    np.testing.assert_allclose(fk.x, xb, atol=1e-7)
    np.testing.assert_allclose(model.mass_matrix(xb)[1, 3], model.mass_matrix(x[8]), rtol=1e-14)


@given(x=poses, xd=twists)
def test_joint_jacobian_matches_finite_differences(model, x, xd):
    def q(p):
        return model.inverse_kinematics(p).q

    dq = wrap_angle(q(x + H * xd) - q(x - H * xd)) / (2 * H)
    np.testing.assert_allclose(model.jacobian_q_x(x) @ xd, dq, rtol=1e-6, atol=1e-6)


@given(x=poses, qad=twists)
def test_jacobian_x_qa_matches_forward_kinematics_derivative(model, x, qad):
    qa = model.inverse_kinematics(x).qa
    tight = RobotModel(model.params, fk_tolerance=1e-14)  # resolve the 1e-6 rad steps

    def fk(qa_):
        return tight.forward_kinematics(qa_, x0=x).x

    J = model.jacobian_x_qa(x)
    np.testing.assert_allclose(J @ qad, fd(fk, qa, qad), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(J @ model.jacobian_qa_x(x), np.eye(3), atol=1e-10)


@given(x=poses)
def test_jacobian_x_qa_equals_papers_reduced_constraint_formula(model, x):
    # J_x,qa = -(d delta_red / dx)^-1 d delta_red / dqa (seed eq. 2), by finite differences
    qa = model.inverse_kinematics(x).qa
    l2 = model.packed.legs[:, 4]

    def delta(x_, qa_):
        r = model.coupling_points(x_) - model.elbows(qa_)
        return np.sum(r * r, axis=-1) - l2**2

    eye = np.eye(3)
    d_dx = np.column_stack([fd(lambda p: delta(p, qa), x, e) for e in eye])
    d_dqa = np.column_stack([fd(lambda a: delta(x, a), qa, e) for e in eye])
    np.testing.assert_allclose(
        model.jacobian_x_qa(x), -np.linalg.solve(d_dx, d_dqa), rtol=1e-6, atol=1e-7
    )


@given(x=poses, xd=twists)
def test_jacobian_time_derivatives_match_finite_differences(model, x, xd):
    np.testing.assert_allclose(
        model.jacobian_q_x_dot(x, xd), fd(model.jacobian_q_x, x, xd), rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(
        model.jacobian_x_qa_dot(x, xd), fd(model.jacobian_x_qa, x, xd), rtol=1e-5, atol=1e-6
    )


@given(x=poses, xd=twists)
def test_clamping_angles_and_their_gradients(model, x, xd):
    q_cl = model.clamping_angles(x)
    np.testing.assert_allclose(q_cl, np.pi - model.inverse_kinematics(x).qp)
    np.testing.assert_allclose(
        model.clamping_angle_gradient(x) @ xd,
        fd(model.clamping_angles, x, xd),
        rtol=1e-6,
        atol=1e-6,
    )


def test_experiment_workspace_is_far_from_singularities(imes):
    rng = np.random.default_rng(0)
    r = 0.35 * np.sqrt(rng.uniform(size=2000))
    t = rng.uniform(0, 2 * np.pi, 2000)
    x = np.column_stack([r * np.cos(t), r * np.sin(t), np.deg2rad(rng.uniform(-29, 29, 2000))])
    m = imes.singularity_measure(x)
    assert m.platform.min() > 0.3
    assert m.legs.min() > 0.15


def test_unreachable_pose_names_the_leg(imes):
    # far out along leg 2's base direction: leg 1 and leg 3 cannot reach
    x = np.array([-0.9, 1.4, 0.0])
    with pytest.raises(UnreachablePoseError, match=r"out of reach of leg 1") as info:
        imes.inverse_kinematics(x)
    assert info.value.leg == 0
    # the pose index is named in a batch
    batch = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.8, -0.9, 0.0]])
    with pytest.raises(UnreachablePoseError, match=r"pose index 2") as info:
        imes.mass_matrix(batch)
    assert info.value.index == 2


def test_stretched_leg_is_a_leg_singularity(imes):
    leg = imes.params.legs[0]
    B = np.array(leg.base)
    u = -B / np.linalg.norm(B)
    C = B + (leg.l1 + leg.l2 - 1e-9) * u
    x = np.array([*(C - np.array(leg.coupling)), 0.0])
    with pytest.raises(SingularPoseError, match="leg 1 is stretched or folded") as info:
        imes.jacobian_q_x(x)
    assert info.value.kind == "leg"
    assert info.value.leg == 0


def test_platform_singularity_is_detected(imes):
    loose = RobotModel(imes.params, singular_tolerance=1e-12)
    res = minimize_scalar(
        lambda phi: float(loose.singularity_measure([0.0, 0.0, phi]).platform),
        bounds=(np.deg2rad(-130), np.deg2rad(-115)),
        method="bounded",
        options={"xatol": 1e-12},
    )
    x = np.array([0.0, 0.0, res.x])
    assert loose.singularity_measure(x).platform < 1e-6
    with pytest.raises(SingularPoseError, match="platform singularity") as info:
        imes.jacobian_x_qa(x)
    assert info.value.kind == "platform"
    with pytest.raises(SingularPoseError):
        imes.actuator_torques(x, [1.0, 0.0, 0.0])
    # J_x,qa really blows up there
    assert np.abs(loose.jacobian_x_qa(x)).max() > 1e3 * np.abs(imes.jacobian_x_qa([0, 0, 0])).max()


def test_forward_kinematics_reports_non_convergence(imes):
    x = np.array([0.1, 0.05, 0.2])
    qa = imes.inverse_kinematics(x).qa
    stingy = RobotModel(imes.params, fk_max_iterations=1)
    with pytest.raises(ForwardKinematicsError, match="did not converge within 1 iterations") as e:
        stingy.forward_kinematics(qa, x0=x + [0.05, -0.05, 0.3])
    assert e.value.iterations == 1
    assert e.value.residual > stingy.fk_tolerance
    # active angles that no platform pose can satisfy never converge
    with pytest.raises(ForwardKinematicsError):
        imes.forward_kinematics(qa + [2.0, -2.0, 2.0], x0=x)


def test_forward_kinematics_needs_a_start(imes):
    with pytest.raises(ValueError, match="pass the passive encoder angles qp or a previous pose"):
        imes.forward_kinematics(np.zeros(3))


def test_plant_and_model_geometry_differ_by_calibration_residuals():
    model = RobotModel(load_robot(IMES_TOML, "model"))
    plant = RobotModel(load_robot(IMES_TOML, "plant"))
    a = plant.inverse_kinematics(np.zeros(3))
    x_model = model.forward_kinematics(a.qa, qp=a.qp).x
    # sub-millimetre residuals move the pose the model infers by well under a millimetre
    assert 1e-6 < np.linalg.norm(x_model[:2]) < 1e-3
