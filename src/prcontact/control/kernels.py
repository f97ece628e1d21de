"""Compiled per-tick kernels of the stack: velocity filter, momentum observer, impedance law.

Each works in place on preallocated float64 buffers of shape (3,) or (3, 3), so a tick
allocates almost nothing and costs a few microseconds (see ``benchmarks/closed_loop.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def differentiate_lowpass(q, q_prev, q_dot, alpha, dt):
    """Backward difference of ``q`` through a first-order low-pass, in place.

    ``q_dot <- q_dot + alpha ((q - q_prev) / dt - q_dot)`` and ``q_prev <- q``; with
    ``alpha = 1 - exp(-2 pi f_c dt)`` this is the exact discretisation of a first-order
    low-pass of cut-off ``f_c`` (``alpha = 1`` for the raw difference).

    Parameters
    ----------
    q : numpy.ndarray
        New joint angles (rad), (3,).
    q_prev : numpy.ndarray
        Previous joint angles (updated), (3,).
    q_dot : numpy.ndarray
        Filtered rates (updated), (3,).
    alpha : float
        Filter coefficient in (0, 1].
    dt : float
        Sample time (s).
    """
    for i in range(3):
        raw = (q[i] - q_prev[i]) / dt
        q_dot[i] += alpha * (raw - q_dot[i])
        q_prev[i] = q[i]


@njit(cache=True)
def observer_step(M_x, C_x, F_fr, J_qa_x, xd, tau_a, k_o, dt, first, integral, beta, F_hat):
    """One explicit-Euler step of the generalized-momentum observer (seed eq. 4).

    ``F_hat = K_o (M_x xd - integral)``, with
    ``integral <- integral + dt (J_qa,x^T tau_a - beta_prev + F_hat_prev)`` and
    ``beta = F_fr,x - C_x^T xd`` (``g_x = 0`` in the plane). On the first tick the
    integral is set to the momentum, so the estimate starts at zero.

    Parameters
    ----------
    M_x, C_x : numpy.ndarray
        Model mass and Coriolis matrices at this tick, (3, 3).
    F_fr : numpy.ndarray
        Model friction ``F_fr,x`` at this tick, (3,).
    J_qa_x : numpy.ndarray
        ``J_qa,x`` at this tick, (3, 3), maps the measured torques to the platform.
    xd : numpy.ndarray
        Estimated twist, (3,).
    tau_a : numpy.ndarray
        Motor torques measured over the last sample, (3,).
    k_o : numpy.ndarray
        Observer gains (1/s), (3,).
    dt : float
        Sample time (s).
    first : bool
        True on the first tick.
    integral, beta, F_hat : numpy.ndarray
        Observer state, updated in place, (3,).
    """
    for i in range(3):
        p = M_x[i, 0] * xd[0] + M_x[i, 1] * xd[1] + M_x[i, 2] * xd[2]
        if first:
            integral[i] = p
        else:
            F_m = J_qa_x[0, i] * tau_a[0] + J_qa_x[1, i] * tau_a[1] + J_qa_x[2, i] * tau_a[2]
            integral[i] += dt * (F_m - beta[i] + F_hat[i])
        F_hat[i] = k_o[i] * (p - integral[i])
    for i in range(3):
        beta[i] = F_fr[i] - (C_x[0, i] * xd[0] + C_x[1, i] * xd[1] + C_x[2, i] * xd[2])


@njit(cache=True)
def impedance_force(M_x, c_x, F_fr, x, xd, x_d, xd_d, xdd_d, K, zeta, F_m):
    """Cartesian impedance law with model feed-forward and factorization damping.

    ``F_m = M_x xdd_d + K_d (x_d - x) + D_d (xd_d - xd) + c_x + F_fr,x`` with
    ``D_d = K^1/2 D_xi M^1/2 + M^1/2 D_xi K^1/2`` (Albu-Schaeffer et al. 2003), ``D_xi =
    zeta I`` and ``M^1/2`` the symmetric square root of ``M_x``.

    Parameters
    ----------
    M_x : numpy.ndarray
        Model mass matrix, (3, 3).
    c_x, F_fr : numpy.ndarray
        Model velocity terms and friction, (3,).
    x, xd : numpy.ndarray
        Estimated pose and twist, (3,).
    x_d, xd_d, xdd_d : numpy.ndarray
        Desired pose, twist, acceleration, (3,).
    K : numpy.ndarray
        Stiffness diagonal, (3,).
    zeta : float
        Damping ratio ``D_xi``.
    F_m : numpy.ndarray
        Output: the commanded platform wrench, (3,).
    """
    w, V = np.linalg.eigh(M_x)
    sqrt_K = np.sqrt(K)
    for i in range(3):
        acc = c_x[i] + F_fr[i] + K[i] * (x_d[i] - x[i])
        for j in range(3):
            M_half = 0.0
            for k in range(3):
                M_half += V[i, k] * math.sqrt(w[k]) * V[j, k]
            D_ij = zeta * (sqrt_K[i] * M_half + M_half * sqrt_K[j])
            acc += M_x[i, j] * xdd_d[j] + D_ij * (xd_d[j] - xd[j])
        F_m[i] = acc


@njit(cache=True)
def saturated_torques(J_x_qa, F_m, limit, tau_a):
    """Motor torques ``tau_a = J_x,qa^T F_m``, each clipped to ``[-limit, limit]``.

    Parameters
    ----------
    J_x_qa : numpy.ndarray
        ``J_x,qa`` (3, 3).
    F_m : numpy.ndarray
        Platform wrench (3,).
    limit : float
        Torque limit (N m).
    tau_a : numpy.ndarray
        Output (3,).
    """
    for j in range(3):
        t = J_x_qa[0, j] * F_m[0] + J_x_qa[1, j] * F_m[1] + J_x_qa[2, j] * F_m[2]
        tau_a[j] = min(max(t, -limit), limit)


@njit(cache=True)
def exceeds(F, limit):
    """Whether some ``|F_i| > limit_i``.

    Parameters
    ----------
    F, limit : numpy.ndarray
        Values and limits, (3,).

    Returns
    -------
    bool
        True if any component exceeds its limit.
    """
    return abs(F[0]) > limit[0] or abs(F[1]) > limit[1] or abs(F[2]) > limit[2]
