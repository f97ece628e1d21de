"""The lean single-pose path of the robot model, for the 1 kHz loop.

The same equations as :mod:`prcontact.robot.kinematics` and
:mod:`prcontact.robot.dynamics`, written as scalar loops and compiled with numba, with
every output in a buffer allocated once. numpy on 3x3 matrices costs about 1 us per call
on the target machine, so a tick built from numpy calls would take 100+ us; the compiled
kernels take a few.

Kernels never raise: they return a :class:`ModelStatus`, so a control loop can fall back
safely instead of stopping. :meth:`RealtimeModel.raise_for_status` turns a status into
the exception the batched path raises, for use outside the loop.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from prcontact.compiled import kernel
from prcontact.errors import ForwardKinematicsError, SingularPoseError, UnreachablePoseError
from prcontact.robot.buffers import as_vector, bind, check_output, copy_with_views, offsets
from prcontact.robot.parameters import (
    BPX,
    BPY,
    BX,
    BY,
    DEADBAND,
    I1,
    I2,
    IP,
    L1,
    L2,
    M1,
    M2,
    MODE,
    MP,
    PSI,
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
    RobotParameters,
    pack,
)


class ModelStatus(IntEnum):
    """Outcome of a realtime model evaluation (0 is success)."""

    OK = 0
    NON_FINITE_INPUT = 1
    UNREACHABLE = 2
    LEG_SINGULAR = 3
    PLATFORM_SINGULAR = 4
    FK_NOT_CONVERGED = 5
    FK_WORKING_MODE = 6
    NO_IMU = 7  # the stack's observer needs the IMU's sample, and it is missing or NaN


# Columns of the per-leg workspace filled by the inverse kinematics.
_TH1, _TH2, _QA, _QP, _QC, _RBX, _RBY, _COSQP, _SINQP = range(9)
_N_WS = 9

# Every float array of a RealtimeModel lies in one buffer, so that a compiled tick takes
# the whole model in one argument (:func:`update_buffer`); the attributes so named are
# views of it.
BUFFER_FIELDS = (
    ("x", (3,)),
    ("xd", (3,)),
    ("_ws", (3, _N_WS)),
    ("G", (3, 2, 3)),
    ("G_dot", (3, 2, 3)),
    ("qd", (3, 2)),
    ("J_qa_x", (3, 3)),
    ("J_x_qa", (3, 3)),
    ("M_x", (3, 3)),
    ("C_x", (3, 3)),
    ("c_x", (3,)),
    ("F_fr_x", (3,)),
    ("measure", (2,)),
    ("_residual", (1,)),
    ("_scratch", (4, 3)),
    ("_A", (3, 3)),
)
_OFFSETS = offsets(BUFFER_FIELDS)
# the start of each field in the buffer, in the order of BUFFER_FIELDS
(AT_X, AT_XD, AT_WS, AT_G, AT_G_DOT, AT_QD, AT_J_QA_X, AT_J_X_QA, AT_M_X, AT_C_X) = _OFFSETS[:10]
(AT_C_VEC, AT_F_FR, AT_MEASURE, AT_RESIDUAL, AT_SCRATCH, AT_A, BUFFER_SIZE) = _OFFSETS[10:]
# numba's types of the model's buffers ws, G, G_dot, qd, J_qa_x, J_x_qa, M_x, C_x, c_x,
# F_fr, measure, in the kernels' order of arguments
_TERM_TYPES = ("f8[:, :]", *("f8[:, :, :]",) * 2, *("f8[:, :]",) * 5, *("f8[:]",) * 3)
# the model's settings, one float array: reference length, singularity tolerance, most
# Newton iterations, loop-closure tolerance
_L_REF, _SING_TOL, _MAX_IT, _FK_TOL = range(4)

_OK = 0
_NON_FINITE = 1
_UNREACHABLE = 2
_LEG_SINGULAR = 3
_PLATFORM_SINGULAR = 4
_FK_NOT_CONVERGED = 5
_FK_WORKING_MODE = 6


@kernel()
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@kernel("i8", "f8[:, :]", "f8[:]", "f8", "f8[:, :]", "i8[:]")
def _ik(L, x, sing_tol, ws, info):
    """Leg angles of pose x into ws; info[1] = failing leg. Returns a status."""
    if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
        return _NON_FINITE
    c = math.cos(x[2])
    s = math.sin(x[2])
    for i in range(3):
        rbx = c * L[i, BPX] - s * L[i, BPY]
        rby = s * L[i, BPX] + c * L[i, BPY]
        dx = x[0] + rbx - L[i, BX]
        dy = x[1] + rby - L[i, BY]
        l1 = L[i, L1]
        l2 = L[i, L2]
        cq = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        if not abs(cq) <= 1.0:
            info[1] = i
            return _UNREACHABLE
        qp = L[i, MODE] * math.acos(cq)
        sq = math.sin(qp)
        if abs(sq) < sing_tol:
            info[1] = i
            return _LEG_SINGULAR
        th1 = math.atan2(dy, dx) - math.atan2(l2 * sq, l1 + l2 * cq)
        th2 = th1 + qp
        ws[i, _TH1] = th1
        ws[i, _TH2] = th2
        ws[i, _QA] = _wrap(th1 - L[i, PSI])
        ws[i, _QP] = qp
        ws[i, _QC] = _wrap(x[2] - th2)
        ws[i, _RBX] = rbx
        ws[i, _RBY] = rby
        ws[i, _COSQP] = cq
        ws[i, _SINQP] = sq
    return _OK


@kernel()
def _solve3(A, b, out):
    """Solve the 3x3 system A out = b by Cramer's rule; returns det(A)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return det
    inv = 1.0 / det
    i00 = c00 * inv
    i01 = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * inv
    i02 = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * inv
    i10 = c01 * inv
    i11 = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * inv
    i12 = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * inv
    i20 = c02 * inv
    i21 = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * inv
    i22 = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * inv
    b0, b1, b2 = b[0], b[1], b[2]
    out[0] = i00 * b0 + i01 * b1 + i02 * b2
    out[1] = i10 * b0 + i11 * b1 + i12 * b2
    out[2] = i20 * b0 + i21 * b1 + i22 * b2
    return det


@kernel()
def _invert3(A, out):
    """Inverse of a 3x3 matrix into out; returns det(A) (out untouched if 0)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return det
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * inv
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * inv
    out[1, 0] = c01 * inv
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * inv
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * inv
    out[2, 0] = c02 * inv
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * inv
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * inv
    return det


@kernel("void", "f8[:, :]", "f8[:]", "f8[:]", "f8[:]", "f8[:, :]")
def _start_from_encoders(L, qa, qp, x, scratch):
    """Pose from active and passive angles: rigid fit of b_i to the chains' C_i (Kabsch).
    ``scratch`` (4, 3) is workspace."""
    cx = scratch[0]
    cy = scratch[1]
    for i in range(3):
        t1 = L[i, PSI] + qa[i]
        t2 = t1 + qp[i]
        cx[i] = L[i, BX] + L[i, L1] * math.cos(t1) + L[i, L2] * math.cos(t2)
        cy[i] = L[i, BY] + L[i, L1] * math.sin(t1) + L[i, L2] * math.sin(t2)
    cmx = (cx[0] + cx[1] + cx[2]) / 3.0
    cmy = (cy[0] + cy[1] + cy[2]) / 3.0
    bmx = (L[0, BPX] + L[1, BPX] + L[2, BPX]) / 3.0
    bmy = (L[0, BPY] + L[1, BPY] + L[2, BPY]) / 3.0
    cross = 0.0
    dot = 0.0
    for i in range(3):
        bx = L[i, BPX] - bmx
        by = L[i, BPY] - bmy
        ux = cx[i] - cmx
        uy = cy[i] - cmy
        cross += bx * uy - by * ux
        dot += bx * ux + by * uy
    phi = math.atan2(cross, dot)
    c = math.cos(phi)
    s = math.sin(phi)
    x[0] = cmx - (c * bmx - s * bmy)
    x[1] = cmy - (s * bmx + c * bmy)
    x[2] = phi


@kernel("i8", "f8[:, :]", "f8[:]", "f8[:]", "i8", "f8", "i8[:]", "f8[:]", "f8[:, :]", "f8[:, :]")
def _fk(L, qa, x, max_iterations, tolerance, info, residual, scratch, A):
    """Newton-Raphson on delta_red from the start pose in x (in place); info[2] = iterations.
    ``scratch`` (4, 3) and ``A`` (3, 3) are workspace."""
    ex = scratch[0]
    ey = scratch[1]
    for i in range(3):
        t1 = L[i, PSI] + qa[i]
        ex[i] = L[i, BX] + L[i, L1] * math.cos(t1)
        ey[i] = L[i, BY] + L[i, L1] * math.sin(t1)
    delta = scratch[2]
    step = scratch[3]
    info[2] = 0
    for k in range(max_iterations + 1):
        c = math.cos(x[2])
        s = math.sin(x[2])
        worst = 0.0
        for i in range(3):
            rbx = c * L[i, BPX] - s * L[i, BPY]
            rby = s * L[i, BPX] + c * L[i, BPY]
            rx = x[0] + rbx - ex[i]
            ry = x[1] + rby - ey[i]
            err = abs(math.sqrt(rx * rx + ry * ry) - L[i, L2])
            if not err <= worst:  # also propagates NaN
                worst = err
            delta[i] = rx * rx + ry * ry - L[i, L2] * L[i, L2]
            A[i, 0] = 2.0 * rx
            A[i, 1] = 2.0 * ry
            A[i, 2] = 2.0 * (ry * rbx - rx * rby)
        residual[0] = worst
        if worst <= tolerance:
            break
        if k == max_iterations:
            return _FK_NOT_CONVERGED
        if _solve3(A, delta, step) == 0.0:
            return _FK_NOT_CONVERGED
        x[0] -= step[0]
        x[1] -= step[1]
        x[2] -= step[2]
        info[2] = k + 1
    c = math.cos(x[2])
    s = math.sin(x[2])
    for i in range(3):
        rx = x[0] + c * L[i, BPX] - s * L[i, BPY] - ex[i]
        ry = x[1] + s * L[i, BPX] + c * L[i, BPY] - ey[i]
        t1 = L[i, PSI] + qa[i]
        if (math.cos(t1) * ry - math.sin(t1) * rx) * L[i, MODE] <= 0.0:
            info[1] = i
            return _FK_WORKING_MODE
    return _OK


@kernel()
def _jacobians(L, ws, G):
    """Leg Jacobians G_i = J_leg,i^-1 K_i, (3, 2, 3)."""
    for i in range(3):
        l1 = L[i, L1]
        l2 = L[i, L2]
        a1x = -l1 * math.sin(ws[i, _TH1])
        a1y = l1 * math.cos(ws[i, _TH1])
        a2x = -l2 * math.sin(ws[i, _TH2])
        a2y = l2 * math.cos(ws[i, _TH2])
        inv_det = 1.0 / (l1 * l2 * ws[i, _SINQP])
        j00 = a2y * inv_det
        j01 = -a2x * inv_det
        j10 = -(a1y + a2y) * inv_det
        j11 = (a1x + a2x) * inv_det
        G[i, 0, 0] = j00
        G[i, 0, 1] = j01
        G[i, 0, 2] = -j00 * ws[i, _RBY] + j01 * ws[i, _RBX]
        G[i, 1, 0] = j10
        G[i, 1, 1] = j11
        G[i, 1, 2] = -j10 * ws[i, _RBY] + j11 * ws[i, _RBX]


@kernel()
def _rates(L, ws, G, xd, G_dot, qd):
    """Leg rates qd = G xd (3, 2) and G_dot = J_leg^-1 (K_dot - J_leg_dot G), (3, 2, 3)."""
    w = xd[2]
    for i in range(3):
        l1 = L[i, L1]
        l2 = L[i, L2]
        s1 = math.sin(ws[i, _TH1])
        c1 = math.cos(ws[i, _TH1])
        s2 = math.sin(ws[i, _TH2])
        c2 = math.cos(ws[i, _TH2])
        inv_det = 1.0 / (l1 * l2 * ws[i, _SINQP])
        j00 = l2 * c2 * inv_det
        j01 = l2 * s2 * inv_det
        j10 = -(l1 * c1 + l2 * c2) * inv_det
        j11 = -(l1 * s1 + l2 * s2) * inv_det
        qad = G[i, 0, 0] * xd[0] + G[i, 0, 1] * xd[1] + G[i, 0, 2] * w
        qpd = G[i, 1, 0] * xd[0] + G[i, 1, 1] * xd[1] + G[i, 1, 2] * w
        qd[i, 0] = qad
        qd[i, 1] = qpd
        th2d = qad + qpd
        b1x = -l1 * c1 * qad
        b1y = -l1 * s1 * qad
        b2x = -l2 * c2 * th2d
        b2y = -l2 * s2 * th2d
        for j in range(3):
            t0 = -((b1x + b2x) * G[i, 0, j] + b2x * G[i, 1, j])
            t1 = -((b1y + b2y) * G[i, 0, j] + b2y * G[i, 1, j])
            if j == 2:
                t0 -= w * ws[i, _RBX]
                t1 -= w * ws[i, _RBY]
            G_dot[i, 0, j] = j00 * t0 + j01 * t1
            G_dot[i, 1, j] = j10 * t0 + j11 * t1


@kernel()
def _dynamics(L, Pf, ws, x, xd, G, G_dot, qd, M_x, C_x, c_x, F_fr):
    """M_x, C_x, c_x = C_x xd and F_fr,x by the subsystem method."""
    m = Pf[MP]
    c = math.cos(x[2])
    s = math.sin(x[2])
    rcx = c * Pf[SPX] - s * Pf[SPY]
    rcy = s * Pf[SPX] + c * Pf[SPY]
    w = xd[2]
    for j in range(3):
        for k in range(3):
            M_x[j, k] = 0.0
            C_x[j, k] = 0.0
        F_fr[j] = 0.0
    M_x[0, 0] = m
    M_x[1, 1] = m
    M_x[0, 2] = -m * rcy
    M_x[2, 0] = -m * rcy
    M_x[1, 2] = m * rcx
    M_x[2, 1] = m * rcx
    M_x[2, 2] = Pf[IP] + m * (Pf[SPX] * Pf[SPX] + Pf[SPY] * Pf[SPY])
    C_x[0, 2] = -m * w * rcx
    C_x[1, 2] = -m * w * rcy
    dead = Pf[DEADBAND]
    for i in range(3):
        m2l1 = L[i, M2] * L[i, L1]
        cq = ws[i, _COSQP]
        sq = ws[i, _SINQP]
        a = m2l1 * (L[i, S2X] * cq - L[i, S2Y] * sq)
        ap = -m2l1 * (L[i, S2X] * sq + L[i, S2Y] * cq)
        K1 = L[i, I1] + L[i, M1] * (L[i, S1X] ** 2 + L[i, S1Y] ** 2) + L[i, M2] * L[i, L1] ** 2
        K2 = L[i, I2] + L[i, M2] * (L[i, S2X] ** 2 + L[i, S2Y] ** 2)
        m11 = K1 + K2 + 2.0 * a
        m12 = K2 + a
        m22 = K2
        qad = qd[i, 0]
        qpd = qd[i, 1]
        c11 = ap * qpd
        c12 = ap * (qad + qpd)
        c21 = -ap * qad
        for k in range(3):
            mg0 = m11 * G[i, 0, k] + m12 * G[i, 1, k]
            mg1 = m12 * G[i, 0, k] + m22 * G[i, 1, k]
            in0 = m11 * G_dot[i, 0, k] + m12 * G_dot[i, 1, k] + c11 * G[i, 0, k] + c12 * G[i, 1, k]
            in1 = m12 * G_dot[i, 0, k] + m22 * G_dot[i, 1, k] + c21 * G[i, 0, k]
            for j in range(3):
                M_x[j, k] += G[i, 0, j] * mg0 + G[i, 1, j] * mg1
                C_x[j, k] += G[i, 0, j] * in0 + G[i, 1, j] * in1
        qcd = w - qad - qpd
        tau_a = L[i, RV_A] * qad
        if abs(qad) >= dead:
            tau_a += math.copysign(L[i, RC_A], qad)
        tau_p = L[i, RV_P] * qpd
        if abs(qpd) >= dead:
            tau_p += math.copysign(L[i, RC_P], qpd)
        tau_c = L[i, RV_C] * qcd
        if abs(qcd) >= dead:
            tau_c += math.copysign(L[i, RC_C], qcd)
        for j in range(3):
            F_fr[j] += G[i, 0, j] * (tau_a - tau_c) + G[i, 1, j] * (tau_p - tau_c)
        F_fr[2] += tau_c
    for j in range(3):
        c_x[j] = C_x[j, 0] * xd[0] + C_x[j, 1] * xd[1] + C_x[j, 2] * xd[2]


@kernel()
def _platform_measure(L, ws, l_ref, A):
    """|det| of the row-normalised d delta_red / dx (see SingularityMeasure); ``A`` (3, 3)
    is workspace."""
    for i in range(3):
        u2x = math.cos(ws[i, _TH2])
        u2y = math.sin(ws[i, _TH2])
        A[i, 0] = u2x
        A[i, 1] = u2y
        A[i, 2] = (u2y * ws[i, _RBX] - u2x * ws[i, _RBY]) / l_ref
    return abs(
        A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
        - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )


@kernel(
    "i8",
    "f8[:, :]",
    "f8",
    "f8",
    "f8[:]",
    "f8[:, :]",
    "f8[:, :, :]",
    "f8[:, :]",
    "f8[:, :]",
    "f8[:]",
    "i8[:]",
    "f8[:, :]",
)
def _pose_terms(L, l_ref, sing_tol, x, ws, G, J_qa_x, J_x_qa, measure, info, A):
    """IK, singularity measures, leg Jacobians and J_x,qa at pose x; returns a status.
    ``A`` (3, 3) is workspace."""
    status = _ik(L, x, sing_tol, ws, info)
    if status != _OK:
        return status
    measure[0] = _platform_measure(L, ws, l_ref, A)
    measure[1] = abs(ws[0, _SINQP] * ws[1, _SINQP] * ws[2, _SINQP])
    if not measure[0] >= sing_tol:
        return _PLATFORM_SINGULAR
    _jacobians(L, ws, G)
    for i in range(3):
        for j in range(3):
            J_qa_x[i, j] = G[i, 0, j]
    _invert3(J_qa_x, J_x_qa)
    return _OK


@kernel("i8", "f8[:, :]", "f8[:]", "f8", "f8", "f8[:]", "f8[:]", *_TERM_TYPES, "i8[:]", "f8[:, :]")
def _terms_at_pose(
    L,
    Pf,
    l_ref,
    sing_tol,
    x,
    xd,
    ws,
    G,
    G_dot,
    qd,
    J_qa_x,
    J_x_qa,
    M_x,
    C_x,
    c_x,
    F_fr,
    measure,
    info,
    A,
):
    """Everything for a pose x and twist xd; returns a status."""
    if not (math.isfinite(xd[0]) and math.isfinite(xd[1]) and math.isfinite(xd[2])):
        return _NON_FINITE
    status = _pose_terms(L, l_ref, sing_tol, x, ws, G, J_qa_x, J_x_qa, measure, info, A)
    if status != _OK:
        return status
    _rates(L, ws, G, xd, G_dot, qd)
    _dynamics(L, Pf, ws, x, xd, G, G_dot, qd, M_x, C_x, c_x, F_fr)
    return _OK


@kernel(
    *("i8", "f8[:, :]", "f8[:]", "f8", "f8", "i8", "f8", "f8[:]", "f8[:]", "f8[:]", "b1"),
    *("f8[:]", "f8[:]", *_TERM_TYPES, "i8[:]", "f8[:]", "f8[:, :]", "f8[:, :]"),
)
def _update(
    L,
    Pf,
    l_ref,
    sing_tol,
    max_it,
    tol,
    qa,
    qp,
    qad,
    use_encoders,
    x,
    xd,
    ws,
    G,
    G_dot,
    qd,
    J_qa_x,
    J_x_qa,
    M_x,
    C_x,
    c_x,
    F_fr,
    measure,
    info,
    residual,
    scratch,
    A,
):
    """One tick from measurements: FK, twist x' = J_x,qa qa', then all model terms."""
    for i in range(3):
        if not (math.isfinite(qa[i]) and math.isfinite(qad[i])):
            return _NON_FINITE
        if use_encoders and not math.isfinite(qp[i]):
            return _NON_FINITE
    if use_encoders:
        _start_from_encoders(L, qa, qp, x, scratch)
    status = _fk(L, qa, x, max_it, tol, info, residual, scratch, A)
    if status != _OK:
        return status
    status = _pose_terms(L, l_ref, sing_tol, x, ws, G, J_qa_x, J_x_qa, measure, info, A)
    if status != _OK:
        return status
    for j in range(3):
        xd[j] = J_x_qa[j, 0] * qad[0] + J_x_qa[j, 1] * qad[1] + J_x_qa[j, 2] * qad[2]
    _rates(L, ws, G, xd, G_dot, qd)
    _dynamics(L, Pf, ws, x, xd, G, G_dot, qd, M_x, C_x, c_x, F_fr)
    return _OK


@kernel()
def jacobians_on_buffer(L, settings, x, buf, info):
    """IK, singularity measures, ``G``, ``J_qa,x`` and ``J_x,qa`` at a pose, on a model's
    buffer (as :meth:`RealtimeModel.update_jacobians`, for a compiled caller).

    Parameters
    ----------
    L : numpy.ndarray
        The packed legs (3, n) (:func:`pack`).
    settings : numpy.ndarray
        :attr:`RealtimeModel.settings`.
    x : numpy.ndarray
        Platform pose, (3,).
    buf : numpy.ndarray
        :attr:`RealtimeModel.buffer` (see :data:`BUFFER_FIELDS`), written.
    info : numpy.ndarray
        The model's int64 diagnostics (3,), written.

    Returns
    -------
    int
        A :class:`ModelStatus` code.
    """
    pose = buf[AT_X:AT_XD]
    pose[:] = x
    return _pose_terms(
        L,
        settings[_L_REF],
        settings[_SING_TOL],
        pose,
        buf[AT_WS:AT_G].reshape((3, _N_WS)),
        buf[AT_G:AT_G_DOT].reshape((3, 2, 3)),
        buf[AT_J_QA_X:AT_J_X_QA].reshape((3, 3)),
        buf[AT_J_X_QA:AT_M_X].reshape((3, 3)),
        buf[AT_MEASURE:AT_RESIDUAL],
        info,
        buf[AT_A:BUFFER_SIZE].reshape((3, 3)),
    )


@kernel()
def update_buffer(L, Pf, settings, qa, qp, qad, use_encoders, buf, info):
    """One tick of the model from measurements, on a model's buffer.

    Parameters
    ----------
    L, Pf : numpy.ndarray
        The packed legs (3, n) and platform parameters (:func:`pack`).
    settings : numpy.ndarray
        :attr:`RealtimeModel.settings`.
    qa, qp, qad : numpy.ndarray
        Active and passive encoder angles, active joint rates, (3,).
    use_encoders : bool
        Start the forward kinematics from the passive encoders (else from the pose).
    buf : numpy.ndarray
        :attr:`RealtimeModel.buffer` (see :data:`BUFFER_FIELDS`), written.
    info : numpy.ndarray
        The model's int64 diagnostics (3,), written.

    Returns
    -------
    int
        A :class:`ModelStatus` code.
    """
    return _update(
        L,
        Pf,
        settings[_L_REF],
        settings[_SING_TOL],
        int(settings[_MAX_IT]),
        settings[_FK_TOL],
        qa,
        qp,
        qad,
        use_encoders,
        buf[AT_X:AT_XD],
        buf[AT_XD:AT_WS],
        buf[AT_WS:AT_G].reshape((3, _N_WS)),
        buf[AT_G:AT_G_DOT].reshape((3, 2, 3)),
        buf[AT_G_DOT:AT_QD].reshape((3, 2, 3)),
        buf[AT_QD:AT_J_QA_X].reshape((3, 2)),
        buf[AT_J_QA_X:AT_J_X_QA].reshape((3, 3)),
        buf[AT_J_X_QA:AT_M_X].reshape((3, 3)),
        buf[AT_M_X:AT_C_X].reshape((3, 3)),
        buf[AT_C_X:AT_C_VEC].reshape((3, 3)),
        buf[AT_C_VEC:AT_F_FR],
        buf[AT_F_FR:AT_MEASURE],
        buf[AT_MEASURE:AT_RESIDUAL],
        info,
        buf[AT_RESIDUAL:AT_SCRATCH],
        buf[AT_SCRATCH:AT_A].reshape((4, 3)),
        buf[AT_A:BUFFER_SIZE].reshape((3, 3)),
    )


@kernel()
def buffer_passive_mismatch(buf, qp):
    """:meth:`RealtimeModel.passive_mismatch` on a model's buffer.

    Parameters
    ----------
    buf : numpy.ndarray
        :attr:`RealtimeModel.buffer` after a tick.
    qp : numpy.ndarray
        Measured passive joint angles (rad), (3,).

    Returns
    -------
    float
        ``max_i |qp_i - qp_i(x)|`` (rad).
    """
    worst = 0.0
    for i in range(3):
        worst = max(worst, abs(buf[AT_WS + i * _N_WS + _QP] - qp[i]))
    return worst


class RealtimeModel:
    """Single-pose robot model with compiled kernels and preallocated outputs.

    Call :meth:`update` once per tick with the measurements (or :meth:`update_pose` with
    a known pose and twist); the results are then in the attributes below, valid until the
    next call. The arrays are overwritten in place: copy what must be kept.

    Parameters
    ----------
    params : RobotParameters
        The robot.
    fk_max_iterations : int
        Most Newton-Raphson iterations.
    fk_tolerance : float
        Loop-closure tolerance (m).
    singular_tolerance : float
        Smallest allowed singularity measure.

    Attributes
    ----------
    x, xd : numpy.ndarray
        Platform pose and twist, (3,).
    q, qd : numpy.ndarray
        Joint angles and rates of the model, rows per leg ``[qa, qp, qc]`` / ``[qa', qp']``.
    G, G_dot : numpy.ndarray
        Leg Jacobians ``[qa_i', qp_i'] = G_i x'`` and their time derivatives, (3, 2, 3).
    J_qa_x, J_x_qa : numpy.ndarray
        ``qa' = J_qa,x x'`` and ``x' = J_x,qa qa'``, (3, 3).
    M_x, C_x : numpy.ndarray
        Mass and Coriolis matrices, (3, 3).
    c_x, F_fr_x : numpy.ndarray
        ``C_x x'`` and the joint friction in platform coordinates, (3,).
    measure : numpy.ndarray
        ``[platform, legs]`` singularity measures.
    status : ModelStatus
        Outcome of the last call.
    failed_leg : int
        Leg (0-based) of the last unreachable / singular / flipped-leg failure.
    iterations : int
        Newton iterations of the last forward kinematics.
    residual : float
        Loop-closure error (m) of the last forward kinematics.
    """

    def __init__(
        self,
        params: RobotParameters,
        *,
        fk_max_iterations: int = 10,
        fk_tolerance: float = 1e-7,
        singular_tolerance: float = 1e-3,
    ) -> None:
        packed = pack(params)
        self.params = params
        self._L = np.ascontiguousarray(packed.legs)
        self._Pf = np.ascontiguousarray(packed.platform)
        self._l_ref = packed.coupling_radius
        # the compiled tick reads the settings from this array (see the properties)
        self.settings = np.array(
            [self._l_ref, singular_tolerance, fk_max_iterations, fk_tolerance], dtype=float
        )
        self.buffer = np.zeros(BUFFER_SIZE)
        bind(self, self.buffer, BUFFER_FIELDS)
        self._info = np.zeros(3, dtype=np.int64)
        self._qp_unused = np.zeros(3)
        self.status = ModelStatus.OK

    @property
    def fk_max_iterations(self) -> int:
        """Most Newton-Raphson iterations of the forward kinematics."""
        return int(self.settings[_MAX_IT])

    @fk_max_iterations.setter
    def fk_max_iterations(self, value: int) -> None:
        self.settings[_MAX_IT] = int(value)

    @property
    def fk_tolerance(self) -> float:
        """Loop-closure tolerance of the forward kinematics (m)."""
        return float(self.settings[_FK_TOL])

    @fk_tolerance.setter
    def fk_tolerance(self, value: float) -> None:
        self.settings[_FK_TOL] = value

    @property
    def singular_tolerance(self) -> float:
        """Smallest allowed singularity measure."""
        return float(self.settings[_SING_TOL])

    @singular_tolerance.setter
    def singular_tolerance(self, value: float) -> None:
        self.settings[_SING_TOL] = value

    def __deepcopy__(self, memo: dict) -> RealtimeModel:
        return copy_with_views(self, memo, {"buffer": BUFFER_FIELDS})

    @property
    def kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """The model's arrays in the order a compiled tick takes them: the packed legs and
        platform, :attr:`settings`, :attr:`buffer` (the model terms) and the int64 info of
        :attr:`failed_leg` and :attr:`iterations`. Never replaced: a caller may keep them."""
        return (self._L, self._Pf, self.settings, self.buffer, self._info)

    @property
    def q(self) -> np.ndarray:
        """Joint angles of the model at ``x``, (3, 3): rows per leg ``[qa, qp, qc]``."""
        return self._ws[:, _QA : _QC + 1].copy()

    def passive_mismatch(self, qp: np.ndarray) -> float:
        """Largest difference between measured passive angles and the model's at :attr:`x`.

        After :meth:`update` this checks the passive encoders against the forward
        kinematics of the active ones: a broken or slipping encoder shows here.

        Parameters
        ----------
        qp : numpy.ndarray
            Measured passive joint angles (rad), (3,).

        Returns
        -------
        float
            ``max_i |qp_i - qp_i(x)|`` (rad).
        """
        ws = self._ws
        return max(abs(ws[0, _QP] - qp[0]), abs(ws[1, _QP] - qp[1]), abs(ws[2, _QP] - qp[2]))

    @property
    def failed_leg(self) -> int:
        """Leg of the last leg-related failure (0-based)."""
        return int(self._info[1])

    @property
    def iterations(self) -> int:
        """Newton iterations of the last forward kinematics."""
        return int(self._info[2])

    @property
    def residual(self) -> float:
        """Loop-closure error (m) of the last forward kinematics."""
        return float(self._residual[0])

    def update(
        self,
        qa: np.ndarray,
        qa_dot: np.ndarray,
        qp: np.ndarray | None = None,
    ) -> ModelStatus:
        """Evaluate all model terms for one tick of measurements.

        Forward kinematics starts from the pose of the passive encoders ``qp`` if given,
        else from the previous pose in :attr:`x`. The twist is ``x' = J_x,qa qa'``.

        Parameters
        ----------
        qa : numpy.ndarray
            Active joint angles (rad), (3,) float64.
        qa_dot : numpy.ndarray
            Active joint rates (rad/s), (3,) float64, for example low-pass filtered.
        qp : numpy.ndarray, optional
            Passive joint angles from the encoders (rad), (3,).

        Returns
        -------
        ModelStatus
            ``OK``, or why the terms could not be computed (then the outputs are stale).
        """
        use_encoders = qp is not None
        qa, qa_dot = as_vector(qa, "qa"), as_vector(qa_dot, "qa_dot")
        qp = as_vector(qp, "qp") if use_encoders else None
        code = _update(
            self._L,
            self._Pf,
            self._l_ref,
            self.singular_tolerance,
            self.fk_max_iterations,
            self.fk_tolerance,
            qa,
            qp if use_encoders else self._qp_unused,
            qa_dot,
            use_encoders,
            self.x,
            self.xd,
            self._ws,
            self.G,
            self.G_dot,
            self.qd,
            self.J_qa_x,
            self.J_x_qa,
            self.M_x,
            self.C_x,
            self.c_x,
            self.F_fr_x,
            self.measure,
            self._info,
            self._residual,
            self._scratch,
            self._A,
        )
        self.status = ModelStatus(code)
        return self.status

    def update_pose(self, x: np.ndarray, xd: np.ndarray) -> ModelStatus:
        """Evaluate all model terms at a known pose and twist (no forward kinematics).

        Parameters
        ----------
        x : numpy.ndarray
            Platform pose (m, m, rad), (3,) float64.
        xd : numpy.ndarray
            Platform twist (m/s, m/s, rad/s), (3,) float64.

        Returns
        -------
        ModelStatus
            ``OK`` or the reason of failure.
        """
        self.x[:] = as_vector(x, "x")
        self.xd[:] = as_vector(xd, "xd")
        code = _terms_at_pose(
            self._L,
            self._Pf,
            self._l_ref,
            self.singular_tolerance,
            self.x,
            self.xd,
            self._ws,
            self.G,
            self.G_dot,
            self.qd,
            self.J_qa_x,
            self.J_x_qa,
            self.M_x,
            self.C_x,
            self.c_x,
            self.F_fr_x,
            self.measure,
            self._info,
            self._A,
        )
        self.status = ModelStatus(code)
        return self.status

    def inverse_kinematics(self, x: np.ndarray) -> ModelStatus:
        """Joint angles of one pose into :attr:`q` (fast path of the IK alone).

        Parameters
        ----------
        x : numpy.ndarray
            Platform pose, (3,) float64.

        Returns
        -------
        ModelStatus
            ``OK``, ``UNREACHABLE``, ``LEG_SINGULAR`` or ``NON_FINITE_INPUT``.
        """
        self.x[:] = as_vector(x, "x")
        self.status = ModelStatus(
            _ik(self._L, self.x, self.singular_tolerance, self._ws, self._info)
        )
        return self.status

    def forward_kinematics(self, qa: np.ndarray, qp: np.ndarray | None = None) -> ModelStatus:
        """Pose from the joint angles into :attr:`x` (fast path of the FK alone).

        Parameters
        ----------
        qa : numpy.ndarray
            Active joint angles (rad), (3,).
        qp : numpy.ndarray, optional
            Passive encoder angles for the start pose; else the previous :attr:`x`.

        Returns
        -------
        ModelStatus
            ``OK``, ``FK_NOT_CONVERGED`` or ``FK_WORKING_MODE``.
        """
        qa = as_vector(qa, "qa")
        if qp is not None:
            _start_from_encoders(self._L, qa, as_vector(qp, "qp"), self.x, self._scratch)
        self.status = ModelStatus(
            _fk(
                self._L,
                qa,
                self.x,
                self.fk_max_iterations,
                self.fk_tolerance,
                self._info,
                self._residual,
                self._scratch,
                self._A,
            )
        )
        return self.status

    def inverse_dynamics(self, xdd: np.ndarray, out: np.ndarray) -> None:
        """``F_m = M_x x'' + c_x + F_fr,x`` with the terms of the last update.

        Parameters
        ----------
        xdd : numpy.ndarray
            Platform acceleration, (3,).
        out : numpy.ndarray
            Output buffer for ``F_m``, (3,).
        """
        check_output(out, "out")
        _inverse_dynamics(self.M_x, self.c_x, self.F_fr_x, as_vector(xdd, "xdd"), out)

    def actuator_torques(self, F_m: np.ndarray, out: np.ndarray) -> None:
        """``tau_a = J_x,qa^T F_m`` at the pose of the last update.

        Parameters
        ----------
        F_m : numpy.ndarray
            Platform wrench of the motors, (3,).
        out : numpy.ndarray
            Output buffer for ``tau_a`` (N m), (3,).
        """
        check_output(out, "out")
        _transpose_times(self.J_x_qa, as_vector(F_m, "F_m"), out)

    def platform_forces(self, tau_a: np.ndarray, out: np.ndarray) -> None:
        """``F_m = J_qa,x^T tau_a`` at the pose of the last update.

        Parameters
        ----------
        tau_a : numpy.ndarray
            Motor torques (N m), (3,).
        out : numpy.ndarray
            Output buffer for ``F_m``, (3,).
        """
        check_output(out, "out")
        _transpose_times(self.J_qa_x, as_vector(tau_a, "tau_a"), out)

    def forward_dynamics(self, tau_a: np.ndarray, F_ext: np.ndarray, out: np.ndarray) -> None:
        """``x'' = M_x^-1 (J_qa,x^T tau_a + F_ext - c_x - F_fr,x)`` with the last update's terms.

        Parameters
        ----------
        tau_a : numpy.ndarray
            Motor torques (N m), (3,).
        F_ext : numpy.ndarray
            External wrench in platform coordinates, (3,).
        out : numpy.ndarray
            Output buffer for ``x''``, (3,).
        """
        check_output(out, "out")
        tau_a, F_ext = as_vector(tau_a, "tau_a"), as_vector(F_ext, "F_ext")
        _forward_dynamics(
            self.M_x, self.c_x, self.F_fr_x, self.J_qa_x, tau_a, F_ext, out, self._scratch[0]
        )

    def update_jacobians(self, x: np.ndarray) -> ModelStatus:
        """IK, singularity measures, ``G``, ``J_qa,x`` and ``J_x,qa`` at a pose (no dynamics).

        Parameters
        ----------
        x : numpy.ndarray
            Platform pose, (3,) float64.

        Returns
        -------
        ModelStatus
            ``OK`` or the reason of failure.
        """
        self.x[:] = as_vector(x, "x")
        code = _pose_terms(
            self._L,
            self._l_ref,
            self.singular_tolerance,
            self.x,
            self._ws,
            self.G,
            self.J_qa_x,
            self.J_x_qa,
            self.measure,
            self._info,
            self._A,
        )
        self.status = ModelStatus(code)
        return self.status

    def raise_for_status(self) -> None:
        """Raise the exception of the batched path for a failed last call.

        Raises
        ------
        UnreachablePoseError, SingularPoseError, ForwardKinematicsError, ValueError
            According to :attr:`status`; nothing if it is ``OK``.
        """
        st = self.status
        leg = self.failed_leg
        if st == ModelStatus.OK:
            return
        if st == ModelStatus.NON_FINITE_INPUT:
            raise ValueError("an input of the realtime model is NaN or infinite")
        if st == ModelStatus.UNREACHABLE:
            raise UnreachablePoseError(
                f"pose {self.x.tolist()} is out of reach of leg {leg + 1}; choose a pose "
                "inside the workspace",
                leg=leg,
            )
        if st == ModelStatus.LEG_SINGULAR:
            raise SingularPoseError(
                f"pose {self.x.tolist()} is a leg singularity: leg {leg + 1} is stretched or "
                "folded; move the platform away from the workspace boundary",
                kind="leg",
                leg=leg,
            )
        if st == ModelStatus.PLATFORM_SINGULAR:
            raise SingularPoseError(
                f"pose {self.x.tolist()} is a platform singularity (measure "
                f"{self.measure[0]:.2e}); move or rotate the platform away from it",
                kind="platform",
            )
        raise ForwardKinematicsError(
            f"forward kinematics failed ({st.name}) after {self.iterations} iterations, "
            f"loop-closure error {self.residual:.3e} m; start from the passive encoders or "
            "check the encoder angles",
            iterations=self.iterations,
            residual=self.residual,
        )


@kernel("void", "f8[:, :]", "f8[:]", "f8[:]", "f8[:]", "f8[:]")
def _inverse_dynamics(M_x, c_x, F_fr, xdd, out):
    for j in range(3):
        out[j] = M_x[j, 0] * xdd[0] + M_x[j, 1] * xdd[1] + M_x[j, 2] * xdd[2] + c_x[j] + F_fr[j]


@kernel("void", "f8[:, :]", "f8[:]", "f8[:]")
def _transpose_times(J, v, out):
    for j in range(3):
        out[j] = J[0, j] * v[0] + J[1, j] * v[1] + J[2, j] * v[2]


@kernel("void", "f8[:, :]", "f8[:]", "f8[:]", "f8[:, :]", "f8[:]", "f8[:]", "f8[:]", "f8[:]")
def _forward_dynamics(M_x, c_x, F_fr, J_qa_x, tau_a, F_ext, out, rhs):
    for j in range(3):
        F_m = J_qa_x[0, j] * tau_a[0] + J_qa_x[1, j] * tau_a[1] + J_qa_x[2, j] * tau_a[2]
        rhs[j] = F_m + F_ext[j] - c_x[j] - F_fr[j]
    _solve3(M_x, rhs, out)
