"""Compiled per-tick kernels of the stack: velocity filter, momentum observer, impedance law.

Each works in place on preallocated float64 buffers of shape (3,) or (3, 3), so a tick
allocates almost nothing and costs a few microseconds (see ``benchmarks/closed_loop.py``).
"""

from __future__ import annotations

import math

from prcontact.compiled import kernel
from prcontact.control.reactions import Mode
from prcontact.robot.buffers import offsets
from prcontact.robot.realtime import (
    AT_C_VEC,
    AT_C_X,
    AT_F_FR,
    AT_J_QA_X,
    AT_J_X_QA,
    AT_M_X,
    AT_X,
    AT_XD,
    update_buffer,
)

# At rest a quantised encoder repeats its value, and the filtered rate decays
# geometrically towards subnormal numbers, on which every product of the model costs
# about a hundred cycles (a tick 3x slower): rates below this are zero.
SUBNORMAL_GUARD = 1e-200

# rows of a trajectory's table (sample_segments): braking (at most 2), the 7 phases of a
# jerk-limited profile, the end state
SEGMENTS = 10


@kernel("void", "f8[:]", "f8[:]", "f8[:]", "f8", "f8")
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
        if abs(q_dot[i]) < SUBNORMAL_GUARD:
            q_dot[i] = 0.0
        q_prev[i] = q[i]


@kernel()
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


@kernel()
def impedance_force(M_x, c_x, F_fr, x, xd, x_d, xd_d, xdd_d, K, zeta, F_m, work):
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
    work : numpy.ndarray
        Workspace, (3, 3, 3).
    """
    M_half = work[0]
    symmetric_sqrt3(M_x, M_half, work[1:])
    for i in range(3):
        acc = c_x[i] + F_fr[i] + K[i] * (x_d[i] - x[i])
        for j in range(3):
            D_ij = zeta * (math.sqrt(K[i]) * M_half[i, j] + M_half[i, j] * math.sqrt(K[j]))
            acc += M_x[i, j] * xdd_d[j] + D_ij * (xd_d[j] - xd[j])
        F_m[i] = acc


@kernel("void", "f8[:, :]", "f8[:, :]", "f8[:, :, :]")
def symmetric_sqrt3(M, out, work):
    """The symmetric square root of a symmetric positive definite 3x3 matrix, ``out @ out
    = M``, from its eigen-decomposition by cyclic Jacobi rotations (Golub and Van Loan,
    *Matrix Computations*, sec. 8.5), in scalar code: no LAPACK, no allocation (``work``
    is (2, 3, 3)).
    """
    A, V = work[0], work[1]
    A[:] = M
    V[:] = 0.0
    for i in range(3):
        V[i, i] = 1.0
    for _sweep in range(50):
        off = A[0, 1] * A[0, 1] + A[0, 2] * A[0, 2] + A[1, 2] * A[1, 2]
        if off <= 1e-36 * (A[0, 0] * A[0, 0] + A[1, 1] * A[1, 1] + A[2, 2] * A[2, 2]):
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):  # A <- A J, then A <- J^T A, with J the (p, q) rotation
                    akp, akq = A[k, p], A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(3):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(3):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(3):
        for j in range(3):
            total = 0.0
            for k in range(3):
                total += V[i, k] * math.sqrt(A[k, k]) * V[j, k]
            out[i, j] = total


@kernel()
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


@kernel()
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


@kernel("void", "f8[:, :, :]", "f8", "f8[:]", "f8[:]", "f8[:]")
def sample_segments(segments, t, x, xd, xdd):
    """Pose, twist and acceleration of a piecewise constant-jerk motion at time ``t``.

    ``segments`` is (3, n, 5): per axis and segment its start time and the position,
    velocity, acceleration and jerk from there, the start times ascending (see
    :func:`prcontact.control.trajectory.jerk_segments`). ``t`` before the first segment
    counts from the first; on the last row (the end state) the state holds.
    """
    n = segments.shape[1]
    for axis in range(3):
        row = 0
        while row + 1 < n and segments[axis, row + 1, 0] <= t:
            row += 1
        s = segments[axis, row]
        h = max(t - s[0], 0.0) if row + 1 < n else 0.0
        a0, j = s[3], s[4]
        x[axis] = s[1] + h * (s[2] + h * (a0 / 2.0 + h * j / 6.0))
        xd[axis] = s[2] + h * (a0 + h * j / 2.0)
        xdd[axis] = a0 + h * j


@kernel("void", "f8[:, :, :]", "f8[:]", "f8[:, :]")
def sample_segments_at(segments, t, out):
    """:func:`sample_segments` at each time of ``t`` into the rows of ``out`` (n, 9):
    pose, twist and acceleration."""
    for k in range(len(t)):
        row = out[k]
        sample_segments(segments, t[k], row[0:3], row[3:6], row[6:9])


# The stack's state buffer (:class:`prcontact.control.stack.RobotStack`): the fields, and
# their offsets for the compiled tick.
STATE_FIELDS = (
    ("_qa_prev", (3,)),
    ("_qa_dot", (3,)),
    ("_integral", (3,)),
    ("_beta", (3,)),
    ("_x_d", (3,)),
    ("_xd_d", (3,)),
    ("_xdd_d", (3,)),
    ("_F_m", (3,)),
    ("_F_ext_hat", (3,)),
    ("_tau_a", (3,)),
    ("_t0", (1,)),  # start time of the trajectory (s)
    ("_segments", (3, SEGMENTS, 5)),  # the trajectory (jerk_segments)
    ("_work", (3, 3, 3)),  # the control law's
)
(_QA_PREV, _QA_DOT, _INTEGRAL, _BETA, _X_D, _XD_D, _XDD_D, _F_M, _F_HAT, _TAU, _T0) = offsets(
    STATE_FIELDS
)[:11]
_SEGMENTS, _WORK, STATE_SIZE = offsets(STATE_FIELDS)[11:]
# where a tick leaves x_d, F_ext_hat and the torque command, for the bench's recorder
STACK_X_D, STACK_F_HAT, STACK_TAU = _X_D, _F_HAT, _TAU
# The stack's settings buffer.
SETTINGS_FIELDS = (
    ("_K", (3,)),  # impedance stiffness
    ("_K_reaction", (3,)),  # stiffness during a reaction
    ("_k_o", (3,)),  # observer gains
    ("_eps", (3,)),  # detection thresholds
    ("_hard", (3,)),  # hard limits
    ("_zero_g_damping", (3,)),
    ("_scalars", (5,)),  # see _ALPHA ...
)
_K, _K_REACTION, _K_O, _EPS, _HARD, _ZERO_G_D, _SCALARS, SETTINGS_SIZE = offsets(SETTINGS_FIELDS)
# the scalars: filter coefficient, sample time, damping ratio, torque limit, friction
# compensation in zero-g (0 or 1)
_ALPHA, _DT, _ZETA, _TORQUE_LIMIT, _FRICTION_COMP = range(_SCALARS, _SCALARS + 5)
# the flags a tick writes: model status, contact, hard limit
FLAG_STATUS, FLAG_CONTACT, FLAG_HARD = range(3)
# numba's types of stack_tick's arguments; the buffers C-contiguous (the tick reshapes
# views of them), the measurements any layout
STACK_TICK_TYPES = (
    *("f8", "f8[:]", "f8[:]", "f8[:]"),  # t, qa, qp, tau_m
    *("f8[:, :]", "f8[:]", "f8[:]", "f8[::1]", "i8[:]"),  # the realtime model
    *("f8[::1]", "f8[::1]", "b1", "i8", "b1", "i8[:]"),  # the stack
)
_ZERO_G = int(Mode.ZERO_G)
_REACTING = (int(Mode.RETRACTION), int(Mode.STRUCTURE_OPENING))


@kernel("b1", *STACK_TICK_TYPES)
def stack_tick(
    t, qa, qp, tau_m, L, Pf, model_settings, model, info, s, c, first, mode, pending, flags
):
    """The stack's tick up to the control law, then the control law unless the tick
    changes the mode (the first tick, a pending command, a hard limit reached): then
    Python changes it and calls :func:`stack_control`.

    ``s`` is the state buffer (:data:`STATE_FIELDS`), ``c`` the settings
    (:data:`SETTINGS_FIELDS`), ``model`` the realtime model's buffer; ``flags`` gets the
    model status, contact and hard limit. Returns True if the torques were computed.
    """
    qa_prev, qa_dot = s[_QA_PREV:_QA_DOT], s[_QA_DOT:_INTEGRAL]
    if first:
        qa_prev[:] = qa
    differentiate_lowpass(qa, qa_prev, qa_dot, c[_ALPHA], c[_DT])
    status = update_buffer(L, Pf, model_settings, qa, qp, qa_dot, True, model, info)
    flags[FLAG_STATUS] = status
    if status != 0:
        return False
    F = s[_F_HAT:_TAU]
    observer_step(
        model[AT_M_X : AT_M_X + 9].reshape((3, 3)),
        model[AT_C_X : AT_C_X + 9].reshape((3, 3)),
        model[AT_F_FR : AT_F_FR + 3],
        model[AT_J_QA_X : AT_J_QA_X + 9].reshape((3, 3)),
        model[AT_XD : AT_XD + 3],
        tau_m,
        c[_K_O:_EPS],
        c[_DT],
        first,
        s[_INTEGRAL:_BETA],
        s[_BETA:_X_D],
        F,
    )
    hard = exceeds(F, c[_HARD:_ZERO_G_D])
    flags[FLAG_CONTACT] = exceeds(F, c[_EPS:_HARD])
    flags[FLAG_HARD] = hard
    if first or pending or (hard and mode != _ZERO_G):
        return False
    stack_control(t, model, s, c, mode)
    return True


@kernel("void", "f8", "f8[::1]", "f8[::1]", "f8[::1]", "i8")
def stack_control(t, model, s, c, mode):
    """The control law of a tick: zero-g, or impedance along the trajectory; then the
    saturated motor torques (see :func:`stack_tick` for the buffers)."""
    x, xd = model[AT_X : AT_X + 3], model[AT_XD : AT_XD + 3]
    F_fr = model[AT_F_FR : AT_F_FR + 3]
    F_m, x_d = s[_F_M:_F_HAT], s[_X_D:_XD_D]
    if mode == _ZERO_G:
        for i in range(3):
            F_m[i] = -(c[_ZERO_G_D + i] * xd[i])
            if c[_FRICTION_COMP] != 0.0:
                F_m[i] += F_fr[i]
        x_d[:] = x
    else:
        segments = s[_SEGMENTS:_WORK].reshape((3, SEGMENTS, 5))
        sample_segments(segments, t - s[_T0], x_d, s[_XD_D:_XDD_D], s[_XDD_D:_F_M])
        reacting = mode == _REACTING[0] or mode == _REACTING[1]
        impedance_force(
            model[AT_M_X : AT_M_X + 9].reshape((3, 3)),
            model[AT_C_VEC : AT_C_VEC + 3],
            F_fr,
            x,
            xd,
            x_d,
            s[_XD_D:_XDD_D],
            s[_XDD_D:_F_M],
            c[_K_REACTION:_K_O] if reacting else c[_K:_K_REACTION],
            c[_ZETA],
            F_m,
            s[_WORK:STATE_SIZE].reshape((3, 3, 3)),
        )
    saturated_torques(
        model[AT_J_X_QA : AT_J_X_QA + 9].reshape((3, 3)), F_m, c[_TORQUE_LIMIT], s[_TAU:_T0]
    )
