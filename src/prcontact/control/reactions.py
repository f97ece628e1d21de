"""The reactions: one table of what the robot can do about a contact, and where it goes.

Every user of reactions (the stack, scenarios, campaigns and their counterfactual
branches, the danger and harm labels, the decision policies, the monitor) takes its list
from :data:`REACTIONS`; adding a reaction is one entry there and, if it moves the robot,
one goal function here.

The goals follow the authors' later code (the public repository AranMoha/SafePR; facts
only, listed in ``docs/sources.md``):

- **retraction**: translate the platform ``d_retr`` (0.3 m) along the estimated force's
  line of action in the plane, orientation held (``retraction_direction = "force"``);
  the default here, ``path``, moves ``d_retr`` back along the commanded motion instead,
  and at least ``retraction_onset_margin`` beyond the pose where the contact began;
- **structure opening** of the clamped chain i, variant ``chain_joints`` (the default):
  in the chain's joint space, its passive angle ``qp_i`` decreases so that the gap
  ``pi - qp_i`` opens, the active joint is held or moved with the sign of the estimated
  external torque on that motor; the platform then keeps its position as far as the one
  remaining freedom allows (or its orientation, ``opening_keep = "orientation"``);
- variant ``platform_rotation`` (the seed's predecessor): rotate the platform by
  ``phi_SO`` the way that opens chain i;
- **zero-g**: no motion of its own (the fallback).

A motion goal is checked along its whole path against the robot's reach (passive angles
inside their limits, away from leg and platform singularities, inside the workspace);
where it would leave it, the motion is shortened to the largest feasible fraction, and
the fraction is returned so that it can be logged. The functions are batched over poses
(numpy): the stack evaluates one pose when it reacts, the labels every sample at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from prcontact.control.config import ReactionConfig
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import BPX, BPY, BX, BY, L1, L2, PSI


class Action(IntEnum):
    """What the robot does about a contact (also the decision of a reaction policy)."""

    NONE = 0
    RETRACTION = 1
    STRUCTURE_OPENING = 2
    ZERO_G = 3


class Mode(IntEnum):
    """The controller mode of the stack."""

    MOVE = 0  # following a point-to-point trajectory, or holding its end
    RETRACTION = 1
    STRUCTURE_OPENING = 2
    ZERO_G = 3


@dataclass(frozen=True)
class Reaction:
    """One entry of the table of reactions.

    Parameters
    ----------
    name : str
        Its name in data, labels and policies.
    action : Action
        What the stack is commanded.
    mode : Mode
        The controller mode it puts the stack in.
    chain : int
        The chain (0-based) of a structure opening, -1 otherwise.
    """

    name: str
    action: Action
    mode: Mode
    chain: int = -1

    @property
    def class_specific(self) -> bool:
        """A reaction to a classified contact (not the fallback)."""
        return self.action in (Action.RETRACTION, Action.STRUCTURE_OPENING)


REACTIONS = (
    Reaction("retraction", Action.RETRACTION, Mode.RETRACTION),
    Reaction("structure_opening_1", Action.STRUCTURE_OPENING, Mode.STRUCTURE_OPENING, 0),
    Reaction("structure_opening_2", Action.STRUCTURE_OPENING, Mode.STRUCTURE_OPENING, 1),
    Reaction("structure_opening_3", Action.STRUCTURE_OPENING, Mode.STRUCTURE_OPENING, 2),
    Reaction("zero_g", Action.ZERO_G, Mode.ZERO_G),
)
REACTIONS_BY_NAME = {r.name: r for r in REACTIONS}
# the reactions a classifier chooses between (the fallback is what is left)
CLASS_REACTIONS = tuple(r.name for r in REACTIONS if r.class_specific)
FALLBACK = next(r.name for r in REACTIONS if r.action == Action.ZERO_G)
RETRACTION = next(r.name for r in REACTIONS if r.action == Action.RETRACTION)
# the structure openings by chain (0-based)
OPENINGS = tuple(
    r.name
    for r in sorted(REACTIONS, key=lambda r: r.chain)
    if r.action == Action.STRUCTURE_OPENING
)


def reaction_for(action: Action, chain: int = -1) -> Reaction:
    """The table entry of an action.

    Parameters
    ----------
    action : Action
        The action.
    chain : int
        The chain (0-based) of a structure opening.

    Returns
    -------
    Reaction
        The entry.
    """
    for r in REACTIONS:
        if r.action == action and (action != Action.STRUCTURE_OPENING or r.chain == chain):
            return r
    raise ValueError(f"no reaction for {Action(action).name} with chain {chain}")


@dataclass(frozen=True)
class ReactionTarget:
    """Where a reaction moves the platform.

    Attributes
    ----------
    goal : numpy.ndarray
        Goal poses ``[x, y, phi]``, ``(..., 3)``; NaN where the reaction has no direction
        (a retraction without an estimated force).
    fraction : numpy.ndarray
        The share of the configured motion that is commanded, ``(...)``: 1 in full, less
        where the full motion would leave the robot's reach, 0 where no part of it is
        feasible (the goal is then the current pose).
    """

    goal: np.ndarray
    fraction: np.ndarray


def _rot(b: np.ndarray, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * b[..., 0] - s * b[..., 1], s * b[..., 0] + c * b[..., 1]], -1)


def feasible(model: RobotModel, x: np.ndarray, config: ReactionConfig) -> np.ndarray:
    """Whether poses lie inside the robot's reach for a reaction (never raises).

    Inside means: inside the workspace radius and orientation limit, every passive angle
    within ``passive_limits_deg``, and both singularity measures of
    :meth:`RobotModel.singularity_measure` above the configured minima.

    Parameters
    ----------
    model : RobotModel
        The robot's model.
    x : numpy.ndarray
        Poses, ``(..., 3)``.
    config : ReactionConfig
        The limits.

    Returns
    -------
    numpy.ndarray
        Boolean, ``(...)``.
    """
    x = np.asarray(x, dtype=float)
    flat = x.reshape(-1, 3)
    L = model.packed.legs
    C = model.coupling_points(flat)
    d = C - L[:, [BX, BY]]
    cos_qp = (np.sum(d * d, -1) - L[:, L1] ** 2 - L[:, L2] ** 2) / (2.0 * L[:, L1] * L[:, L2])
    qp_lo, qp_hi = np.radians(config.passive_limits_deg)
    # qp in (0, pi) in the working mode: its cosine decides the limits
    ok = np.all((cos_qp <= np.cos(qp_lo)) & (cos_qp >= np.cos(qp_hi)), axis=-1)
    ok &= np.hypot(flat[:, 0], flat[:, 1]) <= config.workspace_radius
    ok &= np.abs(flat[:, 2]) <= np.radians(config.orientation_limit_deg)
    ok &= np.isfinite(flat).all(axis=-1)
    if ok.any():
        measure = model.singularity_measure(flat[ok])
        ok[ok] = (measure.platform >= config.min_platform_measure) & (
            measure.legs >= config.min_leg_measure
        )
    return ok.reshape(x.shape[:-1])


def _shorten(model, x, path, config) -> ReactionTarget:
    """The largest fraction ``s`` of a motion ``path(s)`` whose path stays feasible.

    ``path(s)`` gives the poses ``(..., 3)`` for a fraction ``s``, a scalar or one per pose.
    """
    fractions = np.linspace(1.0, 0.0, config.reach_checks + 1)[::-1][1:]  # (0, 1], ascending
    # all fractions in one call, broadcast against the poses: (K, ..., 3)
    poses = path(fractions.reshape((-1,) + (1,) * (np.ndim(x) - 1)))
    ok = feasible(model, poses, config)
    # the path is feasible up to the first infeasible check
    upto = np.cumprod(ok, axis=0).astype(bool)
    n_ok = upto.sum(axis=0)
    fraction = np.where(n_ok > 0, fractions[np.maximum(n_ok - 1, 0)], 0.0)
    goal = np.where(fraction[..., None] > 0.0, path(fraction), x)
    return ReactionTarget(goal, fraction)


PATH_MIN_SPEED = 0.01  # m/s: slower commanded motions have no path to retrace


def retraction_target(
    model: RobotModel,
    x: np.ndarray,
    F_ext_hat: np.ndarray,
    config: ReactionConfig,
    J_x_qa: np.ndarray | None = None,
    xd_d: np.ndarray | None = None,
    x_onset: np.ndarray | None = None,
) -> ReactionTarget:
    """The retraction: ``d_retr`` back along the path or the force (at least as far as the
    contact's onset, and a margin beyond), shortened to reach.

    Parameters
    ----------
    model : RobotModel
        The robot's model.
    x : numpy.ndarray
        Current (estimated) poses, ``(..., 3)``.
    F_ext_hat : numpy.ndarray
        Estimated external wrenches, ``(..., 3)``.
    config : ReactionConfig
        ``retraction_distance``, ``retraction_direction`` and the reach limits.
    J_x_qa : numpy.ndarray, optional
        ``J_x,qa`` at ``x``, ``(..., 3, 3)``; computed when not given (only the
        ``joint_torque`` direction needs it).
    xd_d : numpy.ndarray, optional
        The commanded (desired) platform velocities, ``(..., 3)``, for the ``path``
        direction; without them (or where the commanded speed is below
        ``PATH_MIN_SPEED``) it retracts along the force.
    x_onset : numpy.ndarray, optional
        The poses where the contacts began, ``(..., 3)``: the last pose whose estimate
        was below ``retraction_onset_level`` of the detection threshold (the stack's
        :attr:`~prcontact.control.stack.RobotStack.onset_pose`). Where given (and the
        level is not 0) the retraction goes at least ``retraction_onset_margin`` beyond
        the distance from there (rotations counted with the coupling radius); without
        them, ``d_retr``.

    Returns
    -------
    ReactionTarget
        NaN goals where the force has no direction in the plane (and there is no path).

    Notes
    -----
    ``path`` reverses the commanded motion, its rotation included: the robot was
    moving when it met the person, so every link retraces poses it held before the
    contact, where, by the robot's own motion, nothing was in the way. Along the force
    (the authors' rule) the platform moves away, but on a link contact another link of
    the structure may sweep into the person (``benchmarks/reactions.py``).

    A body part that gives way (a hand on a yielding arm) can be pushed along for a second
    before the force reaches the threshold; released, it springs back to where the contact
    began. A retraction that stops short of that pose is met there again, so it goes
    beyond it (``benchmarks/reactions.py`` measures the margin).
    """
    x = np.asarray(x, dtype=float)
    F = np.asarray(F_ext_hat, dtype=float)
    # a rotation moves the coupling points by r phi: that is its length on the path
    r = np.hypot(model.packed.legs[:, BPX], model.packed.legs[:, BPY]).mean()
    d = np.full(x.shape[:-1] + (1,), config.retraction_distance)
    if x_onset is not None and config.retraction_onset_level > 0.0:
        moved = x - np.asarray(x_onset, dtype=float)
        since = np.sqrt(moved[..., :1] ** 2 + moved[..., 1:2] ** 2 + (r * moved[..., 2:]) ** 2)
        d = np.maximum(d, since + config.retraction_onset_margin)
    if config.retraction_direction == "joint_torque":
        # the platform motion of the motors moving along the external joint torques
        # tau_ext = J_x,qa^T F_ext_hat (the motor-space direction, for link contacts)
        J = model.jacobian_x_qa(x) if J_x_qa is None else J_x_qa
        tau = np.einsum("...ji,...j->...i", J, F)
        planar = np.einsum("...ij,...j->...i", J, tau)[..., :2]
    else:
        planar = F[..., :2]
    norm = np.linalg.norm(planar, axis=-1, keepdims=True)
    direction = planar / np.where(norm > 1e-9, norm, np.nan)
    step = np.concatenate([d * direction, np.zeros_like(norm)], -1)
    if config.retraction_direction == "path" and xd_d is not None:
        v = np.asarray(xd_d, dtype=float)
        speed = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2 + (r * v[..., 2]) ** 2)[..., None]
        moving = speed >= PATH_MIN_SPEED
        back = -d * v / np.where(moving, speed, 1.0)
        step = np.where(moving, back, step)
        direction = np.where(moving, 1.0, direction)
    target = _shorten(model, x, lambda s: x + np.asarray(s)[..., None] * step, config)
    bad = ~np.isfinite(direction[..., 0])
    return ReactionTarget(
        np.where(bad[..., None], np.nan, target.goal), np.where(bad, 0.0, target.fraction)
    )


def _chain_joint_pose(model, x, chain, angles, dqa, dqp, keep):
    """The pose after chain ``chain``'s joints moved by ``dqa``, ``dqp`` from their
    ``angles`` at ``x`` (batched)."""
    L = model.packed.legs[chain]  # (..., ncol) per pose
    qa = np.take_along_axis(angles.qa, chain[..., None], -1)[..., 0] + dqa
    qp = np.take_along_axis(angles.qp, chain[..., None], -1)[..., 0] + dqp
    t1 = L[..., PSI] + qa
    t2 = t1 + qp
    C_new = np.stack(
        [
            L[..., BX] + L[..., L1] * np.cos(t1) + L[..., L2] * np.cos(t2),
            L[..., BY] + L[..., L1] * np.sin(t1) + L[..., L2] * np.sin(t2),
        ],
        -1,
    )
    b = np.stack([L[..., BPX], L[..., BPY]], -1)
    p0 = x[..., :2]
    if keep == "orientation":
        phi = x[..., 2]
    else:
        # the coupling point C_i is fixed by the chain: the platform turns about it so that
        # P stays as close as it can to where it was, on the circle |P - C_i| = |b_i|
        rb_old = _rot(b, x[..., 2])
        d_new = C_new - p0
        turn = np.arctan2(d_new[..., 1], d_new[..., 0]) - np.arctan2(
            rb_old[..., 1], rb_old[..., 0]
        )
        phi = x[..., 2] + (turn + np.pi) % (2.0 * np.pi) - np.pi
    p = C_new - _rot(b, phi)
    return np.concatenate([p, np.broadcast_to(phi, p.shape[:-1])[..., None]], -1)


def opening_target(
    model: RobotModel,
    x: np.ndarray,
    chain: np.ndarray | int,
    F_ext_hat: np.ndarray,
    config: ReactionConfig,
    J_x_qa: np.ndarray | None = None,
) -> ReactionTarget:
    """The structure opening of ``chain`` (0-based), in the configured variant.

    Parameters
    ----------
    model : RobotModel
        The robot's model.
    x : numpy.ndarray
        Current (estimated) poses, ``(..., 3)``.
    chain : int or numpy.ndarray
        The chain to open, per pose.
    F_ext_hat : numpy.ndarray
        Estimated external wrenches, ``(..., 3)`` (the sign of the external torque on the
        chain's motor, when the active joint moves).
    config : ReactionConfig
        ``opening_variant`` and its settings, and the reach limits.
    J_x_qa : numpy.ndarray, optional
        ``J_x,qa`` at ``x``, ``(..., 3, 3)``; computed when needed and not given.

    Returns
    -------
    ReactionTarget
        The goal and the share of the configured opening that is commanded.
    """
    x = np.asarray(x, dtype=float)
    chain = np.broadcast_to(np.asarray(chain, dtype=int), x.shape[:-1])
    if config.opening_variant == "platform_rotation":
        # d qp_j / d phi > 0: rotating by +dphi would close chain j, so rotate the other way
        grad = model.passive_angle_gradient(x)[..., 2]  # (..., 3 chains)
        dqp_dphi = np.take_along_axis(grad, chain[..., None], -1)[..., 0]
        dphi = -config.opening_angle * np.where(dqp_dphi >= 0.0, 1.0, -1.0)
        step = np.stack([np.zeros_like(dphi), np.zeros_like(dphi), dphi], -1)
        return _shorten(model, x, lambda s: x + np.asarray(s)[..., None] * step, config)
    dqa = np.zeros(x.shape[:-1])
    if config.opening_active_angle > 0.0:
        J = model.jacobian_x_qa(x) if J_x_qa is None else J_x_qa
        tau_ext = np.einsum("...ji,...j->...i", J, np.asarray(F_ext_hat, dtype=float))
        tau_i = np.take_along_axis(tau_ext, chain[..., None], -1)[..., 0]
        dqa = config.opening_active_angle * np.sign(tau_i)
    dqp = -config.opening_passive_angle
    keep = config.opening_keep
    angles = model.inverse_kinematics(x)  # once: every fraction starts from them
    return _shorten(
        model,
        x,
        lambda s: _chain_joint_pose(model, x, chain, angles, s * dqa, s * dqp, keep),
        config,
    )


def reaction_target(
    reaction: Reaction,
    model: RobotModel,
    x: np.ndarray,
    F_ext_hat: np.ndarray,
    config: ReactionConfig,
    J_x_qa: np.ndarray | None = None,
    xd_d: np.ndarray | None = None,
    x_onset: np.ndarray | None = None,
) -> ReactionTarget | None:
    """The target of a reaction that moves the robot; None for the others (zero-g, none).

    Parameters
    ----------
    reaction : Reaction
        The table entry.
    model, x, F_ext_hat, config, J_x_qa, xd_d, x_onset
        As for :func:`retraction_target` and :func:`opening_target`.

    Returns
    -------
    ReactionTarget or None
        The target.
    """
    if reaction.action == Action.RETRACTION:
        return retraction_target(model, x, F_ext_hat, config, J_x_qa, xd_d, x_onset)
    if reaction.action == Action.STRUCTURE_OPENING:
        return opening_target(model, x, reaction.chain, F_ext_hat, config, J_x_qa)
    return None
