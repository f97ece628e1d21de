"""Operational-space dynamics of the planar 3-RRR by the subsystem method, batched (numpy).

The robot is cut at the (massless) coupling joints into three serial 2-link legs and the
free platform (seed paper section 2.2, docs/sources.md). With ``G_i`` the map from ``xdot`` to the
leg's joint rates (:mod:`prcontact.robot.kinematics`)::

    M_x = M_P + sum_i G_i^T M_i G_i
    C_x = C_P + sum_i G_i^T (M_i G_i' + C_i G_i),    c_x = C_x xdot
    F_fr,x = J_q,x^T tau_fr(q')
    M_x xdd + c_x + F_fr,x = F_m + F_ext,    tau_a = J_x,qa^T F_m

``C_i`` and ``C_P`` are the Christoffel-symbol Coriolis matrices of the leg and of the
platform, so ``M_x' = C_x + C_x^T`` holds exactly (``M_x' - 2 C_x`` is skew-symmetric).
Gravity acts along -z and does no work in the plane (``g_x = 0``).

Leg i, links with masses ``m1, m2``, centres of mass ``s1, s2`` (2-vectors in the link
frames) and inertias ``I1, I2`` about them, in the coordinates ``[qa, qp]``::

    a(qp)  = m2 l1 (s2x cos qp - s2y sin qp)
    M_i    = [[K1 + K2 + 2 a, K2 + a], [K2 + a, K2]],  K1 = I1 + m1 |s1|^2 + m2 l1^2,
                                                       K2 = I2 + m2 |s2|^2
    C_i    = a'(qp) [[qp', qa' + qp'], [-qa', 0]]

(with ``s1y = s2y = 0`` these are the base parameters ``p1 = K1 + K2``, ``p2 = K2``,
``p3 cos qp = a`` of docs/sources.md). The platform, centre of mass ``s_P`` from ``P``::

    M_P = [[m I, m S R s_P], [(m S R s_P)^T, I_P + m |s_P|^2]],
    C_P = [[0, 0, -m phi' (R s_P)_x], [0, 0, -m phi' (R s_P)_y], [0, 0, 0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prcontact.robot.kinematics import LegKinematics, stack_joint_jacobian
from prcontact.robot.parameters import (
    DEADBAND,
    I1,
    I2,
    IP,
    L1,
    M1,
    M2,
    MP,
    RC_A,
    RC_C,
    RC_P,
    RV_A,
    RV_C,
    RV_P,
    S1X,
    S1Y,
    S2X,
    S2Y,
    SPX,
    SPY,
    PackedParameters,
)


@dataclass(frozen=True)
class LegDynamics:
    """Leg mass and Coriolis matrices, shapes (N, 3, 2, 2); ``C`` is ``None`` without rates."""

    M: np.ndarray
    C: np.ndarray | None


def leg_dynamics(P: PackedParameters, legs: LegKinematics) -> LegDynamics:
    """Mass and Coriolis matrices of the three serial legs in ``[qa, qp]``.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    legs : LegKinematics
        Leg kinematics of the poses (with rates for ``C``).

    Returns
    -------
    LegDynamics
        Per-leg matrices.
    """
    L = P.legs
    m2l1 = L[:, M2] * L[:, L1]
    cq, sq = legs.cos_qp, legs.sin_qp
    a = m2l1 * (L[:, S2X] * cq - L[:, S2Y] * sq)
    K1 = L[:, I1] + L[:, M1] * (L[:, S1X] ** 2 + L[:, S1Y] ** 2) + L[:, M2] * L[:, L1] ** 2
    K2 = L[:, I2] + L[:, M2] * (L[:, S2X] ** 2 + L[:, S2Y] ** 2)
    M = np.empty((*a.shape, 2, 2))
    M[..., 0, 0] = K1 + K2 + 2.0 * a
    M[..., 0, 1] = M[..., 1, 0] = K2 + a
    M[..., 1, 1] = K2
    if legs.qd is None:
        return LegDynamics(M, None)
    a_prime = -m2l1 * (L[:, S2X] * sq + L[:, S2Y] * cq)
    qad, qpd = legs.qd[..., 0], legs.qd[..., 1]
    C = np.empty_like(M)
    C[..., 0, 0] = a_prime * qpd
    C[..., 0, 1] = a_prime * (qad + qpd)
    C[..., 1, 0] = -a_prime * qad
    C[..., 1, 1] = 0.0
    return LegDynamics(M, C)


def _platform_com(P: PackedParameters, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(phi), np.sin(phi)
    sx, sy = P.platform[SPX], P.platform[SPY]
    return c * sx - s * sy, s * sx + c * sy


def platform_mass_matrix(P: PackedParameters, phi: np.ndarray) -> np.ndarray:
    """Mass matrix of the free platform in ``[x, y, phi]`` about ``P``, shape (N, 3, 3).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    phi : numpy.ndarray
        Platform angles (rad), shape (N,).

    Returns
    -------
    numpy.ndarray
        ``M_P``.
    """
    m = P.platform[MP]
    rcx, rcy = _platform_com(P, phi)
    M = np.zeros((len(phi), 3, 3))
    M[:, 0, 0] = M[:, 1, 1] = m
    M[:, 0, 2] = M[:, 2, 0] = -m * rcy
    M[:, 1, 2] = M[:, 2, 1] = m * rcx
    M[:, 2, 2] = P.platform[IP] + m * (P.platform[SPX] ** 2 + P.platform[SPY] ** 2)
    return M


def platform_coriolis_matrix(P: PackedParameters, phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Coriolis matrix ``C_P`` of the platform, shape (N, 3, 3).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    phi, w : numpy.ndarray
        Platform angles (rad) and angular rates (rad/s), shape (N,).

    Returns
    -------
    numpy.ndarray
        ``C_P`` with ``C_P xdot = [-m phi'^2 R s_P, 0]``.
    """
    m = P.platform[MP]
    rcx, rcy = _platform_com(P, phi)
    C = np.zeros((len(phi), 3, 3))
    C[:, 0, 2] = -m * w * rcx
    C[:, 1, 2] = -m * w * rcy
    return C


def _sum_over_legs(G: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``sum_i G_i^T B_i`` for G, B of shape (N, 3, 2, 3), as one (N, 3, 6) @ (N, 6, 3)
    product (much faster in numpy than a sum of 2x3 products or an einsum)."""
    n = len(G)
    return np.swapaxes(G.reshape(n, 6, 3), 1, 2) @ B.reshape(n, 6, 3)


def mass_matrix(P: PackedParameters, x: np.ndarray, legs: LegKinematics) -> np.ndarray:
    """Operational-space mass matrix ``M_x``, shape (N, 3, 3).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    x : numpy.ndarray
        Poses, shape (N, 3).
    legs : LegKinematics
        Leg kinematics at ``x``.

    Returns
    -------
    numpy.ndarray
        ``M_x`` (kg, kg m, kg m^2).
    """
    Mi = leg_dynamics(P, legs).M
    return platform_mass_matrix(P, x[:, 2]) + _sum_over_legs(legs.G, Mi @ legs.G)


def coriolis_matrix(
    P: PackedParameters, x: np.ndarray, xd: np.ndarray, legs: LegKinematics
) -> np.ndarray:
    """Operational-space Coriolis matrix ``C_x`` with ``c_x = C_x xdot``, shape (N, 3, 3).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    x, xd : numpy.ndarray
        Poses and twists, shape (N, 3).
    legs : LegKinematics
        Leg kinematics at ``x`` with the rates of ``xd``.

    Returns
    -------
    numpy.ndarray
        ``C_x``.
    """
    dyn = leg_dynamics(P, legs)
    inner = dyn.M @ legs.G_dot + dyn.C @ legs.G
    return platform_coriolis_matrix(P, x[:, 2], xd[:, 2]) + _sum_over_legs(legs.G, inner)


def joint_friction(P: PackedParameters, qd: np.ndarray) -> np.ndarray:
    """Friction torques of all nine joints, ``r_v q' + r_c sign(q')``.

    The Coulomb part is zeroed below the dead band ``|q'| < coulomb_deadband``.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    qd : numpy.ndarray
        Joint rates ordered ``[qa_1, qp_1, qc_1, ...]``, shape (N, 9).

    Returns
    -------
    numpy.ndarray
        Friction torques (N m), shape (N, 9).
    """
    L = P.legs
    rv = np.stack([L[:, RV_A], L[:, RV_P], L[:, RV_C]], -1).reshape(9)
    rc = np.stack([L[:, RC_A], L[:, RC_P], L[:, RC_C]], -1).reshape(9)
    moving = np.abs(qd) >= P.platform[DEADBAND]
    return rv * qd + np.where(moving, rc * np.sign(qd), 0.0)


def friction_force(P: PackedParameters, xd: np.ndarray, legs: LegKinematics) -> np.ndarray:
    """Joint friction mapped to the platform, ``F_fr,x = J_q,x^T tau_fr``, shape (N, 3).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    xd : numpy.ndarray
        Twists, shape (N, 3).
    legs : LegKinematics
        Leg kinematics at the poses.

    Returns
    -------
    numpy.ndarray
        ``F_fr,x`` (N, N, N m).
    """
    J_q_x = stack_joint_jacobian(legs.G)
    qd = np.einsum("nij,nj->ni", J_q_x, xd)
    return np.einsum("nij,ni->nj", J_q_x, joint_friction(P, qd))
