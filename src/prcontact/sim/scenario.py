"""One simulated run: a motion of the robot, a body part placed so the contact happens.

A scenario is a point-to-point motion of the platform under impedance control and,
optionally, one body part placed from the planned motion so that it is met by the chosen
robot body (collision) or squeezed in the chosen chain's clamping wedge (clamping):

- collision: the body part stands in the path of a point of the target link (at a
  fraction ``s`` of its length) or of the platform's rim, touching it at the instant
  ``t_contact`` of the planned motion, on the side the point moves to; it is mounted
  softly, so it is pushed away (transient contact);
- clamping: a hand sits in the wedge between the active and the passive link of the
  chain, just off the active link, and the passive link meets it at ``t_contact``; the
  arm behind it holds it with a stiffer mount, so the closing links squeeze it
  (quasi-static). Motions that close a chain while its active joint stays put (see
  :func:`closing_direction`) make the textbook case: the passive link folds onto a hand
  resting at the active link.

A kinematic sweep of the planned motion checks that no other robot body meets the body
part first; a placement that cannot be made raises :class:`ScenarioError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prcontact.control.config import MotionLimits
from prcontact.control.reactions import REACTIONS, Action
from prcontact.control.trajectory import PointToPoint
from prcontact.errors import ConfigError, ScenarioError
from prcontact.robot.model import RobotModel
from prcontact.sim.config import BenchConfig
from prcontact.sim.mjcf import HumanBody, robot_geoms
from prcontact.tomlio import Table, read_toml

CONTACT_KINDS = ("collision", "clamping")
CLAMP_CLEARANCE = 0.002  # m between the hand and the active link when the passive link meets it


@dataclass(frozen=True)
class ContactSpec:
    """The contact a scenario provokes.

    Parameters
    ----------
    kind : str
        ``collision`` or ``clamping``.
    body_part : str
        ``hand``, ``lower_arm`` or ``upper_arm`` (clamping: a hand).
    target : str
        Collision: the robot body met, one of :func:`~prcontact.sim.mjcf.robot_geoms`
        (``leg2_passive``, ``platform``, ...). Clamping: the chain, ``leg1`` ... ``leg3``.
    s : float
        Collision with a link: where along it, as a fraction of its length from its
        proximal joint. Ignored otherwise.
    t_contact : float
        Fraction of the planned motion's duration at which the contact starts.
    """

    kind: str
    body_part: str
    target: str
    s: float = 0.6
    t_contact: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in CONTACT_KINDS:
            raise ScenarioError(f"contact kind '{self.kind}' must be one of {CONTACT_KINDS}")
        targets = robot_geoms() if self.kind == "collision" else ["leg1", "leg2", "leg3"]
        if self.target not in targets:
            raise ScenarioError(
                f"contact target '{self.target}' of a {self.kind} must be one of {targets}"
            )
        if not (0.0 < self.s < 1.0 and 0.0 < self.t_contact < 1.0):
            raise ScenarioError("contact s and t_contact must be in (0, 1)")

    @property
    def chain(self) -> int:
        """The clamped chain (0-based), -1 for a collision."""
        return int(self.target[3]) - 1 if self.kind == "clamping" else -1


MAX_SPEED = 1.5
"""The fastest platform motion of a scenario (m/s): SafePR's contacts (T-RO 2026)."""


@dataclass(frozen=True)
class Scenario:
    """One run: the motion, the controller stiffness and the contact.

    Parameters
    ----------
    name : str
        Unique name (it names the log and appears in errors).
    start, goal : tuple of float
        Start and target pose ``[x, y, phi]`` (m, m, rad).
    speed : float
        Largest translational speed of the motion (m/s), at most :data:`MAX_SPEED`.
    stiffness : tuple of float
        ``K_d`` diagonal for this run (N/m, N/m, N m/rad).
    acceleration : float or None
        Largest translational acceleration (m/s^2), with the jerk in the stack's ratio
        of jerk to acceleration; None keeps the stack's motion limits.
    duration : float
        Simulated time (s).
    contact : ContactSpec or None
        The provoked contact, or none (a contact-free run).
    seed : int
        Seed of the run's random draws (sensor noise, drive errors).
    """

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    speed: float = 0.3
    stiffness: tuple[float, float, float] = (2000.0, 2000.0, 85.0)
    acceleration: float | None = None
    duration: float = 2.0
    contact: ContactSpec | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not (0.0 < self.speed <= MAX_SPEED):
            raise ScenarioError(
                f"scenario {self.name}: speed = {self.speed} must be in (0, {MAX_SPEED}] m/s"
            )
        if self.acceleration is not None and not self.acceleration > 0.0:
            raise ScenarioError(f"scenario {self.name}: acceleration must be > 0 m/s^2")
        if not self.duration > 0.0:
            raise ScenarioError(f"scenario {self.name}: duration must be > 0")
        if not all(k > 0.0 for k in self.stiffness):
            raise ScenarioError(f"scenario {self.name}: stiffness must be > 0 on every axis")

    def motion_limits(self, base: MotionLimits) -> MotionLimits:
        """The stack's motion limits with this scenario's translational speed (and
        acceleration).

        Parameters
        ----------
        base : MotionLimits
            The stack's defaults.

        Returns
        -------
        MotionLimits
            With ``velocity[:2] = speed``; with an ``acceleration``, ``acceleration[:2]``
            and ``jerk[:2]`` scaled to it.
        """
        v, a, j = base.velocity, base.acceleration, base.jerk
        if self.acceleration is not None:
            scale = self.acceleration / a[0]
            a = (self.acceleration, a[1] * scale, a[2])
            j = (j[0] * scale, j[1] * scale, j[2])
        return MotionLimits((self.speed, self.speed, v[2]), a, j)


@dataclass(frozen=True)
class ReactionSpec:
    """A fixed reaction commanded after the first detection (for single runs and tests).

    Parameters
    ----------
    action : Action
        The reaction, ``Action.NONE`` to keep going.
    chain : int
        Chain of a structure opening (0-based).
    delay : float
        Time from the detection to the command (s).
    """

    action: Action = Action.NONE
    chain: int = -1
    delay: float = 0.0


# the user interface's names of the actions: none, and those of the table of reactions
ACTION_NAMES = {"none": Action.NONE} | {r.action.name.lower(): r.action for r in REACTIONS}


def parse_action(name: str) -> Action:
    """The :class:`Action` called ``name`` at the user interface.

    Parameters
    ----------
    name : str
        ``none``, ``retraction``, ``structure_opening`` or ``zero_g``.

    Returns
    -------
    Action
        The action.
    """
    if name not in ACTION_NAMES:
        raise ConfigError(f"unknown reaction '{name}'; choose one of: {', '.join(ACTION_NAMES)}")
    return ACTION_NAMES[name]


def load_scenario(path: str | Path) -> tuple[Scenario, ReactionSpec]:
    """Read one scenario (and an optional fixed reaction) from TOML.

    The file has ``name``, ``start_xy``, ``start_phi_deg``, ``goal_xy``, ``goal_phi_deg``
    and optionally ``speed``, ``acceleration``, ``stiffness``, ``duration``, ``seed``, a
    ``[contact]`` table
    (``kind``, ``body_part``, ``target``, ``s``, ``t_contact``) and a ``[reaction]`` table
    (``action``, ``chain`` counted from 1, ``delay_ms``); see ``configs/scenarios/``.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    Scenario
        The scenario.
    ReactionSpec
        The reaction after detection (``Action.NONE`` if the file has none).

    Raises
    ------
    ConfigError
        For an unknown, missing or mistyped key, naming it and the file.
    """
    path = Path(path)
    t = Table(read_toml(path), "", str(path))
    default = Scenario("", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    sx, sy = t.vector2("start_xy")
    gx, gy = t.vector2("goal_xy")
    contact = None
    ct = t.table("contact", required=False)
    if ct is not None:
        contact = ct.build(
            ContactSpec,
            kind=ct.string("kind"),
            body_part=ct.string("body_part"),
            target=ct.string("target"),
            s=ct.number("s", 0.6),
            t_contact=ct.number("t_contact", 0.5),
        )
        ct.finish()
    reaction = ReactionSpec()
    rt = t.table("reaction", required=False)
    if rt is not None:
        action = parse_action(rt.string("action"))
        chain = rt.integer("chain", 0) - 1
        if action == Action.STRUCTURE_OPENING and chain not in (0, 1, 2):
            raise rt.error("'reaction.chain' must be 1, 2 or 3 for a structure opening")
        reaction = ReactionSpec(action, chain, rt.number("delay_ms", 0.0) / 1e3)
        rt.finish()
    scenario = t.build(
        Scenario,
        name=t.string("name"),
        start=(sx, sy, math.radians(t.number("start_phi_deg", 0.0))),
        goal=(gx, gy, math.radians(t.number("goal_phi_deg", 0.0))),
        speed=t.number("speed", default.speed),
        stiffness=t.vector("stiffness", 3, default.stiffness),
        acceleration=t.number("acceleration") if "acceleration" in t.data else None,
        duration=t.number("duration", default.duration),
        contact=contact,
        seed=t.integer("seed", default.seed),
    )
    t.finish()
    return scenario, reaction


def closing_direction(model: RobotModel, x: np.ndarray, chain: int) -> np.ndarray:
    """Unit platform translation that closes ``chain``'s clamping angle with its active
    joint (to first order) at rest.

    Parameters
    ----------
    model : RobotModel
        Geometry of the robot.
    x : array_like
        Pose.
    chain : int
        The chain (0-based).

    Returns
    -------
    numpy.ndarray
        ``[dx, dy, 0]`` of unit length with ``d qa_chain = 0`` and ``d q_cl,chain < 0``.
    """
    J_qa = model.jacobian_qa_x(x)[chain, :2]
    d = np.array([-J_qa[1], J_qa[0]]) / np.linalg.norm(J_qa)
    if model.clamping_angle_gradient(x)[chain, :2] @ d > 0:
        d = -d
    return np.array([d[0], d[1], 0.0])


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) from the segments a-b (N, 2)."""
    ab = b - a
    t = np.clip(np.sum((points - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=-1)


def robot_clearance(
    model: RobotModel, bench: BenchConfig, x: np.ndarray, point: np.ndarray, radius: float
) -> np.ndarray:
    """Gap between a disc of ``radius`` at ``point`` and each robot body, over poses.

    Parameters
    ----------
    model : RobotModel
        Geometry of the robot.
    bench : BenchConfig
        Radii of the robot's bodies.
    x : numpy.ndarray
        Poses, (N, 3).
    point : numpy.ndarray
        Centre of the body part (2,).
    radius : float
        Its radius (m).

    Returns
    -------
    numpy.ndarray
        (N, 7): surface distance to each of :func:`robot_geoms` (negative: overlap).
    """
    geo = bench.geometry
    angles = model.inverse_kinematics(x)
    E = model.elbows(angles.qa)
    C = model.coupling_points(x)
    B = np.array([leg.base for leg in model.params.legs])
    p = np.broadcast_to(point, (len(x), 2))
    out = np.empty((len(x), 7))
    for i in range(3):
        out[:, 2 * i] = _segment_distance(p, np.broadcast_to(B[i], E[:, i].shape), E[:, i])
        out[:, 2 * i] -= geo.active_radius + radius
        out[:, 2 * i + 1] = _segment_distance(p, E[:, i], C[:, i]) - geo.passive_radius - radius
    out[:, 6] = np.linalg.norm(p - x[:, :2], axis=-1) - geo.platform_radius - radius
    return out


def planned_motion(scenario: Scenario, bench: BenchConfig, n: int = 800) -> np.ndarray:
    """Sample the reference motion of a scenario (what the robot will roughly follow).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    bench : BenchConfig
        For the stack's motion limits.
    n : int
        Number of samples.

    Returns
    -------
    numpy.ndarray
        Rows ``[t, x, y, phi, x', y', phi']``, (n, 7).
    """
    limits = scenario.motion_limits(bench.stack.motion)
    traj = PointToPoint(np.array(scenario.start), np.array(scenario.goal), limits)
    t = np.linspace(0.0, traj.duration, n)
    return np.column_stack([t, traj.sample_times(t)[:, :6]])


def place_body_part(
    scenario: Scenario, model: RobotModel, bench: BenchConfig
) -> tuple[HumanBody, float]:
    """Place the scenario's body part from its planned motion.

    Parameters
    ----------
    scenario : Scenario
        With a contact.
    model : RobotModel
        The plant's geometry (the bench places objects in the real world).
    bench : BenchConfig
        Body parts, radii, mounts.

    Returns
    -------
    HumanBody
        The placed body part.
    float
        Planned contact time (s after the motion starts).

    Raises
    ------
    ScenarioError
        If another robot body would meet the body part first, or the geometry fails.
    """
    spec = scenario.contact
    if spec is None:
        raise ScenarioError(f"scenario {scenario.name} has no contact to place")
    part = bench.body_parts.get(spec.body_part)
    path = planned_motion(scenario, bench)
    k = round(spec.t_contact * (len(path) - 1))
    t_c = float(path[k, 0])
    x_c, xd_c = path[k, 1:4], path[k, 4:7]
    angles = model.inverse_kinematics(x_c)
    E = model.elbows(angles.qa)
    C = model.coupling_points(x_c)
    geo = bench.geometry
    if spec.kind == "collision":
        target = robot_geoms().index(spec.target)
        J = model.jacobian_q_x(x_c)
        if spec.target == "platform":
            v = xd_c[:2]
            if np.linalg.norm(v) < 1e-6:
                raise ScenarioError(f"scenario {scenario.name}: the platform does not move")
            n = v / np.linalg.norm(v)
            point = x_c[:2] + (geo.platform_radius + part.radius) * n
        else:
            leg, link = divmod(target, 2)
            qd = J @ xd_c
            qa_d, qp_d = qd[3 * leg], qd[3 * leg + 1]
            B = np.array(model.params.legs[leg].base)
            a, b = (B, E[leg]) if link == 0 else (E[leg], C[leg])
            p = a + spec.s * (b - a)
            axis = (b - a) / np.linalg.norm(b - a)
            normal = np.array([-axis[1], axis[0]])
            # velocity of the point: rotation of the link about its proximal joint (+ that
            # joint's own motion for the passive link)
            w = qa_d if link == 0 else qa_d + qp_d
            v = w * np.array([-(p - a)[1], (p - a)[0]])
            if link == 1:
                r = E[leg] - B
                v += qa_d * np.array([-r[1], r[0]])
            vn = float(v @ normal)
            if abs(vn) < 0.2 * max(np.linalg.norm(v), 1e-9) or np.linalg.norm(v) < 1e-4:
                raise ScenarioError(
                    f"scenario {scenario.name}: {spec.target} slides along itself at the "
                    "contact instant; choose another instant, point or motion"
                )
            radius = geo.active_radius if link == 0 else geo.passive_radius
            point = p + math.copysign(radius + part.radius, vn) * normal
        stiffness = bench.contact.mount_stiffness
    else:
        target = 2 * spec.chain  # first geom of the chain, for the sweep check below
        leg = spec.chain
        B = np.array(model.params.legs[leg].base)
        u_a = (B - E[leg]) / np.linalg.norm(B - E[leg])
        u_p = (C[leg] - E[leg]) / np.linalg.norm(C[leg] - E[leg])
        # inward normals of the two links, and the point at the wanted distances from both:
        # CLAMP_CLEARANCE off the active link, touching the passive link at t_contact
        n_a = u_p - (u_p @ u_a) * u_a
        n_p = u_a - (u_a @ u_p) * u_p
        normals = np.array([n_a / np.linalg.norm(n_a), n_p / np.linalg.norm(n_p)])
        distances = np.array(
            [geo.active_radius + part.radius + CLAMP_CLEARANCE, geo.passive_radius + part.radius]
        )
        point = E[leg] + np.linalg.solve(normals, distances)
        stiffness = bench.contact.clamp_mount_stiffness
    # no robot body may touch the body part before the planned contact instant
    gaps = robot_clearance(model, bench, path[:k, 1:4], point, part.radius)
    early = gaps < -1e-4
    if early.any():
        when, geom = np.argwhere(early)[0]
        raise ScenarioError(
            f"scenario {scenario.name}: {robot_geoms()[geom]} would meet the {spec.body_part} "
            f"at t = {path[when, 0]:.3f} s, before the planned {spec.kind} at {t_c:.3f} s"
        )
    if spec.kind == "clamping":
        late = robot_clearance(model, bench, path[k:, 1:4], point, part.radius)
        if not (late[:, target] < 0).any() or not (late[:, target + 1] < 0).any():
            raise ScenarioError(
                f"scenario {scenario.name}: the motion does not close chain {leg + 1} on the "
                "hand after the contact instant; move so that its clamping angle decreases"
            )
    human = HumanBody(
        name=spec.body_part,
        part=spec.body_part,
        spec=part,
        position=(float(point[0]), float(point[1])),
        mount_stiffness=stiffness,
        mount_damping_ratio=bench.contact.mount_damping_ratio,
    )
    return human, t_c
