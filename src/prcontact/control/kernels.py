"""Compiled per-tick kernels of the stack: velocity filter, observers, impedance law.

Each works in place on preallocated float64 buffers of shape (3,) or (3, 3), so a tick
allocates almost nothing and costs a few microseconds (see ``benchmarks/closed_loop.py``).
"""

from __future__ import annotations

import math

import numpy as np

from prcontact.compiled import kernel
from prcontact.control.fusion_kernels import (
    EKF_ALPHA,
    EKF_SIZE,
    N_STATE,
    dynamics_wrench,
    ekf_step,
)
from prcontact.control.reactions import Mode
from prcontact.robot.buffers import offsets
from prcontact.robot.parameters import BPX, BPY, BX, BY, L1, L2, MODE, PSI
from prcontact.robot.realtime import (
    AT_C_VEC,
    AT_C_X,
    AT_F_FR,
    AT_J_QA_X,
    AT_J_X_QA,
    AT_M_X,
    AT_X,
    AT_XD,
    ModelStatus,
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


# the observers (their index in control.config.OBSERVERS)
OBSERVER_MOMENTUM, OBSERVER_KALMAN, OBSERVER_SLIDING_MODE, OBSERVER_IMU = range(4)


@kernel()
def observer_step(M_x, C_x, F_fr, J_qa_x, xd, tau_a, kind, gains, dt, first, p_hat, beta, F_hat):
    """One step of the external-wrench observer ``kind`` (:mod:`prcontact.control.observers`).

    Each predicts the momentum ``p_pred = p_hat + dt (J_qa,x^T tau_a - beta_prev +
    F_hat_prev)``, with ``beta = F_fr,x - C_x^T xd`` (``g_x = 0`` in the plane), and
    corrects from ``e = M_x xd - p_pred``. The momentum observer (seed eq. 4) is ``F_hat =
    K_o e`` with ``p_hat = p_pred``, the explicit-Euler step of ``F_hat = K_o (M_x xd -
    integral)``. On the first tick ``p_hat`` is set to the momentum, so the estimate
    starts at zero.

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
    kind : int
        :data:`OBSERVER_MOMENTUM`, :data:`OBSERVER_KALMAN` or :data:`OBSERVER_SLIDING_MODE`.
    gains : numpy.ndarray
        (4, 3), per kind (:func:`~prcontact.control.observers.observer_settings`).
    dt : float
        Sample time (s).
    first : bool
        True on the first tick.
    p_hat, beta, F_hat : numpy.ndarray
        Observer state, updated in place, (3,).
    """
    for i in range(3):
        p = M_x[i, 0] * xd[0] + M_x[i, 1] * xd[1] + M_x[i, 2] * xd[2]
        if first:
            p_hat[i] = p
            F_hat[i] = 0.0
            continue
        F_m = J_qa_x[0, i] * tau_a[0] + J_qa_x[1, i] * tau_a[1] + J_qa_x[2, i] * tau_a[2]
        p_hat[i] += dt * (F_m - beta[i] + F_hat[i])
        e = p - p_hat[i]
        if kind == OBSERVER_MOMENTUM:
            F_hat[i] = gains[0, i] * e
        elif kind == OBSERVER_KALMAN:
            p_hat[i] += gains[0, i] * e
            F_hat[i] += gains[1, i] * e
        else:
            sign = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
            p_hat[i] += dt * (gains[2, i] * math.sqrt(abs(e)) * sign + gains[0, i] * e)
            F_hat[i] += dt * (gains[3, i] * sign + gains[1, i] * e)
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
def detection_threshold(M_x, xdd_d, following, eps, rho, alpha, first, F_inertial, threshold):
    """This tick's detection threshold ``eps_i (1 + rho ||F_inertial / eps||)``.

    ``F_inertial`` is the inertial force ``M_x xdd_d`` the reference demands through a
    first-order low-pass: the free-motion error of the estimate grows with it (the
    model's mass errors), a contact does not.

    Parameters
    ----------
    M_x : numpy.ndarray
        Model mass matrix at this tick, (3, 3).
    xdd_d : numpy.ndarray
        The reference's acceleration, (3,).
    following : bool
        Whether the stack follows a reference (zero-g has none: no inertial force).
    eps : numpy.ndarray
        The base threshold, (3,).
    rho : float
        How much the threshold rises with ``||F_inertial / eps||``.
    alpha : float
        The low-pass coefficient.
    first : bool
        True on the first tick: the low-pass starts from zero.
    F_inertial, threshold : numpy.ndarray
        The low-passed inertial force and this tick's threshold, updated in place, (3,).
    """
    demand = 0.0
    for i in range(3):
        f = M_x[i, 0] * xdd_d[0] + M_x[i, 1] * xdd_d[1] + M_x[i, 2] * xdd_d[2]
        if not following:
            f = 0.0
        F_inertial[i] = 0.0 if first else F_inertial[i] + alpha * (f - F_inertial[i])
        demand += (F_inertial[i] / eps[i]) ** 2
    scale = 1.0 + rho * math.sqrt(demand)
    for i in range(3):
        threshold[i] = eps[i] * scale


@kernel()
def track_onset(F, threshold, level, first, x, x_onset):
    """Keep ``x_onset``, the pose of the last tick whose estimate was below ``level`` of the
    threshold on every axis: where the contact began, as far as the robot can tell. A
    retraction goes at least that far back (:func:`reaction_goal`): a body part that
    gave way under a slowly rising force (detected long after the first touch) springs
    back there.

    Parameters
    ----------
    F, threshold : numpy.ndarray
        ``F_ext_hat`` and this tick's detection threshold, (3,).
    level : float
        The share of the threshold.
    first : bool
        True on the first tick: the onset starts at the pose.
    x, x_onset : numpy.ndarray
        The pose, and the onset pose, updated in place, (3,).
    """
    quiet = True
    for i in range(3):
        if abs(F[i]) >= level * threshold[i]:
            quiet = False
    if quiet or first:
        x_onset[:] = x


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


# the seven phases of a rest-to-rest profile: the jerk's sign in each
_PHASE_JERK = (1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0)


@kernel("f8", "f8[:]", "f8[:]", "f8[:]", "f8[:]", "f8[:]", "f8[:, :, ::1]")
def rest_to_rest(x0, x_goal, v_max, a_max, j_max, segments):
    """The time-optimal jerk-limited straight line from ``x0`` at rest to ``x_goal`` at
    rest, as a table for :func:`sample_segments`.

    The path ``x0 + (x_goal - x0) s`` runs ``s`` from 0 to 1 on the classic seven-phase
    profile (jerk ``+J, 0, -J, 0, -J, 0, +J``), whose limits are the tightest of the axes'
    (each axis' limit over its distance), so that no axis exceeds its own. Where one axis
    is the tightest on all three limits this is Ruckig's phase-synchronised trajectory;
    it costs a microsecond instead of Ruckig's call and its table in Python.

    Parameters
    ----------
    x0, x_goal : numpy.ndarray
        Start and goal poses, (3,).
    v_max, a_max, j_max : numpy.ndarray
        The axes' limits, (3,), positive.
    segments : numpy.ndarray
        Out: (3, SEGMENTS, 5), as :func:`prcontact.control.trajectory.jerk_segments`.

    Returns
    -------
    float
        The duration (s); 0 where ``x0`` is the goal (the table holds it).
    """
    V = A = J = math.inf
    for i in range(3):
        d = abs(x_goal[i] - x0[i])
        if d > 0.0:
            V, A, J = min(V, v_max[i] / d), min(A, a_max[i] / d), min(J, j_max[i] / d)
    t = 0.0
    first_held = 0
    if math.isfinite(V):
        tj = A / J if V * J >= A * A else math.sqrt(V / J)
        ta = V / (J * tj) - tj
        travel = V * (2.0 * tj + ta)  # accelerating to V and braking from it
        tv = (1.0 - travel) / V
        if travel > 1.0:  # V is not reached: A, if 2 A^3 / J^2 <= 1, else neither
            tv = 0.0
            tj = A / J
            ta = (-3.0 * tj + math.sqrt(tj * tj + 4.0 / A)) / 2.0
            if ta < 0.0:
                tj, ta = (1.0 / (2.0 * J)) ** (1.0 / 3.0), 0.0
        durations = (tj, ta, tj, tv, tj, ta, tj)
        p = v = a = 0.0
        for k in range(7):
            h = durations[k]
            j = _PHASE_JERK[k] * J if h > 0.0 else 0.0
            for i in range(3):
                d = x_goal[i] - x0[i]
                segments[i, k, 0] = t
                segments[i, k, 1], segments[i, k, 2] = x0[i] + d * p, d * v
                segments[i, k, 3], segments[i, k, 4] = d * a, d * j
            p += h * (v + h * (a / 2.0 + h * j / 6.0))
            v += h * (a + h * j / 2.0)
            a += h * j
            t += h
        first_held = 7
    for k in range(first_held, segments.shape[1]):  # the end state, held
        for i in range(3):
            segments[i, k, 0] = t
            segments[i, k, 1] = x_goal[i]
            segments[i, k, 2] = segments[i, k, 3] = segments[i, k, 4] = 0.0
    return t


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
    ("_p_hat", (3,)),  # the observer's momentum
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
    ("_F_inertial", (3,)),  # the reference's inertial force M_x xdd_d, low-passed
    ("_threshold", (3,)),  # this tick's detection threshold
    ("_ekf_state", (N_STATE,)),  # the IMU fusion's filter (control.fusion_kernels)
    ("_ekf_covariance", (N_STATE, N_STATE)),
    ("_ekf_work", (3, N_STATE)),
    ("_x_onset", (3,)),  # the pose where the contact began (track_onset)
)
(_QA_PREV, _QA_DOT, _P_HAT, _BETA, _X_D, _XD_D, _XDD_D, _F_M, _F_HAT, _TAU, _T0) = offsets(
    STATE_FIELDS
)[:11]
_SEGMENTS, _WORK, _F_INERTIAL, _THRESHOLD = offsets(STATE_FIELDS)[11:15]
_EKF_STATE, _EKF_COVARIANCE, _EKF_WORK, _X_ONSET, STATE_SIZE = offsets(STATE_FIELDS)[15:]
# where a tick leaves x_d, F_ext_hat and the torque command, for the bench's recorder
STACK_X_D, STACK_F_HAT, STACK_TAU = _X_D, _F_HAT, _TAU
# The stack's settings buffer.
SETTINGS_FIELDS = (
    ("_K", (3,)),  # impedance stiffness
    ("_K_reaction", (3,)),  # stiffness during a reaction
    ("_observer", (4, 3)),  # observer gains (control.observers.observer_settings)
    ("_eps", (3,)),  # detection thresholds
    ("_hard", (3,)),  # hard limits
    ("_zero_g_damping", (3,)),
    ("_scalars", (9,)),  # see _ALPHA ...
    ("_ekf", (EKF_SIZE,)),  # the IMU fusion's settings (control.observers.imu_settings)
)
(_K, _K_REACTION, _OBSERVER, _EPS, _HARD, _ZERO_G_D, _SCALARS, _EKF, SETTINGS_SIZE) = offsets(
    SETTINGS_FIELDS
)
# the scalars: filter coefficient, sample time, damping ratio, torque limit, friction
# compensation in zero-g (0 or 1), the observer (OBSERVER_MOMENTUM ...), the threshold's
# rise with the reference's inertial force (rho) and its low-pass coefficient, the share of
# the threshold below which no contact has begun (track_onset)
(
    _ALPHA,
    _DT,
    _ZETA,
    _TORQUE_LIMIT,
    _FRICTION_COMP,
    _OBSERVER_KIND,
    _RHO,
    _ALPHA_INERTIAL,
    _ONSET_LEVEL,
) = range(_SCALARS, _SCALARS + 9)
# the flags a tick writes: model status, contact, hard limit
FLAG_STATUS, FLAG_CONTACT, FLAG_HARD = range(3)
# the status of a tick whose observer needs the IMU's sample and has none finite
STATUS_NO_IMU = int(ModelStatus.NO_IMU)
# numba's types of stack_tick's arguments; the buffers C-contiguous (the tick reshapes
# views of them), the measurements any layout
STACK_TICK_TYPES = (
    *("f8", "f8[:]", "f8[:]", "f8[:]", "f8[:]"),  # t, qa, qp, tau_m, imu
    *("f8[:, :]", "f8[:]", "f8[:]", "f8[::1]", "i8[:]"),  # the realtime model
    *("f8[::1]", "f8[::1]", "b1", "i8", "b1", "i8[:]"),  # the stack
)
_ZERO_G = int(Mode.ZERO_G)
_MOVE = int(Mode.MOVE)
_REACTING = (int(Mode.RETRACTION), int(Mode.STRUCTURE_OPENING))


@kernel("b1", *STACK_TICK_TYPES)
def stack_tick(
    t, qa, qp, tau_m, imu, L, Pf, model_settings, model, info, s, c, first, mode, pending, flags
):
    """The stack's tick up to the control law, then the control law unless the tick
    changes the mode (the first tick, a pending command, a hard limit reached): then
    Python changes it and calls :func:`stack_control`. The hard limit changes the mode
    of the task's motion only: a running reaction goes on.

    ``imu`` is the IMU's sample (NaN without one: only the ``imu`` observer reads it),
    ``s`` the state buffer (:data:`STATE_FIELDS`), ``c`` the settings
    (:data:`SETTINGS_FIELDS`), ``model`` the realtime model's buffer; ``flags`` gets the
    model status (:data:`STATUS_NO_IMU` where the observer needs a sample it lacks),
    contact and hard limit. Returns True if the torques were computed.
    """
    qa_prev, qa_dot = s[_QA_PREV:_QA_DOT], s[_QA_DOT:_P_HAT]
    if first:
        qa_prev[:] = qa
    differentiate_lowpass(qa, qa_prev, qa_dot, c[_ALPHA], c[_DT])
    status = update_buffer(L, Pf, model_settings, qa, qp, qa_dot, True, model, info)
    flags[FLAG_STATUS] = status
    if status != 0:
        return False
    F = s[_F_HAT:_TAU]
    kind = int(c[_OBSERVER_KIND])
    if kind == OBSERVER_IMU:
        ekf = s[_EKF_STATE:_EKF_COVARIANCE]
        found = ekf_step(
            model[AT_X : AT_X + 3],
            imu,
            c[_DT],
            first,
            c[_EKF:SETTINGS_SIZE],
            ekf,
            s[_EKF_COVARIANCE:_EKF_WORK].reshape((N_STATE, N_STATE)),
            s[_EKF_WORK:_X_ONSET].reshape((3, N_STATE)),
        )
        if not found:
            flags[FLAG_STATUS] = STATUS_NO_IMU
            return False
        dynamics_wrench(
            model[AT_M_X : AT_M_X + 9].reshape((3, 3)),
            model[AT_C_VEC : AT_C_VEC + 3],
            model[AT_F_FR : AT_F_FR + 3],
            model[AT_J_QA_X : AT_J_QA_X + 9].reshape((3, 3)),
            tau_m,
            ekf[6:9],
            c[_EKF + EKF_ALPHA],
            first,
            F,
        )
    else:
        observer_step(
            model[AT_M_X : AT_M_X + 9].reshape((3, 3)),
            model[AT_C_X : AT_C_X + 9].reshape((3, 3)),
            model[AT_F_FR : AT_F_FR + 3],
            model[AT_J_QA_X : AT_J_QA_X + 9].reshape((3, 3)),
            model[AT_XD : AT_XD + 3],
            tau_m,
            kind,
            c[_OBSERVER:_EPS].reshape((4, 3)),
            c[_DT],
            first,
            s[_P_HAT:_BETA],
            s[_BETA:_X_D],
            F,
        )
    threshold = s[_THRESHOLD:_EKF_STATE]
    detection_threshold(
        model[AT_M_X : AT_M_X + 9].reshape((3, 3)),
        s[_XDD_D:_F_M],
        mode != _ZERO_G,
        c[_EPS:_HARD],
        c[_RHO],
        c[_ALPHA_INERTIAL],
        first,
        s[_F_INERTIAL:_THRESHOLD],
        threshold,
    )
    track_onset(
        F, threshold, c[_ONSET_LEVEL], first, model[AT_X : AT_X + 3], s[_X_ONSET:STATE_SIZE]
    )
    hard = exceeds(F, c[_HARD:_ZERO_G_D])
    flags[FLAG_CONTACT] = exceeds(F, threshold)
    flags[FLAG_HARD] = hard
    if first or pending or (hard and mode == _MOVE):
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
            c[_K_REACTION:_OBSERVER] if reacting else c[_K:_K_REACTION],
            c[_ZETA],
            F_m,
            s[_WORK:_F_INERTIAL].reshape((3, 3, 3)),
        )
    saturated_torques(
        model[AT_J_X_QA : AT_J_X_QA + 9].reshape((3, 3)), F_m, c[_TORQUE_LIMIT], s[_TAU:_T0]
    )


# --- the reactions' goals for one pose (control.reactions' batched functions, compiled) ---

# the settings of reaction_goal, in this order (control.reactions.goal_settings packs them)
GOAL_FIELDS = (
    "retraction_distance",
    "retraction_direction",  # 0 path, 1 force, 2 joint_torque
    "retraction_onset_margin",  # m beyond the onset pose; NaN: d_retr alone
    "opening_passive_angle",
    "opening_active_angle",
    "opening_keep_position",  # 0 keeps the orientation, 1 the position
    "cos_passive_low",  # cosines of the passive angles' limits
    "cos_passive_high",
    "workspace_radius",
    "orientation_limit",  # rad
    "min_platform_measure",
    "min_leg_measure",
    "reach_checks",
    "path_min_speed",
    "coupling_radius",  # mean |b_i|: a rotation's length on the path; the measure's L_ref
)
_G = {name: k for k, name in enumerate(GOAL_FIELDS)}
GOAL_SIZE = len(GOAL_FIELDS)
_D_RETR, _DIRECTION, _ONSET_MARGIN, _DQP, _DQA, _KEEP_POSITION = (_G[k] for k in GOAL_FIELDS[:6])
_COS_LO, _COS_HI, _RADIUS, _ORIENTATION, _MIN_PLATFORM, _MIN_LEG = (
    _G[k] for k in GOAL_FIELDS[6:12]
)
_CHECKS, _MIN_SPEED, _R_REF = (_G[k] for k in GOAL_FIELDS[12:])
GOAL_RETRACTION, GOAL_OPENING = 1, 2  # the actions (control.reactions.Action)


@kernel()
def _pose_feasible(legs, x, y, phi, g):
    """:func:`~prcontact.control.reactions.feasible` for one pose ``(x, y, phi)``."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(phi)):
        return False
    if math.hypot(x, y) > g[_RADIUS] or abs(phi) > g[_ORIENTATION]:
        return False
    c, s = math.cos(phi), math.sin(phi)
    a = np.empty((3, 3))
    sines = 1.0
    for i in range(3):
        l1, l2 = legs[i, L1], legs[i, L2]
        # the passive angle's limits from the coupling point (kinematics.coupling_points)
        dx = (x + c * legs[i, BPX]) - s * legs[i, BPY] - legs[i, BX]
        dy = (y + s * legs[i, BPX]) + c * legs[i, BPY] - legs[i, BY]
        cos_qp = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        if not (cos_qp <= g[_COS_LO] and cos_qp >= g[_COS_HI]):
            return False
        # the measures from the leg's inverse kinematics (kinematics.leg_kinematics)
        rbx = c * legs[i, BPX] - s * legs[i, BPY]
        rby = s * legs[i, BPX] + c * legs[i, BPY]
        dx, dy = x + rbx - legs[i, BX], y + rby - legs[i, BY]
        cos_qp = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        sin_qp = math.sin(legs[i, MODE] * math.acos(cos_qp))
        k1, k2 = l1 + l2 * cos_qp, l2 * sin_qp
        rho2 = dx * dx + dy * dy
        c1, s1 = (dx * k1 + dy * k2) / rho2, (dy * k1 - dx * k2) / rho2
        c2, s2 = c1 * cos_qp - s1 * sin_qp, s1 * cos_qp + c1 * sin_qp
        a[i, 0], a[i, 1], a[i, 2] = c2, s2, (s2 * rbx - c2 * rby) / g[_R_REF]
        sines *= sin_qp
    det = (
        a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
        - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
        + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
    )
    return abs(det) >= g[_MIN_PLATFORM] and abs(sines) >= g[_MIN_LEG]


@kernel()
def _opening_pose(legs, x, chain, qa, qp, keep_position, out):
    """The pose once chain ``chain``'s joints are at ``qa``, ``qp`` (as
    ``control.reactions._chain_joint_pose``)."""
    t1 = legs[chain, PSI] + qa
    t2 = t1 + qp
    cx = legs[chain, BX] + legs[chain, L1] * math.cos(t1) + legs[chain, L2] * math.cos(t2)
    cy = legs[chain, BY] + legs[chain, L1] * math.sin(t1) + legs[chain, L2] * math.sin(t2)
    bx, by = legs[chain, BPX], legs[chain, BPY]
    phi = x[2]
    if keep_position:
        # the platform turns about C_i so that P stays as close as it can to where it was
        rbx = math.cos(x[2]) * bx - math.sin(x[2]) * by
        rby = math.sin(x[2]) * bx + math.cos(x[2]) * by
        turn = math.atan2(cy - x[1], cx - x[0]) - math.atan2(rby, rbx)
        phi = x[2] + (turn + math.pi) % (2.0 * math.pi) - math.pi
    c, s = math.cos(phi), math.sin(phi)
    out[0], out[1], out[2] = cx - (c * bx - s * by), cy - (s * bx + c * by), phi


@kernel(
    "f8", "f8[:, :]", "f8[:]", "f8[:]", "f8[:, :]", "f8[:]", "f8[:]", "i8", "i8", "f8[:]", "f8[:]"
)
def reaction_goal(legs, x, F, J, xd_d, x_onset, action, chain, g, goal):
    """The goal of a retraction or of the ``chain_joints`` opening of ``chain`` at pose
    ``x``: :func:`~prcontact.control.reactions.reaction_target` for one pose, to the last
    bit, in the tick that decides it.

    Parameters
    ----------
    legs : numpy.ndarray
        The packed legs of the robot's model, ``(3, N_LEG_COLUMNS)``.
    x, F : numpy.ndarray
        The estimated pose and ``F_ext_hat``.
    J : numpy.ndarray
        ``J_x,qa`` at ``x``.
    xd_d : numpy.ndarray
        The commanded platform velocity of the path back; NaN where there is no path.
    x_onset : numpy.ndarray
        The pose where the contact began (:func:`track_onset`): a retraction goes at
        least ``retraction_onset_margin`` beyond its distance.
    action, chain : int
        ``GOAL_RETRACTION`` or ``GOAL_OPENING``, and the chain (0-based) to open.
    g : numpy.ndarray
        :data:`GOAL_FIELDS`.
    goal : numpy.ndarray
        Out: the goal pose; NaN where the retraction has no direction.

    Returns
    -------
    float
        The share of the configured motion commanded (0: none of it is in reach).
    """
    step = np.zeros(3)
    start = np.zeros(2)  # the opening's joint angles at x
    dq = np.zeros(2)
    if action == GOAL_RETRACTION:
        d = g[_D_RETR]
        if math.isfinite(g[_ONSET_MARGIN]):
            r = g[_R_REF]
            dx, dy, dphi = x[0] - x_onset[0], x[1] - x_onset[1], r * (x[2] - x_onset[2])
            d = max(d, math.sqrt(dx * dx + dy * dy + dphi * dphi) + g[_ONSET_MARGIN])
        px, py = F[0], F[1]
        if g[_DIRECTION] == 2.0:  # the platform motion of J_x,qa J_x,qa^T F_ext_hat
            tau = np.zeros(3)
            for i in range(3):
                for j in range(3):
                    tau[i] += J[j, i] * F[j]
            px = J[0, 0] * tau[0] + J[0, 1] * tau[1] + J[0, 2] * tau[2]
            py = J[1, 0] * tau[0] + J[1, 1] * tau[1] + J[1, 2] * tau[2]
        norm = math.sqrt(px * px + py * py)
        found = norm > 1e-9
        if found:
            step[0], step[1] = d * (px / norm), d * (py / norm)
        if g[_DIRECTION] == 0.0 and math.isfinite(xd_d[0]):
            r = g[_R_REF]
            speed = math.sqrt(xd_d[0] ** 2 + xd_d[1] ** 2 + (r * xd_d[2]) ** 2)
            if speed >= g[_MIN_SPEED]:
                for i in range(3):
                    step[i] = (-d * xd_d[i]) / speed
                found = True
        if not found:
            goal[:] = np.nan
            return 0.0
    else:
        # inverse kinematics of the chain at x, as prcontact.robot.kinematics
        c, s = math.cos(x[2]), math.sin(x[2])
        rbx = c * legs[chain, BPX] - s * legs[chain, BPY]
        rby = s * legs[chain, BPX] + c * legs[chain, BPY]
        dx, dy = x[0] + rbx - legs[chain, BX], x[1] + rby - legs[chain, BY]
        l1, l2 = legs[chain, L1], legs[chain, L2]
        cos_qp = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        qp = legs[chain, MODE] * math.acos(min(1.0, max(-1.0, cos_qp)))
        sin_qp = math.sin(qp)
        k1, k2 = l1 + l2 * cos_qp, l2 * sin_qp
        rho2 = dx * dx + dy * dy
        theta1 = math.atan2((dy * k1 - dx * k2) / rho2, (dx * k1 + dy * k2) / rho2)
        start[0] = (theta1 - legs[chain, PSI] + math.pi) % (2.0 * math.pi) - math.pi
        start[1] = qp
        if g[_DQA] > 0.0:
            tau_i = J[0, chain] * F[0] + J[1, chain] * F[1] + J[2, chain] * F[2]
            dq[0] = g[_DQA] * (1.0 if tau_i > 0.0 else (-1.0 if tau_i < 0.0 else 0.0))
        dq[1] = -g[_DQP]
    checks = int(g[_CHECKS])
    pose = np.empty(3)
    fraction = 0.0
    goal[:] = x  # where no part of the motion is feasible
    for k in range(checks):  # (0, 1] ascending, as numpy.linspace makes them
        f = (checks - 1 - k) * (-1.0 / checks) + 1.0
        if action == GOAL_RETRACTION:
            for i in range(3):
                pose[i] = x[i] + f * step[i]
        else:
            _opening_pose(
                legs,
                x,
                chain,
                start[0] + f * dq[0],
                start[1] + f * dq[1],
                g[_KEEP_POSITION] != 0.0,
                pose,
            )
        if not _pose_feasible(legs, pose[0], pose[1], pose[2], g):
            break  # the path is feasible up to its first infeasible check
        fraction = f
        goal[:] = pose  # the goal: the last feasible check
    return fraction
