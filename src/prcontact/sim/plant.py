"""The simulated robot: MuJoCo plant, drives, sensors, ground truth and watchdogs.

One tick is ``measure()`` (MuJoCo's first half-step: positions, velocities, contacts of
the current state, then the sensor readings) followed by ``apply(tau_cmd)`` (the drives'
torque, the plant's extra friction, MuJoCo's second half-step, the ground truth of the
contacts that acted, the watchdogs). The robot-side stack runs in between and sees only
the :class:`~prcontact.control.stack.Measurement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from prcontact.control.stack import Measurement
from prcontact.errors import PrcontactError
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.robot.realtime import ModelStatus, RealtimeModel
from prcontact.sim.config import BenchConfig
from prcontact.sim.mjcf import HumanBody, build_model, robot_geoms

ROBOT_GEOMS = robot_geoms()
# MuJoCo dof order of the robot: [qa1, qp1, qa2, qp2, qa3, qp3, x, y, phi]
N_ROBOT_DOF = 9


_BAD_STATE_WARNINGS = (
    (mujoco.mjtWarning.mjWARN_BADQPOS, "bad joint position"),
    (mujoco.mjtWarning.mjWARN_BADQVEL, "bad joint velocity"),
    (mujoco.mjtWarning.mjWARN_BADQACC, "bad joint acceleration"),
)


class PlantError(PrcontactError):
    """The simulation left its valid range (loop gap, NaN, joint limit): the run is void."""


@dataclass
class ContactTruth:
    """Ground truth of one body part's contact with the robot over the last tick.

    Attributes
    ----------
    force : float
        Largest force at one contact point on the body part (N).
    total_force : float
        Sum of the force magnitudes over its contact points (N).
    point : numpy.ndarray
        Position of the largest contact point (m), (2,).
    robot_geom : int
        Index into :data:`ROBOT_GEOMS` of the robot body at that point, -1 without contact.
    n_points : int
        Number of contact points.
    """

    force: float = 0.0
    total_force: float = 0.0
    point: np.ndarray | None = None
    robot_geom: int = -1
    n_points: int = 0


@njit(cache=True)
def _drive_and_friction(
    tau_cmd,
    limit,
    kt_error,
    cog_amp,
    cog_n,
    cog_phase,
    qpos,
    qvel,
    stribeck_drop,
    stribeck_speed,
    noise,
    ctrl,
    qfrc_applied,
    tau_meas,
):
    """Applied motor torques (with torque-constant error and cogging), the measured ones
    (command plus current-sensor noise), and the plant's Stribeck decay of static friction."""
    for i in range(3):
        t = min(max(tau_cmd[i], -limit), limit)
        ctrl[i] = t * (1.0 + kt_error[i]) + cog_amp * math.sin(cog_n * qpos[2 * i] + cog_phase[i])
        tau_meas[i] = t + noise[i]
    for j in range(6):  # qa1, qp1, ..., qp3: friction drops from static to Coulomb with speed
        v = qvel[j]
        s = v / stribeck_speed
        qfrc_applied[j] = stribeck_drop[j] * (1.0 - math.exp(-s * s)) * math.copysign(1.0, v)


@njit(cache=True)
def _sense(qpos, qvel, site_xpos, tips, cps, res_a, res_p, lo, hi, qa, qp, x, xd, status):
    """Quantised encoders, true pose and twist; status = [loop gap (m), leg out of range]."""
    for i in range(3):
        qa[i] = round(qpos[2 * i] / res_a) * res_a
        qp[i] = round(qpos[2 * i + 1] / res_p) * res_p
        x[i] = qpos[6 + i]
        xd[i] = qvel[6 + i]
    gap = 0.0
    leg = -1.0
    for i in range(3):
        dx = site_xpos[tips[i], 0] - site_xpos[cps[i], 0]
        dy = site_xpos[tips[i], 1] - site_xpos[cps[i], 1]
        dz = site_xpos[tips[i], 2] - site_xpos[cps[i], 2]
        g = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not g <= gap:  # NaN propagates
            gap = g
        q = qpos[2 * i + 1]
        if leg < 0 and not lo <= q <= hi:
            leg = i
    status[0] = gap
    status[1] = leg


class Plant:
    """The true robot with human body parts, drives and sensors.

    Parameters
    ----------
    params : RobotParameters
        The plant's parameters (``plant`` set): the truth, different from the model.
    bench : BenchConfig
        Sensors, drives, friction, contacts, watchdogs.
    humans : list of HumanBody, optional
        Body parts in the workspace.
    name : str
        Scenario name, for error messages.
    seed : int, optional
        Seed of this run's random draws (default: the bench seed).
    """

    def __init__(
        self,
        params: RobotParameters,
        bench: BenchConfig,
        humans: list[HumanBody] | None = None,
        name: str = "scenario",
        seed: int | None = None,
    ) -> None:
        self.params = params
        self.bench = bench
        self.humans = list(humans or [])
        self.name = name
        self.model, self.xml = build_model(params, bench, self.humans)
        self.data = mujoco.MjData(self.model)
        self.kinematics = RobotModel(params)
        self._rt = RealtimeModel(params)
        m = self.model
        rng = np.random.default_rng(bench.seed if seed is None else seed)
        self._rng = rng
        drives = bench.drives
        self._kt_error = rng.uniform(
            -drives.torque_constant_error, drives.torque_constant_error, 3
        )
        self._cog_phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        drop = []
        for leg in params.legs:
            for f in (leg.friction_active, leg.friction_passive):
                drop.append((bench.friction.stiction_ratio - 1.0) * f.coulomb)
        self._stribeck_drop = np.array(drop)
        self._geom_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ROBOT_GEOMS]
        self._robot_geom_index = {g: i for i, g in enumerate(self._geom_ids)}
        self._human_geom_index = {
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"human_{h.name}"): k
            for k, h in enumerate(self.humans)
        }
        sites = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, j) for j in range(m.nsite)]
        self._tips = np.array([sites.index(f"tip{i}") for i in (1, 2, 3)])
        self._cps = np.array([sites.index(f"cp{i}") for i in (1, 2, 3)])
        self._elbow_range = np.radians(bench.geometry.elbow_limits_deg)
        self._tau_meas = np.zeros(3)
        self._qa_meas = np.zeros(3)
        self._qp_meas = np.zeros(3)
        self._status = np.zeros(2)
        self._noise = np.zeros((0, 3))
        self._noise_index = 0
        self._had_contact = False
        self._jacp = np.zeros((3, m.nv))
        self._force6 = np.zeros(6)
        self._G = np.zeros((N_ROBOT_DOF, 3))
        self._G[6:, :] = np.eye(3)
        self.x_true = np.zeros(3)
        self.xd_true = np.zeros(3)
        self.F_ext_true = np.zeros(3)
        self._F_contact = np.zeros(3)
        self.external_wrench = np.zeros(3)
        self._platform_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
        self.contacts = [ContactTruth() for _ in self.humans]
        self.t = 0.0
        self.loop_gap = 0.0

    # --- state ---------------------------------------------------------------------------

    def reset(self, x0: np.ndarray) -> None:
        """Place the robot at rest at pose ``x0`` (and every body part at its rest position).

        Parameters
        ----------
        x0 : array_like
            Platform pose ``[x, y, phi]``.
        """
        d = self.data
        mujoco.mj_resetData(self.model, d)
        angles = self.kinematics.inverse_kinematics(x0)
        d.qpos[0:6:2] = angles.qa
        d.qpos[1:6:2] = angles.qp
        d.qpos[6:9] = x0
        mujoco.mj_forward(self.model, d)
        self._tau_meas[:] = 0.0
        self._clear_contacts()
        self.t = 0.0

    # --- one tick --------------------------------------------------------------------------

    def measure(self) -> Measurement:
        """Start the tick: contacts and kinematics of the current state, sensor readings.

        Returns
        -------
        Measurement
            Quantised encoder angles and the torques measured over the last tick.

        Raises
        ------
        PlantError
            If a loop has opened, the state is NaN or a passive joint left its range.
        """
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        self._check_warnings()
        enc = self.bench.encoders
        _sense(
            d.qpos,
            d.qvel,
            d.site_xpos,
            self._tips,
            self._cps,
            enc.active_resolution,
            enc.passive_resolution,
            self._elbow_range[0],
            self._elbow_range[1],
            self._qa_meas,
            self._qp_meas,
            self.x_true,
            self.xd_true,
            self._status,
        )
        self._check_state()
        return Measurement(
            self.t, self._qa_meas.copy(), self._qp_meas.copy(), self._tau_meas.copy()
        )

    def apply(self, tau_cmd: np.ndarray) -> None:
        """Finish the tick: drive the motors with ``tau_cmd``, integrate, record the truth.

        Parameters
        ----------
        tau_cmd : numpy.ndarray
            Motor torque command of the stack (N m), (3,).

        Raises
        ------
        PlantError
            If the command is not finite or the simulation diverged.
        """
        m, d = self.model, self.data
        drives = self.bench.drives
        if not (
            math.isfinite(tau_cmd[0]) and math.isfinite(tau_cmd[1]) and math.isfinite(tau_cmd[2])
        ):
            raise PlantError(
                f"scenario {self.name}: non-finite torque command {list(tau_cmd)} at "
                f"t = {self.t:.3f} s"
            )
        if self._noise_index == len(self._noise):
            self._noise = self._rng.normal(0.0, drives.torque_noise, (1000, 3))
            self._noise_index = 0
        _drive_and_friction(
            tau_cmd,
            drives.torque_limit,
            self._kt_error,
            drives.cogging_amplitude,
            float(drives.cogging_periods),
            self._cog_phase,
            d.qpos,
            d.qvel,
            self._stribeck_drop,
            self.bench.friction.stribeck_speed,
            self._noise[self._noise_index],
            d.ctrl,
            d.qfrc_applied,
            self._tau_meas,
        )
        self._noise_index += 1
        wrench = self.external_wrench
        if wrench.any():
            # xfrc_applied acts at the body's centre of mass: move the wrench there from P
            r = d.xipos[self._platform_body, :2] - self.x_true[:2]
            d.xfrc_applied[self._platform_body, :2] = wrench[:2]
            d.xfrc_applied[self._platform_body, 5] = wrench[2] - (
                r[0] * wrench[1] - r[1] * wrench[0]
            )
        else:
            d.xfrc_applied[self._platform_body] = 0.0
        mujoco.mj_step2(m, d)
        if d.ncon:
            self._record_contacts()
        elif self._had_contact:
            self._clear_contacts()
        np.add(self._F_contact, wrench, out=self.F_ext_true)
        self.t += m.opt.timestep
        self._check_warnings()

    # --- truth and watchdogs -------------------------------------------------------------

    def _check_warnings(self) -> None:
        # MuJoCo resets the state when it meets a bad position, velocity or acceleration,
        # and only counts a warning: a run that went on from there would be garbage
        warning = self.data.warning
        for kind, what in _BAD_STATE_WARNINGS:
            if warning[kind].number:
                raise PlantError(
                    f"scenario {self.name}: the state became NaN or diverged ({what}) at "
                    f"t = {self.t:.3f} s"
                )

    def _check_state(self) -> None:
        gap, leg = self._status
        self.loop_gap = gap
        if not gap <= self.bench.watchdog.max_loop_gap:
            what = (
                "the state became NaN"
                if math.isnan(gap)
                else (
                    f"a kinematic loop opened by {gap * 1e3:.3f} mm "
                    f"(> {self.bench.watchdog.max_loop_gap * 1e3:.3f} mm)"
                )
            )
            raise PlantError(f"scenario {self.name}: {what} at t = {self.t:.3f} s")
        if leg >= 0:
            i = int(leg)
            lo, hi = np.degrees(self._elbow_range)
            qp = math.degrees(self.data.qpos[2 * i + 1])
            raise PlantError(
                f"scenario {self.name}: the elbow of leg {i + 1} hit its stop (qp = {qp:.1f} "
                f"deg, range {lo:.0f}-{hi:.0f} deg) at t = {self.t:.3f} s"
            )

    def set_external_wrench(self, F: np.ndarray) -> None:
        """Apply a wrench at ``P`` from the next tick on (a test force, not a body part).

        Parameters
        ----------
        F : array_like
            ``[F_x, F_y, M_z]`` in platform coordinates (N, N, N m); it adds to ``F_ext``.
        """
        self.external_wrench[:] = F

    def _clear_contacts(self) -> None:
        self._F_contact[:] = 0.0
        for c in self.contacts:
            c.force = c.total_force = 0.0
            c.robot_geom = -1
            c.n_points = 0
        self._had_contact = False

    def _record_contacts(self) -> None:
        """Contact forces of the step just taken (MuJoCo keeps them of the pre-step state)."""
        m, d = self.model, self.data
        self._clear_contacts()
        self._had_contact = True
        rt = self._rt
        if rt.update_jacobians(self.x_true) != ModelStatus.OK:
            raise PlantError(f"scenario {self.name}: the plant pose {self.x_true} is singular")
        self._G[:6] = rt.G.reshape(6, 3)
        for i in range(d.ncon):
            con = d.contact[i]
            g0, g1 = int(con.geom[0]), int(con.geom[1])
            if g0 in self._human_geom_index:
                human, robot, sign = self._human_geom_index[g0], g1, 1.0
            else:
                human, robot, sign = self._human_geom_index[g1], g0, -1.0
            mujoco.mj_contactForce(m, d, i, self._force6)
            # the force of geom 0 on geom 1, in the contact frame (rows: normal, tangents)
            f_world = con.frame.reshape(3, 3).T @ self._force6[:3]
            f_robot = sign * f_world
            mujoco.mj_jac(m, d, self._jacp, None, con.pos, m.geom_bodyid[robot])
            tau = self._jacp[:, :N_ROBOT_DOF].T @ f_robot
            self._F_contact += self._G.T @ tau
            magnitude = float(np.linalg.norm(f_world))
            truth = self.contacts[human]
            truth.total_force += magnitude
            truth.n_points += 1
            if magnitude > truth.force:
                truth.force = magnitude
                truth.point = con.pos[:2].copy()
                truth.robot_geom = self._robot_geom_index[robot]
