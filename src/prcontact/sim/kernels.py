"""The plant's compiled kernels: sensors, drives, MuJoCo's half-steps, contact truth, and
whole ticks of the closed loop (plant and stack) in one call.

They are built ahead of time with the robot side's kernels (:mod:`prcontact.compiled`),
so a campaign worker calls the same extension as the robot side. They call MuJoCo's C
functions ``mj_step1`` and ``mj_step2`` by address (:func:`call_model_data`): through
the Python bindings each call costs about 1.5 us (argument conversion and a release of
the GIL), as much as all the plant's own work around a 4 us half-step. The addresses are
arguments, never baked in, so the build and numba's cache hold across processes; the
plant passes those of the library the ``mujoco`` package ships (:mod:`prcontact.sim.native`).

MuJoCo reports a fatal error by a C++ exception that only its bindings catch: inside a
kernel it would abort the process. ``mj_step1`` and ``mj_step2`` raise one only when the
arena is too small, which the plant's few contact pairs never reach.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from prcontact.compiled import kernel
from prcontact.control.kernels import (
    FLAG_CONTACT,
    FLAG_HARD,
    STACK_F_HAT,
    STACK_TAU,
    STACK_TICK_TYPES,
    STACK_X_D,
    stack_tick,
)
from prcontact.robot.buffers import offsets
from prcontact.robot.realtime import AT_G, AT_X, AT_XD, jacobians_on_buffer

# Each contact pair has a contact sensor of this many slots of (found, force in the
# contact frame, point, normal, first tangent): the plant reads its contact truth from
# sensordata, which stays put, not from the arena. Two capsules touch in at most two
# points; the plant raises if a pair ever finds more.
CONTACT_SLOTS = 4
CONTACT_SLOT_SIZE = 13
_MJ_SLIDE = 2  # mjtJoint's mjJNT_SLIDE (the robot's other joints are hinges)

IMU_RING = 16  # most samples an IMU's output lags its reading by
# the plant's state and constants, one float buffer (the kernels take few arguments)
STATE = (
    ("_measured", (9,)),  # tau_a, qa, qp of the Measurement
    ("x_true", (3,)),
    ("xd_true", (3,)),
    ("_loop_gap", (1,)),
    ("F_ext_true", (3,)),
    ("_F_contact", (3,)),
    ("external_wrench", (3,)),
    ("_q_contact", (9,)),  # the contact forces on the robot's nine joints
    ("_sensing", (5,)),  # encoder resolutions, elbow range, largest loop gap
    ("_drive", (16,)),  # torque limit, cogging amplitude and periods, Stribeck speed,
    # torque-constant errors, cogging phases, Stribeck drop of each of the six joints
    ("_imu", (3,)),  # the IMU's sample of the Measurement (NaN without one)
    ("_imu_bias", (3,)),
    ("_imu_ring", (IMU_RING, 3)),  # its samples in the order they come out
    ("_imu_model", (12,)),  # see _sample_imu
)
STATE_SIZE = offsets(STATE)[-1]
IMU_MODEL_FIELDS = (
    "enabled",
    "accelerometer",  # where its reading starts in sensordata
    "gyroscope",
    "accelerometer_lsb",
    "gyroscope_lsb",
    "accelerometer_range",
    "gyroscope_range",
    "delay",  # samples between the reading and its output
    "ring_position",
    "sensitivity_x",
    "sensitivity_y",
    "sensitivity_omega",
)
_AT = dict(zip([name for name, _ in STATE], offsets(STATE), strict=False))
_TAU, _QA, _QP = _AT["_measured"], _AT["_measured"] + 3, _AT["_measured"] + 6
_X, _XD, _GAP = _AT["x_true"], _AT["xd_true"], _AT["_loop_gap"]
_F_TRUE, _F_CONTACT, _WRENCH = _AT["F_ext_true"], _AT["_F_contact"], _AT["external_wrench"]
_Q_CONTACT = _AT["_q_contact"]
_SENSING, _DRIVE = _AT["_sensing"], _AT["_drive"]
_IMU, _IMU_BIAS, _IMU_RING, _IMU_MODEL = (
    _AT[k] for k in ("_imu", "_imu_bias", "_imu_ring", "_imu_model")
)

# the plant's integer state: its clock (ns), the tick (ns), the next noise draw; what
# closed_loop_ticks reports: why it stopped, whether the hard limit triggered; whether
# the plant computes F_ext_true (CLOCK_TRUTH); whether a body part touched since the
# last reset, and whether closed_loop_ticks stops at a detection after that (CLOCK_WATCH)
CLOCK_NS, CLOCK_TICK, CLOCK_DRAW, CLOCK_WHY, CLOCK_STATUS, CLOCK_HARD = range(6)
CLOCK_TRUTH, CLOCK_TOUCHED, CLOCK_WATCH, CLOCK_SIZE = range(6, 10)
NOISE_DRAWS = 1000  # noise drawn per block: the current sensors', then the IMU's (NOISE_COLUMNS)
# the columns of a noise block: the three current sensors, the IMU's white noise and its
# biases' random-walk steps (accelerometer x, y, gyroscope)
NOISE_COLUMNS = 9
# why closed_loop_ticks stopped
RAN_ALL, NEEDS_PYTHON, NEEDS_NOISE, STATE_INVALID, CLOCK_JUMPED, NOT_FINITE = range(6)
TOO_MANY_POINTS, SINGULAR_TRUTH, DETECTED = range(6, 9)
# what plant_apply returns besides the number of contact points
APPLY_TOO_MANY, APPLY_NOT_FINITE, APPLY_SINGULAR = -1, -2, -3


@intrinsic
def call_model_data(typingctx, function, model, data):
    """In a kernel: call ``void function(const mjModel*, mjData*)``; all three are
    addresses (``MjModel._address``, ``MjData._address``)."""
    signature = types.void(types.intp, types.intp, types.intp)

    def codegen(context, builder, sig, args):
        f, m, d = args
        pointer = ir.IntType(8).as_pointer()
        callee_type = ir.FunctionType(ir.VoidType(), [pointer, pointer])
        callee = builder.inttoptr(f, callee_type.as_pointer())
        builder.call(callee, [builder.inttoptr(m, pointer), builder.inttoptr(d, pointer)])
        return context.get_dummy_value()

    return signature, codegen


@kernel()
def _sense(qpos, qvel, site_xpos, sites, state):
    """Quantised encoders, true pose, twist and loop gap into the state. ``sites`` are
    the tip sites, then the coupling points. Returns 0, 1 if the loop gap is NaN or too
    large, 2 + i if the elbow of leg i left its range."""
    s = _SENSING
    res_a, res_p, lo, hi = state[s], state[s + 1], state[s + 2], state[s + 3]
    for i in range(3):
        state[_QA + i] = round(qpos[2 * i] / res_a) * res_a
        state[_QP + i] = round(qpos[2 * i + 1] / res_p) * res_p
        state[_X + i] = qpos[6 + i]
        state[_XD + i] = qvel[6 + i]
    gap = 0.0
    for i in range(3):
        tip, cp = sites[i], sites[3 + i]
        dx = site_xpos[tip, 0] - site_xpos[cp, 0]
        dy = site_xpos[tip, 1] - site_xpos[cp, 1]
        dz = site_xpos[tip, 2] - site_xpos[cp, 2]
        g = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not g <= gap:  # NaN propagates
            gap = g
    state[_GAP] = gap
    if not gap <= state[s + 4]:
        return 1
    for i in range(3):
        if not lo <= qpos[2 * i + 1] <= hi:
            return 2 + i
    return 0


@kernel()
def _sample_imu(sensordata, noise, state):
    """The IMU's sample of this step's MuJoCo accelerometer and gyroscope (after the
    second half-step): the sensor's axis sensitivity, its bias (one random-walk step),
    white noise, quantisation and range, out through its delay into ``_imu``."""
    g = _IMU_MODEL
    if state[g] == 0.0:
        return
    a, w = int(state[g + 1]), int(state[g + 2])
    truth = (sensordata[a], sensordata[a + 1], sensordata[w + 2])  # in the plane; about z
    position = int(state[g + 8])
    for i in range(3):
        lsb, limit = state[g + 3 + i // 2], state[g + 5 + i // 2]
        state[_IMU_BIAS + i] += noise[6 + i]
        v = state[g + 9 + i] * truth[i] + state[_IMU_BIAS + i] + noise[3 + i]
        v = min(max(round(v / lsb) * lsb, -limit), limit)
        state[_IMU_RING + 3 * position + i] = v
    position = (position + 1) % (int(state[g + 7]) + 1)
    state[g + 8] = position
    for i in range(3):
        state[_IMU + i] = state[_IMU_RING + 3 * position + i]


@kernel()
def _drive_and_friction(tau_cmd, qpos, qvel, noise, ctrl, qfrc_applied, state):
    """Applied motor torques (with torque-constant error and cogging), the measured ones
    (command plus current-sensor noise, into the state's ``_measured[:3]``), and the
    plant's Stribeck decay of static friction. Returns False (and drives nothing) if the
    command is not finite."""
    for i in range(3):
        if not math.isfinite(tau_cmd[i]):
            return False
    d = _DRIVE
    limit, cog_amp, cog_n, stribeck_speed = state[d], state[d + 1], state[d + 2], state[d + 3]
    for i in range(3):
        t = min(max(tau_cmd[i], -limit), limit)
        cogging = cog_amp * math.sin(cog_n * qpos[2 * i] + state[d + 7 + i])
        ctrl[i] = t * (1.0 + state[d + 4 + i]) + cogging
        state[_TAU + i] = t + noise[i]
    for j in range(6):  # qa1, qp1, ..., qp3: friction drops from static to Coulomb with speed
        v = qvel[j]
        s = v / stribeck_speed
        qfrc_applied[j] = state[d + 10 + j] * (1.0 - math.exp(-s * s)) * math.copysign(1.0, v)
    return True


@kernel()
def _contact_truth(sensordata, n_robot, force, total, point, which):
    """Per body part, from the contact sensors of its pairs with the robot's geoms: the
    largest and summed contact-point force, its point and robot geom (``which[:n]``), the
    number of points (``which[n:]``). Returns the number of points, or -1 if a pair found
    more than the sensor's slots."""
    n_human = len(force)
    n = 0
    for h in range(n_human):
        force[h] = 0.0
        total[h] = 0.0
        which[h] = -1
        which[n_human + h] = 0
        for r in range(n_robot):
            base = (h * n_robot + r) * CONTACT_SLOTS * CONTACT_SLOT_SIZE
            found = int(sensordata[base])
            if found > CONTACT_SLOTS:
                return -1
            for slot in range(found):
                a = base + slot * CONTACT_SLOT_SIZE
                f = math.sqrt(
                    sensordata[a + 1] ** 2 + sensordata[a + 2] ** 2 + sensordata[a + 3] ** 2
                )
                total[h] += f
                if f > force[h]:
                    force[h] = f
                    point[h, 0] = sensordata[a + 4]
                    point[h, 1] = sensordata[a + 5]
                    which[h] = r
            which[n_human + h] += found
            n += found
    return n


@kernel()
def _contact_wrench(
    sensordata,
    n_robot,
    n_human,
    state,
    robot_dofs,
    L,
    model_settings,
    model,
    info,
    jnt_type,
    xanchor,
    xaxis,
):
    """The body parts' wrench on the robot over the step just taken, ``F = G^T J_c^T f_c``
    (docs/bench.md), into the state's ``_F_contact``; returns the model status of ``G`` (0 OK).

    ``J_c^T f_c`` is summed over the contact sensors' points: a point force on a robot
    body acts on each joint between it and the world, a hinge by its moment about the
    joint's axis, a slide by its component along it (MuJoCo's kinematics of the step's
    state, as its constraint Jacobian). ``robot_dofs[r, j]`` is the joint of dof ``j``
    where it moves robot geom ``r``, else -1; ``L`` to ``info`` are the plant's realtime
    model, for ``G`` at the measured pose."""
    q = state[_Q_CONTACT : _Q_CONTACT + 9]
    q[:] = 0.0
    for h in range(n_human):
        for r in range(n_robot):
            base = (h * n_robot + r) * CONTACT_SLOTS * CONTACT_SLOT_SIZE
            for slot in range(int(sensordata[base])):
                a = base + slot * CONTACT_SLOT_SIZE
                f_n, f_t, f_b = sensordata[a + 1], sensordata[a + 2], sensordata[a + 3]
                nx, ny, nz = sensordata[a + 7], sensordata[a + 8], sensordata[a + 9]
                tx, ty, tz = sensordata[a + 10], sensordata[a + 11], sensordata[a + 12]
                # the force in world axes; the second tangent is normal x first tangent
                fx = f_n * nx + f_t * tx + f_b * (ny * tz - nz * ty)
                fy = f_n * ny + f_t * ty + f_b * (nz * tx - nx * tz)
                fz = f_n * nz + f_t * tz + f_b * (nx * ty - ny * tx)
                for j in range(9):
                    jnt = robot_dofs[r, j]
                    if jnt < 0:
                        continue
                    ux, uy, uz = xaxis[jnt, 0], xaxis[jnt, 1], xaxis[jnt, 2]
                    if jnt_type[jnt] == _MJ_SLIDE:
                        q[j] += ux * fx + uy * fy + uz * fz
                        continue
                    rx = sensordata[a + 4] - xanchor[jnt, 0]
                    ry = sensordata[a + 5] - xanchor[jnt, 1]
                    rz = sensordata[a + 6] - xanchor[jnt, 2]
                    q[j] += ux * (ry * fz - rz * fy) + uy * (rz * fx - rx * fz)
                    q[j] += uz * (rx * fy - ry * fx)
    status = jacobians_on_buffer(L, model_settings, state[_X : _X + 3], model, info)
    if status != 0:
        return status
    # the leg joints' rates are G x_dot, row 2 i + k of G for joint k of leg i; the
    # platform's own joints are x itself
    for col in range(3):
        v = q[6 + col]
        for row in range(6):
            v += model[AT_G + 3 * row + col] * q[row]
        state[_F_CONTACT + col] = v
    return 0


MEASURE_TYPES = ("i8[:]", "f8[:]", "f8[:]", "f8[:, :]", "i8[:]", "f8[:]")
# the arguments of the contact wrench after the state: robot_dofs (n_robot, 9), the
# plant's realtime model (legs, settings, buffer, info), MuJoCo's jnt_type, xanchor, xaxis
TRUTH_TYPES = (
    "i8[:, :]",
    "f8[:, :]",
    "f8[:]",
    "f8[::1]",
    "i8[:]",
    "i4[:]",
    "f8[:, :]",
    "f8[:, :]",
)


@kernel("i8", *MEASURE_TYPES)
def plant_measure(mj, qpos, qvel, site_xpos, sites, state):
    """MuJoCo's first half-step, then :func:`_sense` (its status). ``mj`` holds the
    addresses of ``mj_step1``, ``mj_step2``, the model and the data."""
    call_model_data(mj[0], mj[2], mj[3])
    return _sense(qpos, qvel, site_xpos, sites, state)


APPLY_TYPES = (
    *("i8[:]", "f8[:]", "f8[:]", "f8[:, :]", "i8[:]"),  # mj, qpos, qvel, noise, clock
    *("f8[:]", "f8[:]", "f8[:]", "f8[:]", "i8"),  # ctrl, qfrc_applied, state, sensordata, n_robot
    *("f8[:]", "f8[:]", "f8[:, :]", "i8[:]"),  # force, total, point, which
    *TRUTH_TYPES,
)


@kernel("i8", "f8[:]", *APPLY_TYPES)
def plant_apply(
    tau_cmd,
    mj,
    qpos,
    qvel,
    noise,
    clock,
    ctrl,
    qfrc_applied,
    state,
    sensordata,
    n_robot,
    force,
    total,
    point,
    which,
    robot_dofs,
    L,
    model_settings,
    model,
    info,
    jnt_type,
    xanchor,
    xaxis,
):
    """:func:`_drive_and_friction` with the next current-sensor noise draw, MuJoCo's second
    half-step, the clock's tick, :func:`_contact_truth` and, where ``clock[CLOCK_TRUTH]``,
    :func:`_contact_wrench` into ``F_ext_true`` (plus the external wrench). Returns the
    number of contact points, or ``APPLY_NOT_FINITE`` (having done nothing) for a command
    that is not finite, ``APPLY_TOO_MANY`` for a pair with more points than its sensor's
    slots, ``APPLY_SINGULAR`` for a wrench at a singular pose."""
    noise_now = noise[clock[CLOCK_DRAW]]
    if not _drive_and_friction(tau_cmd, qpos, qvel, noise_now, ctrl, qfrc_applied, state):
        return APPLY_NOT_FINITE
    call_model_data(mj[1], mj[2], mj[3])
    _sample_imu(sensordata, noise_now, state)
    clock[CLOCK_DRAW] += 1
    clock[CLOCK_NS] += clock[CLOCK_TICK]
    n_human = len(force)
    touching = _contact_truth(sensordata, n_robot, force, total, point, which)
    if touching < 0:
        return APPLY_TOO_MANY
    if touching == 0:
        state[_F_CONTACT : _F_CONTACT + 3] = 0.0
    else:
        clock[CLOCK_TOUCHED] = 1
        if clock[CLOCK_TRUTH]:
            status = _contact_wrench(
                sensordata,
                n_robot,
                n_human,
                state,
                robot_dofs,
                L,
                model_settings,
                model,
                info,
                jnt_type,
                xanchor,
                xaxis,
            )
            if status != 0:
                return APPLY_SINGULAR
    for i in range(3):
        state[_F_TRUE + i] = state[_F_CONTACT + i] + state[_WRENCH + i]
    return touching


# a recorder's matrices (see prcontact.sim.recording.Recorder) and what it logs of the event:
# floats, contact floats, ints; the first row, the contact kind and chain, the ISO limit
LOG_TYPES = ("f8[:, :]", "f8[:, :]", "i8[:, :]", "i8", "i8", "i8", "f8")
# the columns of a recorder's int matrix, in order
(
    LOG_DETECTED,
    LOG_HARD,
    LOG_MODE,
    LOG_STATUS,
    LOG_POINTS,
    LOG_GEOM,
    LOG_KIND,
    LOG_CHAIN,
) = range(8)


@kernel()
def _log_measurement(row, t, state):
    """Time, encoder angles, measured torques and the IMU's sample of the tick into a
    recorder's row (before the plant's step overwrites them with the next tick's)."""
    row[0] = t
    for i in range(3):
        row[1 + i] = state[_QA + i]
        row[4 + i] = state[_QP + i]
        row[7 + i] = state[_TAU + i]
        row[31 + i] = state[_IMU + i]


@kernel()
def _log_tick(row, contact, ints, state, model, s, flags, mode, force, total, point, which):
    """The rest of a recorder's row after the plant's step: the stack's command and
    estimates, the truth; ``contact[:3]`` is the event's kind, chain and ISO limit on
    entry and the contact floats on return (while the first body part touches)."""
    for i in range(3):
        row[10 + i] = s[STACK_TAU + i]
        row[13 + i] = model[AT_X + i]
        row[16 + i] = model[AT_XD + i]
        row[19 + i] = s[STACK_X_D + i]
        row[22 + i] = s[STACK_F_HAT + i]
        row[25 + i] = state[_X + i]
        row[28 + i] = state[_F_TRUE + i]
    ints[LOG_DETECTED] = flags[FLAG_CONTACT]
    ints[LOG_HARD] = flags[FLAG_HARD]
    ints[LOG_MODE] = mode
    ints[LOG_STATUS] = 0
    n_human = len(force)
    kind, chain, limit = contact[0], contact[1], contact[2]
    contact[:] = 0.0
    ints[LOG_POINTS] = 0
    ints[LOG_GEOM] = -1
    ints[LOG_KIND] = 0
    ints[LOG_CHAIN] = -1
    if n_human and which[n_human]:
        contact[0] = force[0]
        contact[1] = total[0]
        contact[2] = point[0, 0]
        contact[3] = point[0, 1]
        contact[4] = force[0] / limit
        ints[LOG_POINTS] = which[n_human]
        ints[LOG_GEOM] = which[0]
        ints[LOG_KIND] = int(kind)
        ints[LOG_CHAIN] = int(chain)


@kernel(
    "i8",
    *MEASURE_TYPES,
    *APPLY_TYPES[3:7],  # noise, clock, ctrl, qfrc_applied
    *APPLY_TYPES[8:],  # sensordata, ..., the truth's
    *STACK_TICK_TYPES[5:12],  # the realtime model, the stack's state and settings
    *("i8", "i8[:]", "f8[:]"),  # mode, flags, the stack's torque command
    *("i8", "f8[:]"),  # ticks, largest contact force of the first body part after each
    *LOG_TYPES,
)
def closed_loop_ticks(
    mj,
    qpos,
    qvel,
    site_xpos,
    sites,
    state,
    noise,
    clock,
    ctrl,
    qfrc_applied,
    sensordata,
    n_robot,
    force,
    total,
    point,
    which,
    robot_dofs,
    plant_L,
    plant_settings,
    plant_model,
    plant_info,
    jnt_type,
    xanchor,
    xaxis,
    L,
    Pf,
    model_settings,
    model,
    info,
    s,
    c,
    mode,
    flags,
    tau_cmd,
    n,
    contact_force,
    log_floats,
    log_contact,
    log_ints,
    k0,
    kind,
    chain,
    limit,
):
    """Up to ``n`` ticks of the plant and the stack, the ones that keep the stack's mode,
    as :meth:`~prcontact.sim.plant.Plant.measure`, the stack's ``stack_tick`` and
    :meth:`~prcontact.sim.plant.Plant.apply` run them; with a recorder's matrices of rows
    (else matrices of none), each tick into row ``k0 + k`` as the recorder logs it.

    Returns the ticks done; ``clock[CLOCK_WHY]`` says why it stopped: all done, a tick
    that changes the stack's mode (measured and ticked, for Python to finish), the noise
    draws used up, a detection once a body part touched (with ``clock[CLOCK_WATCH]``,
    after the tick), or a fault for the plant to raise (before the tick for an invalid
    state, with :func:`_sense`'s status in ``clock[CLOCK_STATUS]``, or a jumped clock,
    after it for too many contact points or a singular pose of the truth; the recorder's
    row of that tick is then partly written, and the run is void).
    ``clock[CLOCK_HARD]`` is set if the hard limit triggered on a tick that completed."""
    clock_sensor = len(sensordata) - 1
    logging = log_floats.shape[0] > 0
    for k in range(n):
        if clock[CLOCK_DRAW] == len(noise):
            clock[CLOCK_WHY] = NEEDS_NOISE
            return k
        status = plant_measure(mj, qpos, qvel, site_xpos, sites, state)
        t = 1e-9 * clock[CLOCK_NS]
        # MuJoCo resets a diverged state, its clock included
        if abs(sensordata[clock_sensor] - t) >= 1e-9:
            clock[CLOCK_WHY] = CLOCK_JUMPED
            return k
        if status:
            clock[CLOCK_WHY] = STATE_INVALID
            clock[CLOCK_STATUS] = status
            return k
        tau_m, qa, qp = state[_TAU : _TAU + 3], state[_QA : _QA + 3], state[_QP : _QP + 3]
        imu = state[_IMU : _IMU + 3]
        controlled = stack_tick(
            t,
            qa,
            qp,
            tau_m,
            imu,
            L,
            Pf,
            model_settings,
            model,
            info,
            s,
            c,
            False,
            mode,
            False,
            flags,
        )
        if not controlled:
            clock[CLOCK_WHY] = NEEDS_PYTHON
            return k
        if logging:
            _log_measurement(log_floats[k0 + k], t, state)
        touching = plant_apply(
            tau_cmd,
            mj,
            qpos,
            qvel,
            noise,
            clock,
            ctrl,
            qfrc_applied,
            state,
            sensordata,
            n_robot,
            force,
            total,
            point,
            which,
            robot_dofs,
            plant_L,
            plant_settings,
            plant_model,
            plant_info,
            jnt_type,
            xanchor,
            xaxis,
        )
        if touching == APPLY_NOT_FINITE:
            clock[CLOCK_WHY] = NOT_FINITE
            return k
        if touching == APPLY_TOO_MANY:
            clock[CLOCK_WHY] = TOO_MANY_POINTS
            return k + 1
        if touching == APPLY_SINGULAR:
            clock[CLOCK_WHY] = SINGULAR_TRUTH
            return k + 1
        if flags[FLAG_HARD]:
            clock[CLOCK_HARD] = 1
        if len(force):
            contact_force[k] = force[0]
        if logging:
            row = log_contact[k0 + k]
            row[0], row[1], row[2] = kind, chain, limit
            _log_tick(
                log_floats[k0 + k],
                row,
                log_ints[k0 + k],
                state,
                model,
                s,
                flags,
                mode,
                force,
                total,
                point,
                which,
            )
        if clock[CLOCK_WATCH] and clock[CLOCK_TOUCHED] and flags[FLAG_CONTACT]:
            clock[CLOCK_WHY] = DETECTED
            return k + 1
    clock[CLOCK_WHY] = RAN_ALL
    return n
