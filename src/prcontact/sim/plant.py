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
from dataclasses import replace

import mujoco
import numpy as np

from prcontact.control.interface import Measurement, seconds
from prcontact.control.stack import RobotStack
from prcontact.errors import ConfigError, PlantError
from prcontact.robot.buffers import as_vector, bind, copy_with_views
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters
from prcontact.robot.realtime import RealtimeModel
from prcontact.sim.config import BenchConfig, ImuConfig
from prcontact.sim.kernels import (
    APPLY_NOT_FINITE,
    APPLY_SINGULAR,
    APPLY_TOO_MANY,
    CLOCK_DRAW,
    CLOCK_HARD,
    CLOCK_JUMPED,
    CLOCK_NS,
    CLOCK_SIZE,
    CLOCK_STATUS,
    CLOCK_TICK,
    CLOCK_TOUCHED,
    CLOCK_TRUTH,
    CLOCK_WATCH,
    CLOCK_WHY,
    CONTACT_SLOTS,
    IMU_RING,
    NEEDS_NOISE,
    NOISE_COLUMNS,
    NOISE_DRAWS,
    NOT_FINITE,
    SINGULAR_TRUTH,
    STATE,
    STATE_INVALID,
    STATE_SIZE,
    TOO_MANY_POINTS,
    closed_loop_ticks,
    plant_apply,
    plant_measure,
)
from prcontact.sim.mjcf import HumanBody, build_model, robot_geoms
from prcontact.sim.native import MJ_STEP1, MJ_STEP2

ROBOT_GEOMS = robot_geoms()
# the recorder's matrices of a run_with that logs nothing
_NO_LOG = (np.zeros((0, 1)), np.zeros((0, 5)), np.zeros((0, 8), dtype=np.int64))
# MuJoCo dof order of the robot: [qa1, qp1, qa2, qp2, qa3, qp3, x, y, phi]
N_ROBOT_DOF = 9
_BAD_STATE_WARNINGS = (
    (mujoco.mjtWarning.mjWARN_BADQPOS, "bad joint position"),
    (mujoco.mjtWarning.mjWARN_BADQVEL, "bad joint velocity"),
    (mujoco.mjtWarning.mjWARN_BADQACC, "bad joint acceleration"),
)


class Plant:
    """The true robot with human body parts, drives and sensors.

    Parameters
    ----------
    params : RobotParameters
        The plant's parameters (``plant`` set): the truth, different from the model. The
        run draws its own dynamics, drives and friction around them
        (:class:`~prcontact.sim.config.RandomizationConfig`).
    bench : BenchConfig
        Sensors, drives, friction, contacts, watchdogs.
    humans : list of HumanBody, optional
        Body parts in the workspace.
    name : str
        Scenario name, for error messages.
    seed : int, optional
        Seed of this run's random draws (default: the bench seed).

    Attributes
    ----------
    params : RobotParameters
        This run's robot, drawn around ``params``.
    bench : BenchConfig
        This run's bench, its drives and friction drawn around ``bench``'s.
    x_true, xd_true : numpy.ndarray
        True platform pose and twist at the last measurement.
    F_ext_true : numpy.ndarray
        True external wrench at ``P`` of the last tick, in platform coordinates.
    contact_force, contact_force_total, contact_point, contact_geom, contact_points
        Per body part: the largest and the summed contact-point force (N), the point of
        the largest (m), the index in :data:`ROBOT_GEOMS` of the robot body it touches and
        the number of contact points, over the last tick.
    """

    def __init__(
        self,
        params: RobotParameters,
        bench: BenchConfig,
        humans: list[HumanBody] | None = None,
        name: str = "scenario",
        seed: int | None = None,
    ) -> None:
        # this run's robot: the plant set's dynamics, drives and friction drawn around it
        seed = bench.seed if seed is None else seed
        params, bench = bench.randomization.draw(params, bench, seed)
        # the IMU's draws have a stream of their own: a bench with or without one draws
        # the same robot, drives and torque noise
        imu_rng = np.random.default_rng([seed, 2])
        bench = replace(bench, imu=bench.imu.draw(imu_rng))
        self.params = params
        self.bench = bench
        self.humans = list(humans or [])
        self.name = name
        self.model, self.xml = build_model(params, bench, self.humans)
        self.data = mujoco.MjData(self.model)
        # the MuJoCo data of released forks, for the next fork of this plant or of its
        # forks: a fresh MjData costs about 0.5 ms (its arena), a copy into one 5 us
        self._spare_data: list[mujoco.MjData] = []
        self.kinematics = RobotModel(params)
        self._rt = RealtimeModel(params)
        m = self.model
        self._state = np.zeros(STATE_SIZE)
        bind(self, self._state, STATE)
        rng = np.random.default_rng(seed)
        self._rng = rng
        drives, enc = bench.drives, bench.encoders
        elbow_range = np.radians(bench.geometry.elbow_limits_deg)
        self._sensing[:] = [
            enc.active_resolution,
            enc.passive_resolution,
            *elbow_range,
            bench.watchdog.max_loop_gap,
        ]
        kt_error = rng.uniform(-drives.torque_constant_error, drives.torque_constant_error, 3)
        cog_phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        drop = []
        for leg in params.legs:
            for f in (leg.friction_active, leg.friction_passive):
                drop.append((bench.friction.stiction_ratio - 1.0) * f.coulomb)
        self._drive[:] = [
            drives.torque_limit,
            drives.cogging_amplitude,
            float(drives.cogging_periods),
            bench.friction.stribeck_speed,
            *kt_error,
            *cog_phase,
            *drop,
        ]
        # the joint of each robot dof that moves each robot geom (-1: it does not), for the
        # contact wrench: the dofs of the geom's body and of its ancestors
        self._robot_dofs = np.full((len(ROBOT_GEOMS), N_ROBOT_DOF), -1, dtype=np.int64)
        for i, g in enumerate(ROBOT_GEOMS):
            body = m.geom_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)]
            while body:
                for dof in range(m.body_dofadr[body], m.body_dofadr[body] + m.body_dofnum[body]):
                    self._robot_dofs[i, dof] = m.dof_jntid[dof]
                body = m.body_parentid[body]
        sites = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, j) for j in range(m.nsite)]
        self._sites = np.array(
            [sites.index(f"tip{i}") for i in (1, 2, 3)]
            + [sites.index(f"cp{i}") for i in (1, 2, 3)]
        )
        self._imu_rng = imu_rng
        self._start_imu(bench.imu)
        self._noise = np.zeros((NOISE_DRAWS, NOISE_COLUMNS))
        self._clock = np.zeros(CLOCK_SIZE, dtype=np.int64)
        self._clock[CLOCK_TICK] = round(self.model.opt.timestep * 1e9)
        self._clock[CLOCK_DRAW] = NOISE_DRAWS  # drawn at the first tick
        self._clock[CLOCK_TRUTH] = 1
        self._wrench_on = False
        self._platform_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
        nh = len(self.humans)
        self.contact_force = np.zeros(nh)
        self.contact_force_total = np.zeros(nh)
        self.contact_point = np.zeros((nh, 2))
        self._which = np.zeros(2 * nh, dtype=np.int64)  # contact_geom, then contact_points
        self.contact_geom = self._which[:nh]
        self.contact_points = self._which[nh:]
        self.contact_geom[:] = -1
        self.t = 0.0
        self._bind_arguments()

    def _bind_arguments(self) -> None:
        # The kernels' arguments: views of MjData's own buffer (fixed for its lifetime; the
        # contact and constraint arrays live in its arena and move from step to step) and
        # of the plant's buffers, bound once per plant (a fork binds its own).
        m, d = self.model, self.data
        mj = np.array([MJ_STEP1, MJ_STEP2, m._address, d._address], dtype=np.int64)
        L, _, settings, buffer, info = self._rt.kernel_arrays
        self._measure_arguments = (mj, d.qpos, d.qvel, d.site_xpos, self._sites, self._state)
        self._apply_arguments = (
            *(mj, d.qpos, d.qvel, self._noise, self._clock, d.ctrl, d.qfrc_applied),
            *(self._state, d.sensordata, len(ROBOT_GEOMS), self.contact_force),
            *(self.contact_force_total, self.contact_point, self._which),
            *(self._robot_dofs, L, settings, buffer, info),
            *(m.jnt_type, d.xanchor, d.xaxis),
        )
        self._ticks_arguments = (
            *self._measure_arguments,
            *self._apply_arguments[3:7],
            *self._apply_arguments[8:],
        )

    @property
    def true_wrench(self) -> bool:
        """Whether the plant computes ``F_ext_true`` each tick (True). A what-if branch
        scored by its contact forces alone turns it off; ``F_ext_true`` then stays that of
        the tick before while a body part touches."""
        return bool(self._clock[CLOCK_TRUTH])

    @true_wrench.setter
    def true_wrench(self, on: bool) -> None:
        self._clock[CLOCK_TRUTH] = int(on)

    @property
    def touched(self) -> bool:
        """Whether a body part touched the robot on a tick since the last :meth:`reset`."""
        return bool(self._clock[CLOCK_TOUCHED])

    @property
    def loop_gap(self) -> float:
        """Largest gap of the three kinematic loops at the last measurement (m)."""
        return float(self._loop_gap[0])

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
        self._measured[:3] = 0.0
        self._clear_contacts()
        self._clock[CLOCK_NS] = 0
        self._clock[CLOCK_TOUCHED] = 0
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
        memo = {id(obj): obj for obj in (*shared, self._spare_data)}
        if self._spare_data:
            data = self._spare_data.pop()
            mujoco.mj_copyData(data, self.model, self.data)
            memo[id(self.data)] = data
        return copy.deepcopy(self, memo)

    def release(self) -> None:
        """Hand this plant's MuJoCo data to the next :meth:`fork` (a finished what-if
        branch); the plant cannot step after it."""
        self._spare_data.append(self.data)
        self.data = None
        self._measure_arguments = self._apply_arguments = self._ticks_arguments = ()

    def __deepcopy__(self, memo: dict) -> Plant:
        for bound in (self._measure_arguments, self._apply_arguments, self._ticks_arguments):
            memo[id(bound)] = ()  # views of this plant's MjData: the copy binds its own
        memo[id(self._which)] = which = self._which.copy()
        memo[id(self.contact_geom)] = which[: len(self.humans)]
        memo[id(self.contact_points)] = which[len(self.humans) :]
        new = copy_with_views(self, memo, {"_state": STATE})
        new._bind_arguments()
        return new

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
        status = plant_measure(*self._measure_arguments)
        if not (self.t > 0.0 and abs(self.data.time - self.t) < 1e-9):
            self._check_warnings()
        if status:
            self._raise_for_state(status)
        return self.measurement()

    def measurement(self) -> Measurement:
        """The last measurement (a copy).

        Returns
        -------
        Measurement
            What :meth:`measure` returned.
        """
        v = self._measured.copy()
        imu = self._imu.copy() if self.bench.imu.enabled else None
        return Measurement(self.t, v[3:6], v[6:9], v[:3], imu)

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
        if self._clock[CLOCK_DRAW] == NOISE_DRAWS:
            self._draw_noise()
        if self._wrench_on:
            # xfrc_applied acts at the body's centre of mass: move the wrench there from P
            d, wrench = self.data, self.external_wrench
            r = d.xipos[self._platform_body, :2] - self.x_true[:2]
            d.xfrc_applied[self._platform_body, :2] = wrench[:2]
            d.xfrc_applied[self._platform_body, 5] = wrench[2] - (
                r[0] * wrench[1] - r[1] * wrench[0]
            )
        touching = plant_apply(as_vector(tau_cmd, "tau_cmd"), *self._apply_arguments)
        if touching == APPLY_NOT_FINITE:
            raise PlantError(
                f"scenario {self.name}: non-finite torque command {list(tau_cmd)} at "
                f"t = {self.t:.3f} s"
            )
        self.after_ticks(touching)

    def after_ticks(self, touching: int) -> None:
        """The watchdogs and the truth after MuJoCo's second half-step (Python's part of
        :meth:`apply`, also after the compiled ticks of the closed loop).

        Parameters
        ----------
        touching : int
            What :func:`~prcontact.sim.kernels.plant_apply` returned for the last tick:
            its contact points, or a fault.

        Raises
        ------
        PlantError
            If the simulation diverged, a pair touched in too many points, or the true
            wrench met a singular pose.
        """
        # a clock of integer nanoseconds, as a robot's (the time does not drift by rounding)
        self.t = seconds(int(self._clock[CLOCK_NS]))
        if abs(self.data.time - self.t) >= 1e-9:
            self._check_warnings()
        if touching == APPLY_TOO_MANY:
            raise PlantError(
                f"scenario {self.name}: a body part touches a robot body in more than "
                f"{CONTACT_SLOTS} points at t = {self.t:.3f} s (the contact sensors' slots)"
            )
        if touching == APPLY_SINGULAR:
            raise PlantError(f"scenario {self.name}: the plant pose {self.x_true} is singular")

    def run_with(
        self,
        stack: RobotStack,
        n: int,
        contact_force: np.ndarray,
        log: tuple = (),
        until_detected: bool = False,
    ) -> tuple[int, int]:
        """Run up to ``n`` ticks of this plant and ``stack`` in one compiled call, as
        :meth:`measure`, ``stack.step`` and :meth:`apply` would, while no tick changes the
        stack's mode (:attr:`RobotStack.steady <prcontact.control.stack.RobotStack.steady>`
        before the call). Without a ``log`` the truth of the ticks between is not kept:
        ``F_ext_true`` is that of the last one.

        Parameters
        ----------
        stack : RobotStack
            The stack in the loop, steady.
        n : int
            Most ticks to run.
        contact_force : numpy.ndarray
            Gets the largest contact force of the first body part after each tick (N).
        log : tuple, optional
            ``(recorder, first row, contact kind, chain, ISO limit)``: each tick into the
            recorder's row, as :meth:`Recorder.record
            <prcontact.sim.recording.Recorder.record>` writes it.
        until_detected : bool
            Stop after the first tick that detects a contact once a body part touched
            (:attr:`touched`).

        Returns
        -------
        done : int
            Ticks done.
        why : int
            Why it stopped (:mod:`prcontact.sim.kernels`): ``RAN_ALL``; ``DETECTED``;
            ``NEEDS_PYTHON`` if tick ``done`` is measured and stepped by the stack's
            compiled tick, which left it to ``stack.after_tick`` (a change of mode); or a
            fault, which :meth:`raise_for` raises.
        """
        if self._wrench_on:
            raise ValueError("run_with needs the external wrench off: step tick by tick")
        if log:
            recorder, k0, *event = log
            matrices = (recorder.floats, recorder.contact, recorder.int_matrix)
        else:
            matrices, k0, event = _NO_LOG, 0, (0, -1, 1.0)
        clock = self._clock
        clock[CLOCK_HARD] = 0
        clock[CLOCK_WATCH] = int(until_detected)
        done = 0
        while True:
            if clock[CLOCK_DRAW] == NOISE_DRAWS:
                self._draw_noise()
            ran = closed_loop_ticks(
                *self._ticks_arguments,
                *stack.tick_arguments(),
                *(n - done, contact_force[done:], *matrices, k0 + done, *event),
            )
            done += ran
            if ran:
                self.after_ticks(int(self._which[len(self.humans) :].sum()))
            if clock[CLOCK_WHY] != NEEDS_NOISE:
                return done, int(clock[CLOCK_WHY])

    @property
    def hard_limit_seen(self) -> bool:
        """Whether the stack's hard limit triggered on a tick of the last :meth:`run_with`."""
        return bool(self._clock[CLOCK_HARD])

    def raise_for(self, why: int) -> None:
        """Raise the :class:`PlantError` of a fault that :meth:`run_with` reported.

        Parameters
        ----------
        why : int
            What :meth:`run_with` returned.

        Raises
        ------
        PlantError
            If ``why`` is a fault.
        """
        if why == STATE_INVALID:
            self._raise_for_state(int(self._clock[CLOCK_STATUS]))
        if why == CLOCK_JUMPED:
            self._check_warnings()
            raise PlantError(f"scenario {self.name}: MuJoCo reset the state at t = {self.t:.3f} s")
        if why == NOT_FINITE:
            raise PlantError(
                f"scenario {self.name}: non-finite torque command at t = {self.t:.3f} s"
            )
        if why == TOO_MANY_POINTS:
            self.after_ticks(APPLY_TOO_MANY)
        if why == SINGULAR_TRUTH:
            self.after_ticks(APPLY_SINGULAR)

    def _start_imu(self, imu: ImuConfig) -> None:
        """The IMU's model for its kernel (``sim.kernels.IMU_MODEL_FIELDS``): this run's
        sensitivity and initial bias, and its first sample, at rest."""
        if not imu.enabled:
            self._imu[:] = np.nan
            return
        m, rng = self.model, self._imu_rng
        delay = round(imu.delay / m.opt.timestep)
        if delay >= IMU_RING:
            raise ConfigError(
                f"imu.delay = {imu.delay} s is {delay} ticks; at most {IMU_RING - 1} are simulated"
            )
        adr = [
            m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)]
            for name in ("imu_accelerometer", "imu_gyroscope")
        ]
        lsb = [2.0 * r / 2.0**imu.bits for r in (imu.accelerometer_range, imu.gyroscope_range)]
        sensitivity = 1.0 + rng.uniform(-1.0, 1.0, 3) * imu.sensitivity_error
        self._imu_model[:] = [
            *(1.0, *adr, *lsb, imu.accelerometer_range, imu.gyroscope_range, delay, 0.0),
            *sensitivity,
        ]
        offset = np.array([imu.accelerometer_offset] * 2 + [imu.gyroscope_offset])
        self._imu_bias[:] = rng.uniform(-1.0, 1.0, 3) * offset
        limit = np.array([imu.accelerometer_range] * 2 + [imu.gyroscope_range])
        step = np.repeat(lsb, [2, 1])
        at_rest = np.clip(np.round(self._imu_bias / step) * step, -limit, limit)
        self._imu_ring[:] = at_rest
        self._imu[:] = at_rest

    def _draw_noise(self) -> None:
        self._noise[:, :3] = self._rng.normal(
            0.0, self.bench.drives.torque_noise, (NOISE_DRAWS, 3)
        )
        imu = self.bench.imu
        if imu.enabled:
            a, g = imu.sample_noise()
            walk = np.array([imu.accelerometer_bias_walk] * 2 + [imu.gyroscope_bias_walk])
            self._noise[:, 3:6] = self._imu_rng.normal(0.0, 1.0, (NOISE_DRAWS, 3)) * [a, a, g]
            self._noise[:, 6:9] = self._imu_rng.normal(0.0, 1.0, (NOISE_DRAWS, 3)) * (
                walk * math.sqrt(self.model.opt.timestep)
            )
        self._clock[CLOCK_DRAW] = 0

    # --- truth and watchdogs -------------------------------------------------------------

    def _check_warnings(self) -> None:
        # MuJoCo resets the state (time included) when it meets a bad position, velocity
        # or acceleration, and only counts a warning: a run that went on would be garbage.
        # The callers compare the clock (cheap); the warning counters are read only to say why.
        warning = self.data.warning
        for kind, what in _BAD_STATE_WARNINGS:
            if warning[kind].number:
                raise PlantError(
                    f"scenario {self.name}: the state became NaN or diverged ({what}) at "
                    f"t = {self.t:.3f} s"
                )

    def _raise_for_state(self, status: int) -> None:
        gap = self.loop_gap
        if status == 1:
            what = (
                "the state became NaN"
                if math.isnan(gap)
                else (
                    f"a kinematic loop opened by {gap * 1e3:.3f} mm "
                    f"(> {self.bench.watchdog.max_loop_gap * 1e3:.3f} mm)"
                )
            )
            raise PlantError(f"scenario {self.name}: {what} at t = {self.t:.3f} s")
        i = status - 2
        lo, hi = self.bench.geometry.elbow_limits_deg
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
        self._wrench_on = bool(self.external_wrench.any())
        if not self._wrench_on:
            self.data.xfrc_applied[self._platform_body] = 0.0
        np.add(self._F_contact, self.external_wrench, out=self.F_ext_true)

    def _clear_contacts(self) -> None:
        self._F_contact[:] = 0.0
        self.F_ext_true[:] = self.external_wrench
        self.contact_force[:] = 0.0
        self.contact_force_total[:] = 0.0
        self.contact_geom[:] = -1
        self.contact_points[:] = 0
