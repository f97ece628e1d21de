"""The analytic operational-space dynamics against MuJoCo, built from the same parameters.

The MuJoCo model is the bench's MJCF (:func:`prcontact.sim.mjcf.build_model`): nine dof
``qa1, qp1, qa2, qp2, qa3, qp3, px, py, pphi``, the legs closed to the platform by three
site ``connect`` equalities. The map ``G`` from the twist to the nine joint rates and the
leg accelerations ``G' xd`` are taken from MuJoCo's own constraint Jacobian ``J_c`` (tip
minus coupling-point site Jacobians) and its time derivative (``mj_jacDot``), not from the
analytic Jacobians, so this is an independent check of kinematics and dynamics together::

    J_c,leg v_leg = -J_c,P xd                     ->  G = [-J_c,leg^-1 J_c,P; I]
    J_c,leg a_leg = -J_c' qvel   (xdd = 0)        ->  a = [a_leg; 0] = G' xd
    M_x = G^T M G,    c_x = G^T (qfrc_bias + M a)

with ``M`` from ``mj_fullM`` and ``qfrc_bias`` the joint-space Coriolis and centrifugal
forces (gravity along -z has no component on these joints). Requirement: ``M_x`` and
``c_x`` agree with :class:`prcontact.robot.RobotModel` to 1e-9 relative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from hypothesis import given

from prcontact.robot import RobotModel, RobotParameters
from prcontact.sim.config import BenchConfig
from prcontact.sim.mjcf import build_model

from conftest import ROBOTS, poses, twists

RTOL = 1e-9  # the requirement, relative to the largest entry


@dataclass
class Plant:
    """A robot's parameters, its analytic model and the MuJoCo model built from them."""

    name: str
    params: RobotParameters
    model: RobotModel
    m: mujoco.MjModel
    d: mujoco.MjData
    tips: list[int]
    cps: list[int]


def make_plant(name: str) -> Plant:
    params = ROBOTS[name]().frictionless()
    m, _ = build_model(params, BenchConfig())
    site = mujoco.mjtObj.mjOBJ_SITE
    return Plant(
        name=name,
        params=params,
        model=RobotModel(params),
        m=m,
        d=mujoco.MjData(m),
        tips=[mujoco.mj_name2id(m, site, f"tip{i + 1}") for i in range(3)],
        cps=[mujoco.mj_name2id(m, site, f"cp{i + 1}") for i in range(3)],
    )


@pytest.fixture(params=sorted(ROBOTS), scope="module")
def plant(request) -> Plant:
    """Each test robot (IMES model set, asymmetric), analytic and in MuJoCo."""
    return make_plant(request.param)


def joint_positions(model: RobotModel, x: np.ndarray) -> np.ndarray:
    """``qpos`` of the pose: the analytic inverse kinematics, in MuJoCo's dof order."""
    angles = model.inverse_kinematics(x)
    q = np.empty(9)
    q[0:6:2] = angles.qa
    q[1:6:2] = angles.qp
    q[6:] = x
    return q


def constraint_jacobian(p: Plant) -> np.ndarray:
    """The (6, 9) in-plane rows of the three connects, ``J_tip,i - J_cp,i``."""
    J = np.zeros((6, p.m.nv))
    jt, jc = np.zeros((3, p.m.nv)), np.zeros((3, p.m.nv))
    for i in range(3):
        mujoco.mj_jacSite(p.m, p.d, jt, None, p.tips[i])
        mujoco.mj_jacSite(p.m, p.d, jc, None, p.cps[i])
        J[2 * i : 2 * i + 2] = (jt - jc)[:2]
    return J


def constraint_jacobian_dot_qvel(p: Plant) -> np.ndarray:
    """``J_c' qvel`` (6,), from ``mj_jacDot`` at the sites on their bodies."""
    out = np.zeros(6)
    jt, jc = np.zeros((3, p.m.nv)), np.zeros((3, p.m.nv))
    for i in range(3):
        t, c = p.tips[i], p.cps[i]
        mujoco.mj_jacDot(p.m, p.d, jt, None, p.d.site_xpos[t], p.m.site_bodyid[t])
        mujoco.mj_jacDot(p.m, p.d, jc, None, p.d.site_xpos[c], p.m.site_bodyid[c])
        out[2 * i : 2 * i + 2] = ((jt - jc) @ p.d.qvel)[:2]
    return out


def loop_gap(p: Plant) -> float:
    """Largest distance (m) between a passive-link tip and its coupling point."""
    return max(
        float(np.linalg.norm(p.d.site_xpos[t] - p.d.site_xpos[c]))
        for t, c in zip(p.tips, p.cps, strict=True)
    )


def mujoco_operational_dynamics(
    p: Plant, x: np.ndarray, xd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``M_x`` and ``c_x`` of the MuJoCo model at the state ``(x, xd)``."""
    m, d = p.m, p.d
    mujoco.mj_resetData(m, d)
    d.qpos[:] = joint_positions(p.model, x)
    mujoco.mj_forward(m, d)
    assert loop_gap(p) < 1e-12
    # gravity (along -z) has no component on the planar joints
    assert np.abs(d.qfrc_bias).max() < 1e-12
    Jc = constraint_jacobian(p)
    G = np.vstack([-np.linalg.solve(Jc[:, :6], Jc[:, 6:]), np.eye(3)])
    d.qvel[:] = G @ xd
    mujoco.mj_forward(m, d)
    assert np.abs(constraint_jacobian(p) @ d.qvel).max() < 1e-12 * (1.0 + np.abs(xd).max())
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    a = np.zeros(m.nv)
    a[:6] = -np.linalg.solve(Jc[:, :6], constraint_jacobian_dot_qvel(p))
    return G.T @ M @ G, G.T @ (d.qfrc_bias + M @ a)


def relative_errors(p: Plant, x: np.ndarray, xd: np.ndarray) -> tuple[float, float]:
    """``max|A - B| / max|B|`` of ``M_x`` and of ``c_x`` (MuJoCo ``A``, analytic ``B``).

    The ``c_x`` error is taken relative to at least ``1e-6 max|M_x| |xd|^2`` (its natural
    scale), so that a twist whose velocity terms nearly cancel does not blow it up, and
    ``|xd|^2`` is floored at 1e-12 (``|xd|`` ~ 1e-6), below which ``c_x`` is absolutely
    negligible and subnormal numbers would make a ratio meaningless.
    """
    M_mj, c_mj = mujoco_operational_dynamics(p, x, xd)
    M_an, c_an = p.model.mass_matrix(x), p.model.velocity_terms(x, xd)
    e_M = np.abs(M_mj - M_an).max() / np.abs(M_an).max()
    scale = max(np.abs(c_an).max(), 1e-6 * np.abs(M_an).max() * max(float(xd @ xd), 1e-12))
    e_c = np.abs(c_mj - c_an).max() / scale
    return float(e_M), float(e_c)


def random_states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Poses in the experiments' workspace (|p| <= 0.3 m, |phi| <= 25 deg) and twists."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r, t = 0.3 * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        phi = math.radians(rng.uniform(-25.0, 25.0))
        x = np.array([r * math.cos(t), r * math.sin(t), phi])
        xd = rng.uniform([-0.5, -0.5, -1.5], [0.5, 0.5, 1.5])
        out.append((x, xd))
    return out


def test_mjcf_is_assembled_at_qpos0_and_qpos0_is_the_home_pose(plant):
    m, d = plant.m, plant.d
    mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)
    assert loop_gap(plant) < 1e-12
    np.testing.assert_allclose(m.qpos0, joint_positions(plant.model, np.zeros(3)), atol=1e-15)
    assert [m.joint(j).name for j in range(m.njnt)] == [
        "qa1",
        "qp1",
        "qa2",
        "qp2",
        "qa3",
        "qp3",
        "px",
        "py",
        "pphi",
    ]


def test_gravity_does_no_work_in_the_plane(plant):
    assert np.linalg.norm(plant.m.opt.gravity) > 9.0
    for x, _ in random_states(10, seed=1):
        mujoco.mj_resetData(plant.m, plant.d)
        plant.d.qpos[:] = joint_positions(plant.model, x)
        mujoco.mj_forward(plant.m, plant.d)
        assert np.abs(plant.d.qfrc_bias).max() < 1e-12


@given(x=poses, xd=twists)
def test_operational_dynamics_match_mujoco(plant, x, xd):
    e_M, e_c = relative_errors(plant, x, xd)
    assert e_M <= RTOL
    assert e_c <= RTOL


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_worst_relative_error_over_seeded_states(name, capsys):
    p = make_plant(name)
    errors = np.array([relative_errors(p, x, xd) for x, xd in random_states(200, seed=2024)])
    worst_M, worst_c = errors.max(axis=0)
    with capsys.disabled():
        print(
            f"\n{name}: worst relative error over 200 states: M_x {worst_M:.2e}, c_x {worst_c:.2e}"
        )
    assert worst_M <= RTOL
    assert worst_c <= RTOL


def test_comparison_resolves_an_off_axis_centre_of_mass():
    # negative control: moving one passive link's centre of mass 1 mm off its axis in the
    # MuJoCo model only must be seen far above the tolerance
    p = make_plant("imes")
    body = mujoco.mj_name2id(p.m, mujoco.mjtObj.mjOBJ_BODY, "leg2_passive")
    p.m.body_ipos[body, 1] += 1e-3
    x, xd = np.array([0.1, -0.05, 0.2]), np.array([0.3, -0.2, 1.0])
    e_M, e_c = relative_errors(p, x, xd)
    assert e_M > 1e3 * RTOL
    assert e_c > 1e3 * RTOL
