"""Dynamics: published values, energy and power laws, independent oracles, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from scipy.integrate import solve_ivp

from prcontact.robot import RobotModel, symmetric_robot
from prcontact.robot.dynamics import leg_dynamics
from prcontact.robot.kinematics import leg_kinematics

from conftest import poses, twists

H = 1e-6


def fd(f, x, direction):
    return (np.asarray(f(x + H * direction)) - np.asarray(f(x - H * direction))) / (2 * H)


def test_mass_matrix_check_value_at_home(imes):
    # docs/sources.md: M_x(0) with the measured geometry, within about 0.5 %
    expected = np.array([[3.916, -0.036, 0.008], [-0.036, 3.897, -0.008], [0.008, -0.008, 0.0517]])
    M = imes.mass_matrix(np.zeros(3))
    np.testing.assert_allclose(np.diag(M), np.diag(expected), rtol=0.005)
    off = ~np.eye(3, dtype=bool)  # published to three decimals
    np.testing.assert_allclose(M[off], expected[off], atol=0.0006)


def test_leg_mass_matrix_has_the_published_base_parameters():
    # docs/sources.md: p1 = 0.6054, p2 = 0.0966, p3 = 0.1357 (kg m^2), leg matrix
    # [[p1 + 2 p3 cos qp, p2 + p3 cos qp], [p2 + p3 cos qp, p2]]
    model = RobotModel(symmetric_robot())
    for x in ([0.0, 0.0, 0.0], [0.12, -0.2, 0.3]):
        legs, _ = leg_kinematics(model.packed, x)
        M = leg_dynamics(model.packed, legs).M[0]
        cq = legs.cos_qp[0]
        p1, p2, p3 = 0.6054, 0.0966, 0.1357
        # each published to four digits: within half a unit of the last one
        np.testing.assert_allclose(M[:, 0, 0], p1 + 2 * p3 * cq, atol=1.5e-4)
        np.testing.assert_allclose(M[:, 0, 1], p2 + p3 * cq, atol=1e-4)
        np.testing.assert_allclose(M[:, 1, 1], p2, atol=5e-5)


@given(x=poses)
def test_mass_matrix_is_symmetric_positive_definite(model, x):
    M = model.mass_matrix(x)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
    assert np.linalg.eigvalsh(M).min() > 0.01


def body_states(model: RobotModel, x: np.ndarray) -> list[tuple[float, float, np.ndarray, float]]:
    """(mass, inertia, centre-of-mass position, absolute angle) of all 7 bodies, from the
    body geometry alone: an oracle independent of the Jacobians and the leg mass matrix."""
    out = []
    angles = model.inverse_kinematics(x)
    for i, leg in enumerate(model.params.legs):
        t1 = leg.psi + angles.qa[i]
        t2 = t1 + angles.qp[i]
        B = np.array(leg.base)
        for body, origin, t in (
            (leg.active, B, t1),
            (leg.passive, B + leg.l1 * np.array([np.cos(t1), np.sin(t1)]), t2),
        ):
            R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
            out.append((body.mass, body.inertia, origin + R @ np.array(body.com), t))
    p = model.params.platform
    R = np.array([[np.cos(x[2]), -np.sin(x[2])], [np.sin(x[2]), np.cos(x[2])]])
    out.append((p.mass, p.inertia, x[:2] + R @ np.array(p.com), x[2]))
    return out


def kinetic_energy(model: RobotModel, x: np.ndarray, xd: np.ndarray) -> float:
    """Sum of 1/2 m v^2 + 1/2 I w^2 over all bodies, velocities by central differences."""
    plus, minus = body_states(model, x + H * xd), body_states(model, x - H * xd)
    T = 0.0
    for (m, inertia, cp, tp), (_, _, cm, tm) in zip(plus, minus, strict=True):
        v = (cp - cm) / (2 * H)
        w = (tp - tm) / (2 * H)
        T += 0.5 * m * v @ v + 0.5 * inertia * w * w
    return T


@given(x=poses, xd=twists)
def test_mass_matrix_gives_the_kinetic_energy_of_all_bodies(model, x, xd):
    T = kinetic_energy(model, x, xd)
    assert 0.5 * xd @ model.mass_matrix(x) @ xd == pytest.approx(T, rel=1e-7, abs=1e-12)


@given(x=poses, xd=twists)
def test_velocity_terms_follow_from_the_mass_matrix_by_lagrange(model, x, xd):
    # c_k = sum_ij (dM_ki/dx_j - 1/2 dM_ij/dx_k) xd_i xd_j, with dM/dx by finite differences
    eye = np.eye(3)
    dM = np.stack([fd(model.mass_matrix, x, e) for e in eye])  # dM[j] = dM/dx_j
    c = np.einsum("jki,i,j->k", dM, xd, xd) - 0.5 * np.einsum("kij,i,j->k", dM, xd, xd)
    np.testing.assert_allclose(model.velocity_terms(x, xd), c, rtol=1e-6, atol=1e-8)


@given(x=poses, xd=twists)
def test_mass_matrix_derivative_minus_twice_coriolis_is_skew_symmetric(model, x, xd):
    M_dot = fd(model.mass_matrix, x, xd)
    N = M_dot - 2.0 * model.coriolis_matrix(x, xd)
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * np.abs(M_dot).max() + 1e-8)
    # and the power balance it implies: xd^T (M_dot xd - 2 c_x) = 0
    assert xd @ (M_dot @ xd - 2 * model.velocity_terms(x, xd)) == pytest.approx(0, abs=1e-7)


@pytest.mark.parametrize("path", ["batched", "realtime"])
def test_free_motion_without_friction_conserves_kinetic_energy(model, path):
    frictionless = RobotModel(model.params.frictionless())
    rt = frictionless.realtime()
    tau = np.zeros(3)

    def rhs(_t, s):
        x, xd = s[:3], s[3:]
        if path == "batched":
            xdd = frictionless.forward_dynamics(x, xd, tau)
        else:
            rt.update_pose(x, xd)
            rt.raise_for_status()
            xdd = np.linalg.solve(rt.M_x, -rt.c_x)
        return np.concatenate([xd, xdd])

    x0 = np.array([0.02, -0.03, 0.1])
    xd0 = np.array([0.12, 0.08, 0.6])
    sol = solve_ivp(
        rhs,
        (0.0, 1.0),
        np.concatenate([x0, xd0]),
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        dense_output=False,
    )
    assert sol.success
    xs, xds = sol.y[:3].T, sol.y[3:].T
    assert np.linalg.norm(xs[-1, :2] - x0[:2]) > 0.05  # it really moved
    M = frictionless.mass_matrix(xs)
    T = 0.5 * np.einsum("ni,nij,nj->n", xds, M, xds)
    assert np.abs(T / T[0] - 1.0).max() < 1e-6


@given(x=poses, xd=twists, xdd=twists, F_ext=twists)
def test_inverse_and_forward_dynamics_are_inverse(model, x, xd, xdd, F_ext):
    F_m = model.inverse_dynamics(x, xd, xdd, F_ext)
    tau = model.actuator_torques(x, F_m)
    np.testing.assert_allclose(model.platform_forces(x, tau), F_m, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        model.forward_dynamics(x, xd, tau, F_ext), xdd, rtol=1e-8, atol=1e-8
    )


@given(x=poses, xd=twists, F_m=twists)
def test_motor_torques_deliver_the_platform_power(model, x, xd, F_m):
    qad = model.jacobian_qa_x(x) @ xd
    tau = model.actuator_torques(x, F_m)
    assert tau @ qad == pytest.approx(F_m @ xd, rel=1e-10, abs=1e-12)


@given(x=poses, xd=twists)
def test_friction_dissipates_and_has_a_dead_band(model, x, xd):
    F = model.friction_force(x, xd)
    assert xd @ F >= 0.0
    # power balance: platform-side friction power equals the sum over the nine joints
    qd = model.jacobian_q_x(x) @ xd
    L = model.packed.legs
    rv = np.stack([L[:, 16], L[:, 18], L[:, 20]], -1).reshape(9)
    rc = np.stack([L[:, 17], L[:, 19], L[:, 21]], -1).reshape(9)
    tau = rv * qd + np.where(np.abs(qd) >= 0.01, rc * np.sign(qd), 0.0)
    assert xd @ F == pytest.approx(qd @ tau, rel=1e-10, abs=1e-12)
    # below the dead band only viscous friction is left
    slow = 1e-4 * xd
    qd_slow = 1e-4 * qd
    assert np.abs(qd_slow).max() < 0.01
    J = model.jacobian_q_x(x)
    np.testing.assert_allclose(
        model.friction_force(x, slow), J.T @ (rv * qd_slow), rtol=1e-10, atol=1e-15
    )


def test_published_friction_acts_on_the_platform(imes):
    # the active joints' Coulomb friction (0.56-0.64 N m) dominates: a few newtons
    F = imes.friction_force(np.zeros(3), [0.3, 0.0, 0.0])
    assert 1.0 < abs(F[0]) < 10.0
