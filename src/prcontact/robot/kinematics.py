"""Kinematics of the planar 3-RRR, vectorised over N poses (numpy).

This is the batched path for offline work and the reference for the lean single-pose
path in :mod:`prcontact.robot.realtime`; both implement the same equations:

- inverse kinematics in closed form per leg (seed paper section 2.1, docs/sources.md);
- joint rates of leg i from the platform twist, ``[qa_i', qp_i'] = G_i xdot`` with
  ``G_i = J_leg,i^-1 [[1, 0, -(R b_i)_y], [0, 1, (R b_i)_x]]`` and the serial leg Jacobian
  ``J_leg,i = [l1 u'(theta1) + l2 u'(theta2), l2 u'(theta2)]``; the rows of ``G_i`` stacked
  with ``qc' = phi' - qa' - qp'`` give ``J_q,x``; its ``qa`` rows give ``J_qa,x`` and
  ``J_x,qa = J_qa,x^-1`` (identical to ``-(d delta_red/dx)^-1 d delta_red/dqa``);
- forward kinematics by Newton-Raphson on the reduced constraints
  ``delta_red,i = |C_i(x) - E_i(qa_i)|^2 - l2_i^2`` (docs/sources.md).

Arrays of poses have shape ``(..., 3)``; a single pose of shape ``(3,)`` works too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prcontact.errors import ForwardKinematicsError, SingularPoseError, UnreachablePoseError
from prcontact.robot.parameters import (
    BPX,
    BPY,
    BX,
    BY,
    L1,
    L2,
    MODE,
    PSI,
    PackedParameters,
)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles into ``[-pi, pi)``.

    Parameters
    ----------
    angle : array_like
        Angles (rad).

    Returns
    -------
    numpy.ndarray
        The same angles, wrapped.
    """
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class JointAngles:
    """Joint angles of all legs for one pose or a batch.

    Attributes
    ----------
    qa, qp, qc : numpy.ndarray
        Active, passive and coupling joint angles (rad), shape ``(..., 3)``, one per leg.
    """

    qa: np.ndarray
    qp: np.ndarray
    qc: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """All nine joint angles per leg ``[qa_1, qp_1, qc_1, ..., qc_3]``, ``(..., 9)``."""
        return np.stack([self.qa, self.qp, self.qc], axis=-1).reshape(*self.qa.shape[:-1], 9)

    @property
    def q_cl(self) -> np.ndarray:
        """Clamping angles ``q_cl = pi - qp`` (rad), the inner angle between the links."""
        return np.pi - self.qp


@dataclass(frozen=True)
class SingularityMeasure:
    """Distance from the two kinds of singularity of a 3-RRR (dimensionless).

    Attributes
    ----------
    platform : numpy.ndarray
        ``|det|`` of the row-normalised ``d delta_red / dx``: each row is the unit vector
        along the passive link and its moment about ``P`` divided by the mean platform
        radius. 0 at a type-II (platform) singularity; about 0.6-1 in the usual workspace.
    legs : numpy.ndarray
        ``|det|`` of the normalised ``d delta_red / dqa`` = ``prod |sin qp_i|``. 0 when a
        leg is stretched or folded (type I).
    """

    platform: np.ndarray
    legs: np.ndarray


@dataclass(frozen=True)
class LegKinematics:
    """Per-leg kinematic quantities for a batch of poses (internal building block).

    Shapes: N poses, 3 legs. ``u1 = u(theta1)`` and ``u2 = u(theta2)`` are the unit vectors
    along the active and the passive link, ``theta1 = psi + qa``, ``theta2 = theta1 + qp``
    (N, 3, 2); ``rb`` is ``R(phi) b_i`` (N, 3, 2). ``G`` maps ``xdot``
    to ``[qa_i', qp_i']`` (N, 3, 2, 3); ``G_dot`` is its time derivative (``None`` if no
    velocity was given); ``qd`` the leg joint rates ``[qa', qp']`` (N, 3, 2).
    """

    u1: np.ndarray
    u2: np.ndarray
    qp: np.ndarray
    cos_qp: np.ndarray
    sin_qp: np.ndarray
    rb: np.ndarray
    G: np.ndarray
    qd: np.ndarray | None
    G_dot: np.ndarray | None


def _flatten(x: np.ndarray, name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3) as [x, y, phi], got {x.shape}")
    return x.reshape(-1, 3), x.shape[:-1]


def _first_bad(mask: np.ndarray) -> tuple[int, int]:
    n, leg = np.argwhere(mask)[0]
    return int(n), int(leg)


def _index_text(batch_shape: tuple[int, ...], n: int) -> str:
    return f" (pose index {n})" if batch_shape else ""


def leg_kinematics(
    P: PackedParameters,
    x: np.ndarray,
    xd: np.ndarray | None = None,
    singular_tolerance: float = 1e-3,
) -> tuple[LegKinematics, tuple[int, ...]]:
    """Inverse kinematics and leg Jacobians for a batch of poses.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    x : array_like
        Platform poses ``[x, y, phi]`` (m, m, rad), shape ``(..., 3)``.
    xd : array_like, optional
        Platform twists ``[x', y', phi']`` (m/s, m/s, rad/s), same shape; if given, the
        joint rates and the Jacobians' time derivatives are computed too.
    singular_tolerance : float
        Smallest allowed ``|sin qp_i|`` (leg singularity).

    Returns
    -------
    LegKinematics
        Flattened to N poses.
    tuple of int
        The batch shape of ``x``, to restore the caller's shape.

    Raises
    ------
    UnreachablePoseError
        If a leg cannot reach a pose.
    SingularPoseError
        If a leg is stretched or folded (``|sin qp| < singular_tolerance``).
    """
    xf, batch_shape = _flatten(x, "x")
    L = P.legs
    px, py, phi = xf[:, 0:1], xf[:, 1:2], xf[:, 2:3]
    c, s = np.cos(phi), np.sin(phi)
    rbx = c * L[:, BPX] - s * L[:, BPY]
    rby = s * L[:, BPX] + c * L[:, BPY]
    dx = px + rbx - L[:, BX]
    dy = py + rby - L[:, BY]
    l1, l2 = L[:, L1], L[:, L2]
    cos_qp = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    unreachable = np.abs(cos_qp) > 1.0
    if unreachable.any():
        n, leg = _first_bad(unreachable)
        dist = float(np.hypot(dx[n, leg], dy[n, leg]))
        raise UnreachablePoseError(
            f"pose {xf[n].tolist()}{_index_text(batch_shape, n)} is out of reach of leg "
            f"{leg + 1}: its coupling point is {dist:.4f} m from the base joint, the leg "
            f"reaches [{abs(l1[leg] - l2[leg]):.4f}, {l1[leg] + l2[leg]:.4f}] m; "
            "choose a pose inside the workspace",
            leg=leg,
            index=n if batch_shape else None,
        )
    qp = L[:, MODE] * np.arccos(cos_qp)
    sin_qp = np.sin(qp)
    singular = np.abs(sin_qp) < singular_tolerance
    if singular.any():
        n, leg = _first_bad(singular)
        raise SingularPoseError(
            f"pose {xf[n].tolist()}{_index_text(batch_shape, n)} is a leg singularity: leg "
            f"{leg + 1} is stretched or folded (qp = {np.rad2deg(qp[n, leg]):.3f} deg, "
            f"|sin qp| < {singular_tolerance}); move the platform away from the workspace "
            "boundary",
            kind="leg",
            leg=leg,
            index=n if batch_shape else None,
        )
    # theta1 = atan2(dy, dx) - atan2(k2, k1) with |(k1, k2)| = |(dx, dy)|, expanded with the
    # angle-difference identities: no transcendental function is needed.
    k1 = l1 + l2 * cos_qp
    k2 = l2 * sin_qp
    rho2 = dx * dx + dy * dy
    c1 = (dx * k1 + dy * k2) / rho2
    s1 = (dy * k1 - dx * k2) / rho2
    c2 = c1 * cos_qp - s1 * sin_qp
    s2 = s1 * cos_qp + c1 * sin_qp
    u1 = np.stack([c1, s1], -1)
    u2 = np.stack([c2, s2], -1)
    # J_leg^-1 = [[a2y, -a2x], [-(a1y + a2y), a1x + a2x]] / det with a1 = l1 u'(theta1),
    # a2 = l2 u'(theta2), det = l1 l2 sin qp; G = J_leg^-1 K, filled entry by entry
    # (numpy's stack and tiny matmuls would cost more than the arithmetic).
    inv_det = 1.0 / (l1 * l2 * sin_qp)
    J_inv = np.empty((*rbx.shape, 2, 2))
    J_inv[..., 0, 0] = l2 * c2 * inv_det
    J_inv[..., 0, 1] = l2 * s2 * inv_det
    J_inv[..., 1, 0] = -(l1 * c1 + l2 * c2) * inv_det
    J_inv[..., 1, 1] = -(l1 * s1 + l2 * s2) * inv_det
    G = np.empty((*rbx.shape, 2, 3))
    G[..., :2] = J_inv
    G[..., 2] = J_inv[..., 1] * rbx[..., None] - J_inv[..., 0] * rby[..., None]
    rb = np.stack([rbx, rby], -1)
    if xd is None:
        return LegKinematics(u1, u2, qp, cos_qp, sin_qp, rb, G, None, None), batch_shape

    xdf, _ = _flatten(xd, "xd")
    if xdf.shape != xf.shape:
        raise ValueError(f"xd has shape {np.shape(xd)} but x has shape {np.shape(x)}")
    qd = np.einsum("nlaj,nj->nla", G, xdf)
    w = xdf[:, 2:3]
    th1d = qd[..., 0]
    th2d = qd[..., 0] + qd[..., 1]
    # T = K' - J_leg' G with J_leg' = [b1 + b2, b2], b1 = -l1 u(theta1) theta1',
    # b2 = -l2 u(theta2) theta2', K' = [[0, 0, -w rbx], [0, 0, -w rby]]; G' = J_leg^-1 T
    b1 = -l1 * th1d
    b2 = -l2 * th2d
    b2x, b2y = b2 * c2, b2 * s2
    T = np.empty_like(G)
    T[..., 0, :] = -((b1 * c1 + b2x)[..., None] * G[..., 0, :] + b2x[..., None] * G[..., 1, :])
    T[..., 1, :] = -((b1 * s1 + b2y)[..., None] * G[..., 0, :] + b2y[..., None] * G[..., 1, :])
    T[..., 0, 2] -= w * rbx
    T[..., 1, 2] -= w * rby
    G_dot = J_inv @ T
    return LegKinematics(u1, u2, qp, cos_qp, sin_qp, rb, G, qd, G_dot), batch_shape


def joint_angles(P: PackedParameters, legs: LegKinematics, x: np.ndarray) -> JointAngles:
    """Joint angles of the legs, wrapped into ``[-pi, pi)`` (``qp`` as computed).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    legs : LegKinematics
        Leg kinematics of the poses.
    x : numpy.ndarray
        The poses, shape (N, 3).

    Returns
    -------
    JointAngles
        ``qa``, ``qp``, ``qc``, shape (N, 3) each.
    """
    theta1 = np.arctan2(legs.u1[..., 1], legs.u1[..., 0])
    return JointAngles(
        qa=wrap_angle(theta1 - P.legs[:, PSI]),
        qp=legs.qp,
        qc=wrap_angle(x[:, 2:3] - theta1 - legs.qp),
    )


def stack_joint_jacobian(G: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Stack leg Jacobians ``G_i`` into ``J_q,x`` (all nine joint rates), shape (N, 9, 3).

    The coupling row is ``qc' = phi' - qa' - qp'``.

    Parameters
    ----------
    G : numpy.ndarray
        Leg Jacobians ``G`` or their time derivatives ``G_dot``, shape (N, 3, 2, 3).
    derivative : bool
        True if ``G`` holds time derivatives: the constant ``phi'`` term then drops out.

    Returns
    -------
    numpy.ndarray
        Rows ordered ``[qa_1, qp_1, qc_1, qa_2, ...]``.
    """
    coupling = -G.sum(axis=-2, keepdims=True)
    if not derivative:
        coupling[..., 2] += 1.0
    return np.concatenate([G, coupling], axis=-2).reshape(-1, 9, 3)


def singularity_measure(P: PackedParameters, legs: LegKinematics) -> SingularityMeasure:
    """Distance from type-I and type-II singularities, see :class:`SingularityMeasure`.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    legs : LegKinematics
        Output of :func:`leg_kinematics` for the poses.

    Returns
    -------
    SingularityMeasure
        Flattened to N poses.
    """
    L_ref = P.coupling_radius
    u2x, u2y = legs.u2[..., 0], legs.u2[..., 1]
    rbx, rby = legs.rb[..., 0], legs.rb[..., 1]
    A_n = np.stack([u2x, u2y, (u2y * rbx - u2x * rby) / L_ref], -1)
    return SingularityMeasure(
        platform=np.abs(np.linalg.det(A_n)),
        legs=np.abs(np.prod(legs.sin_qp, axis=-1)),
    )


def check_platform_singularity(
    measure: SingularityMeasure, x: np.ndarray, batch_shape: tuple[int, ...], tolerance: float
) -> None:
    """Raise :class:`SingularPoseError` if a pose is closer than ``tolerance`` to type II.

    Parameters
    ----------
    measure : SingularityMeasure
        Measure for the flattened poses.
    x : numpy.ndarray
        The poses, flattened to (N, 3).
    batch_shape : tuple of int
        The caller's batch shape (empty for one pose).
    tolerance : float
        Smallest allowed ``measure.platform``.

    Raises
    ------
    SingularPoseError
        For the first pose below the tolerance.
    """
    bad = measure.platform < tolerance
    if bad.any():
        n = int(np.argmax(bad))
        raise SingularPoseError(
            f"pose {np.asarray(x).reshape(-1, 3)[n].tolist()}{_index_text(batch_shape, n)} "
            f"is a platform singularity (measure {measure.platform[n]:.2e} < {tolerance}): "
            "the passive links' lines meet in one point, so the actuators cannot hold the "
            "platform; move or rotate the platform away from it",
            kind="platform",
            index=n if batch_shape else None,
        )


def coupling_points(P: PackedParameters, x: np.ndarray) -> np.ndarray:
    """Coupling points ``C_i = p + R(phi) b_i`` in the world frame.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    x : array_like
        Platform poses, shape ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(..., 3, 2)``.
    """
    x = np.asarray(x, dtype=float)
    c, s = np.cos(x[..., 2:3]), np.sin(x[..., 2:3])
    bx, by = P.legs[:, BPX], P.legs[:, BPY]
    return np.stack([x[..., 0:1] + c * bx - s * by, x[..., 1:2] + s * bx + c * by], -1)


def elbows(P: PackedParameters, qa: np.ndarray) -> np.ndarray:
    """Elbow positions ``E_i = B_i + l1_i u(psi_i + qa_i)``.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    qa : array_like
        Active joint angles (rad), shape ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(..., 3, 2)``.
    """
    L = P.legs
    t = np.asarray(qa, dtype=float) + L[:, PSI]
    return np.stack([L[:, BX] + L[:, L1] * np.cos(t), L[:, BY] + L[:, L1] * np.sin(t)], -1)


def pose_from_passive_encoders(P: PackedParameters, qa: np.ndarray, qp: np.ndarray) -> np.ndarray:
    """Platform pose from active and passive joint angles (the FK start value).

    Each leg gives its coupling point ``C_i`` as a serial chain; the pose is the rigid
    least-squares fit of the platform's coupling points ``b_i`` to them (2-D Kabsch).

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    qa, qp : array_like
        Active and passive joint angles (rad), shape ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        Poses ``[x, y, phi]``, shape ``(..., 3)``.
    """
    L = P.legs
    t2 = np.asarray(qa, dtype=float) + np.asarray(qp, dtype=float) + L[:, PSI]
    C = elbows(P, qa) + L[:, L2, None] * np.stack([np.cos(t2), np.sin(t2)], -1)
    b = L[:, [BPX, BPY]]
    b_c = b - b.mean(axis=0)
    C_mean = C.mean(axis=-2)
    C_c = C - C_mean[..., None, :]
    cross = np.sum(b_c[:, 0] * C_c[..., 1] - b_c[:, 1] * C_c[..., 0], axis=-1)
    dot = np.sum(b_c[:, 0] * C_c[..., 0] + b_c[:, 1] * C_c[..., 1], axis=-1)
    phi = np.arctan2(cross, dot)
    c, s = np.cos(phi), np.sin(phi)
    bm = b.mean(axis=0)
    return np.stack(
        [C_mean[..., 0] - (c * bm[0] - s * bm[1]), C_mean[..., 1] - (s * bm[0] + c * bm[1]), phi],
        -1,
    )


@dataclass(frozen=True)
class ForwardKinematicsResult:
    """Result of the Newton-Raphson forward kinematics.

    Attributes
    ----------
    x : numpy.ndarray
        Platform poses, shape ``(..., 3)``.
    iterations : numpy.ndarray
        Newton iterations used per pose (int).
    residual : numpy.ndarray
        Largest loop-closure error ``| |C_i - E_i| - l2_i |`` (m) per pose.
    """

    x: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray


def forward_kinematics(
    P: PackedParameters,
    qa: np.ndarray,
    x0: np.ndarray,
    max_iterations: int = 10,
    tolerance: float = 1e-7,
) -> ForwardKinematicsResult:
    """Forward kinematics by Newton-Raphson on the reduced constraints, batched.

    Iterates ``x <- x - (d delta_red/dx)^-1 delta_red`` until every leg closes to
    within ``tolerance`` (m) or ``max_iterations`` are spent.

    Parameters
    ----------
    P : PackedParameters
        Packed robot parameters.
    qa : array_like
        Active joint angles (rad), shape ``(..., 3)``.
    x0 : array_like
        Start poses, shape ``(..., 3)``: from :func:`pose_from_passive_encoders` or the
        previous pose.
    max_iterations : int
        Most Newton steps per pose.
    tolerance : float
        Loop-closure tolerance (m).

    Returns
    -------
    ForwardKinematicsResult
        Converged poses.

    Raises
    ------
    ForwardKinematicsError
        If a pose does not converge within ``max_iterations``.
    """
    qa = np.asarray(qa, dtype=float)
    x, batch_shape = _flatten(np.broadcast_to(x0, qa.shape), "x0")
    x = x.copy()
    E = elbows(P, qa).reshape(-1, 3, 2)
    l2 = P.legs[:, L2]
    bx, by = P.legs[:, BPX], P.legs[:, BPY]
    iterations = np.zeros(len(x), dtype=int)
    residual = np.full(len(x), np.inf)
    active = np.ones(len(x), dtype=bool)
    for k in range(max_iterations + 1):
        c, s = np.cos(x[:, 2:3]), np.sin(x[:, 2:3])
        rbx, rby = c * bx - s * by, s * bx + c * by
        rx = x[:, 0:1] + rbx - E[..., 0]
        ry = x[:, 1:2] + rby - E[..., 1]
        dist = np.hypot(rx, ry)
        residual = np.where(active, np.max(np.abs(dist - l2), axis=-1), residual)
        active &= ~(residual <= tolerance)
        if not active.any() or k == max_iterations:
            break
        delta = rx * rx + ry * ry - l2 * l2
        A = 2.0 * np.stack([rx, ry, ry * rbx - rx * rby], -1)
        step = np.linalg.solve(A[active], delta[active][..., None])[..., 0]
        x[active] -= step
        iterations[active] += 1
    failed = ~(residual <= tolerance)
    if failed.any():
        n = int(np.argmax(failed))
        raise ForwardKinematicsError(
            f"forward kinematics did not converge{_index_text(batch_shape, n)} within "
            f"{max_iterations} iterations: loop-closure error {residual[n]:.3e} m > "
            f"{tolerance:g} m; start from the pose of the passive encoders or the previous "
            "pose, or check the encoder angles",
            iterations=int(iterations[n]),
            residual=float(residual[n]),
        )
    # Newton may converge to an assembly in which a leg folded the other way; the encoder
    # start makes that rare, but the pose would then be wrong for every other model term.
    c, s = np.cos(x[:, 2:3]), np.sin(x[:, 2:3])
    rx = x[:, 0:1] + c * bx - s * by - E[..., 0]
    ry = x[:, 1:2] + s * bx + c * by - E[..., 1]
    t1 = np.asarray(qa, dtype=float).reshape(-1, 3) + P.legs[:, PSI]
    sin_qp = np.cos(t1) * ry - np.sin(t1) * rx
    flipped = sin_qp * P.legs[:, MODE] <= 0.0
    if flipped.any():
        n, leg = _first_bad(flipped)
        raise ForwardKinematicsError(
            f"forward kinematics converged{_index_text(batch_shape, n)} to a pose in which "
            f"leg {leg + 1} left its working mode; start from the pose of the passive "
            "encoders or the previous pose",
            iterations=int(iterations[n]),
            residual=float(residual[n]),
        )
    return ForwardKinematicsResult(
        x=x.reshape(*batch_shape, 3),
        iterations=iterations.reshape(batch_shape),
        residual=residual.reshape(batch_shape),
    )
