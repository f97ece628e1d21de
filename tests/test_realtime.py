"""The compiled single-pose path equals the batched path, and fails with a status, not a raise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from prcontact.errors import ForwardKinematicsError, SingularPoseError, UnreachablePoseError
from prcontact.robot import RobotModel
from prcontact.robot.realtime import ModelStatus

from conftest import poses, twists


@pytest.fixture(scope="module")
def realtime(model):
    return model.realtime()


def close(a, b, tol=1e-12):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol * max(1.0, np.abs(b).max()))


@given(x=poses, xd=twists)
def test_single_pose_path_equals_batched_path(model, realtime, x, xd):
    assert realtime.update_pose(x, xd) == ModelStatus.OK
    angles = model.inverse_kinematics(x)
    close(realtime.q, np.stack([angles.qa, angles.qp, angles.qc], -1))
    close(realtime.J_qa_x, model.jacobian_qa_x(x))
    close(realtime.J_x_qa, model.jacobian_x_qa(x))
    J_q_x = model.jacobian_q_x(x)
    close(realtime.G.reshape(3, 2, 3), J_q_x.reshape(3, 3, 3)[:, :2])
    close(realtime.G_dot, model.jacobian_q_x_dot(x, xd).reshape(3, 3, 3)[:, :2])
    close(realtime.M_x, model.mass_matrix(x))
    close(realtime.C_x, model.coriolis_matrix(x, xd))
    close(realtime.c_x, model.velocity_terms(x, xd))
    close(realtime.F_fr_x, model.friction_force(x, xd))
    m = model.singularity_measure(x)
    close(realtime.measure, [m.platform, m.legs])
    xdd = np.array([0.3, -1.0, 2.0])
    F_ext = np.array([5.0, -3.0, 0.4])
    F, tau, F_back, xdd_back = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    realtime.inverse_dynamics(xdd, F)
    close(F, model.inverse_dynamics(x, xd, xdd))
    realtime.actuator_torques(F, tau)
    close(tau, model.actuator_torques(x, F))
    realtime.platform_forces(tau, F_back)
    close(F_back, F, 1e-10)
    realtime.forward_dynamics(tau, F_ext, xdd_back)
    close(xdd_back, model.forward_dynamics(x, xd, tau, F_ext), 1e-10)
    assert realtime.update_jacobians(x) == ModelStatus.OK
    close(realtime.J_x_qa, model.jacobian_x_qa(x))


@given(x=poses, xd=twists, noise=st.floats(-2e-3, 2e-3))
def test_update_from_measurements_equals_batched_forward_kinematics(model, realtime, x, xd, noise):
    angles = model.inverse_kinematics(x)
    qad = model.jacobian_qa_x(x) @ xd
    assert realtime.update(angles.qa, qad, angles.qp + noise) == ModelStatus.OK
    fk = model.forward_kinematics(angles.qa, qp=angles.qp + noise)
    close(realtime.x, fk.x)
    assert realtime.iterations == fk.iterations
    close(realtime.xd, model.jacobian_x_qa(fk.x) @ qad)
    close(realtime.M_x, model.mass_matrix(fk.x))
    close(realtime.c_x, model.velocity_terms(fk.x, realtime.xd))
    # the next tick may start from the previous pose instead of the passive encoders
    assert realtime.update(angles.qa, qad) == ModelStatus.OK
    np.testing.assert_allclose(realtime.x, x, atol=20 * model.fk_tolerance)


def test_failures_return_a_status_and_raise_only_on_request(imes):
    rt = imes.realtime()
    home = imes.inverse_kinematics(np.zeros(3))
    zero = np.zeros(3)

    assert rt.update(np.array([np.nan, 0.0, 0.0]), zero, home.qp) == ModelStatus.NON_FINITE_INPUT
    with pytest.raises(ValueError, match="NaN or infinite"):
        rt.raise_for_status()
    assert rt.update(home.qa, np.array([0.0, np.inf, 0.0])) == ModelStatus.NON_FINITE_INPUT
    assert rt.update_pose(zero, np.array([0.0, 0.0, np.nan])) == ModelStatus.NON_FINITE_INPUT

    assert rt.update_pose(np.array([-0.9, 1.4, 0.0]), zero) == ModelStatus.UNREACHABLE
    assert rt.failed_leg == 0
    with pytest.raises(UnreachablePoseError, match="leg 1"):
        rt.raise_for_status()

    leg = imes.params.legs[0]
    B = np.array(leg.base)
    C = B - (leg.l1 + leg.l2 - 1e-9) * B / np.linalg.norm(B)
    stretched = np.array([*(C - np.array(leg.coupling)), 0.0])
    assert rt.update_pose(stretched, zero) == ModelStatus.LEG_SINGULAR
    with pytest.raises(SingularPoseError, match="leg 1"):
        rt.raise_for_status()

    stingy = RobotModel(imes.params, fk_max_iterations=1).realtime()
    stingy.x[:] = [0.05, -0.05, 0.3]
    assert stingy.update(home.qa, zero) == ModelStatus.FK_NOT_CONVERGED
    with pytest.raises(ForwardKinematicsError):
        stingy.raise_for_status()

    assert rt.update_pose(zero, zero) == ModelStatus.OK
    rt.raise_for_status()  # nothing to raise


def test_platform_singularity_status(imes):
    rt = RobotModel(imes.params, singular_tolerance=0.5).realtime()
    # the measure falls below 0.5 well before the singularity near phi = -123.5 deg
    assert rt.update_pose(np.array([0.0, 0.0, np.deg2rad(-120.0)]), np.zeros(3)) == (
        ModelStatus.PLATFORM_SINGULAR
    )
    with pytest.raises(SingularPoseError, match="platform singularity"):
        rt.raise_for_status()
