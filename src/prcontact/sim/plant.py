"""The simulated robot: MuJoCo plant, drives, sensors, ground truth and watchdogs.

One tick is ``measure()`` (MuJoCo's first half-step: positions, velocities, contacts of
the current state, then the sensor readings) followed by ``apply(tau_cmd)`` (the drives'
torque, the plant's extra friction, MuJoCo's second half-step, the ground truth of the
contacts that acted, the watchdogs). The robot-side stack runs in between and sees only
the :class:`~prcontact.control.stack.Measurement`.
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np
from numba import njit

from prcontact.control.interface import Measurement, seconds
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


@njit(cache=True)
def _contact_truth(
    efc_force,
    efc_type,
    address,
    geom,
    pos,
    human_of_geom,
    robot_of_geom,
    contact_type,
    masked,
    force,
    total,
    point,
    robot_geom,
    n_points,
):
    """Per body part: largest and summed contact-point force, its point and robot body;
    ``masked`` keeps only the human-robot contact rows of ``efc_force``."""
    masked[:] = 0.0
    force[:] = 0.0
    total[:] = 0.0
    robot_geom[:] = -1
    n_points[:] = 0
    for i in range(len(address)):
        g0, g1 = geom[i, 0], geom[i, 1]
        human = human_of_geom[g0] if human_of_geom[g0] >= 0 else human_of_geom[g1]
        robot = robot_of_geom[g1] if human_of_geom[g0] >= 0 else robot_of_geom[g0]
        a = address[i]
        if human < 0 or robot < 0 or efc_type[a] != contact_type:
            continue
        f = math.sqrt(efc_force[a] ** 2 + efc_force[a + 1] ** 2 + efc_force[a + 2] ** 2)
        for r in range(3):
            masked[a + r] = efc_force[a + r]
        total[human] += f
        n_points[human] += 1
        if f > force[human]:
            force[human] = f
            point[human, 0] = pos[i, 0]
            point[human, 1] = pos[i, 1]
            robot_geom[human] = robot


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
        # geom id -> index among the robot's bodies / among the body parts (-1: neither)
        self._robot_of_geom = np.full(m.ngeom, -1, dtype=np.int64)
        for i, g in enumerate(ROBOT_GEOMS):
            self._robot_of_geom[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)] = i
        self._human_of_geom = np.full(m.ngeom, -1, dtype=np.int64)
        for k, h in enumerate(self.humans):
            geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"human_{h.name}")
            self._human_of_geom[geom] = k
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
        self._qfrc_contact = np.zeros(m.nv)
        self._G = np.zeros((N_ROBOT_DOF, 3))
        self._G[6:, :] = np.eye(3)
        self.x_true = np.zeros(3)
        self.xd_true = np.zeros(3)
        self.F_ext_true = np.zeros(3)
        self._F_contact = np.zeros(3)
        self.external_wrench = np.zeros(3)
        self._platform_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
        nh = len(self.humans)
        self.contact_force = np.zeros(nh)
        self.contact_force_total = np.zeros(nh)
        self.contact_point = np.zeros((nh, 2))
        self.contact_geom = np.full(nh, -1, dtype=np.int64)
        self.contact_points = np.zeros(nh, dtype=np.int64)
        self._tick_ns = round(self.model.opt.timestep * 1e9)
        self._ns = 0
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
        self._ns = 0
        self.t = 0.0

    def fork(self) -> Plant:
        """An independent copy of the plant in its current state (MuJoCo data, drives,
        noise generator, truth), sharing the compiled model, for a what-if branch.

        Returns
        -------
        Plant
            Stepping it does not change this plant, and vice versa.
        """
        shared = (self.model, self.params, self.bench, self.kinematics, self.humans)
        return copy.deepcopy(self, {id(obj): obj for obj in shared})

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
        # a clock of integer nanoseconds, as a robot's (the time does not drift by rounding)
        self._ns += self._tick_ns
        self.t = seconds(self._ns)
        self._check_warnings()

    # --- truth and watchdogs -------------------------------------------------------------

    def _check_warnings(self) -> None:
        # MuJoCo resets the state (time included) when it meets a bad position, velocity
        # or acceleration, and only counts a warning: a run that went on would be garbage.
        # Comparing the clock is cheap; the warning counters are read only to say why.
        if abs(self.data.time - self.t) < 1e-9 and self.t > 0.0:
            return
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
        self.contact_force[:] = 0.0
        self.contact_force_total[:] = 0.0
        self.contact_geom[:] = -1
        self.contact_points[:] = 0
        self._had_contact = False

    def _record_contacts(self) -> None:
        """Contact forces of the step just taken (MuJoCo keeps them of the pre-step state).

        The force on the robot's joints is ``J_c^T f_c`` over the human-robot contact rows
        of the constraint; in platform coordinates ``F_ext = G^T (J_c^T f_c)`` with ``G``
        the map from the twist to the robot's nine joint rates (PLANT.md).
        """
        m, d = self.model, self.data
        contacts = d.contact
        masked = np.zeros(d.nefc)
        _contact_truth(
            d.efc_force,
            d.efc_type,
            contacts.efc_address,
            contacts.geom,
            contacts.pos,
            self._human_of_geom,
            self._robot_of_geom,
            int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC),
            masked,
            self.contact_force,
            self.contact_force_total,
            self.contact_point,
            self.contact_geom,
            self.contact_points,
        )
        self._had_contact = True
        if not self.contact_points.any():
            self._F_contact[:] = 0.0
            return
        rt = self._rt
        if rt.update_jacobians(self.x_true) != ModelStatus.OK:
            raise PlantError(f"scenario {self.name}: the plant pose {self.x_true} is singular")
        self._G[:6] = rt.G.reshape(6, 3)
        mujoco.mj_mulJacTVec(m, d, self._qfrc_contact, masked)
        np.dot(self._G.T, self._qfrc_contact[:N_ROBOT_DOF], out=self._F_contact)
