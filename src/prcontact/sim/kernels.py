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
from prcontact.control.kernels import FLAG_HARD, STACK_TICK_TYPES, stack_tick
from prcontact.robot.buffers import offsets

# Each contact pair has a contact sensor of this many slots of (found, force, pos): the
# plant reads its contact truth from sensordata, which stays put, not from the arena.
# Two capsules touch in at most two points; the plant raises if a pair ever finds more.
CONTACT_SLOTS = 4
CONTACT_SLOT_SIZE = 7

# the plant's state and constants, one float buffer (the kernels take few arguments)
STATE = (
    ("_measured", (9,)),  # tau_a, qa, qp of the Measurement
    ("x_true", (3,)),
    ("xd_true", (3,)),
    ("_loop_gap", (1,)),
    ("F_ext_true", (3,)),
    ("_F_contact", (3,)),
    ("external_wrench", (3,)),
    ("_sensing", (5,)),  # encoder resolutions, elbow range, largest loop gap
    ("_drive", (16,)),  # torque limit, cogging amplitude and periods, Stribeck speed,
    # torque-constant errors, cogging phases, Stribeck drop of each of the six joints
)
STATE_SIZE = offsets(STATE)[-1]
_AT = dict(zip([name for name, _ in STATE], offsets(STATE), strict=False))
_TAU, _QA, _QP = _AT["_measured"], _AT["_measured"] + 3, _AT["_measured"] + 6
_X, _XD, _GAP = _AT["x_true"], _AT["xd_true"], _AT["_loop_gap"]
_SENSING, _DRIVE = _AT["_sensing"], _AT["_drive"]

# the plant's integer state: its clock (ns), the tick (ns), the next noise draw, and what
# closed_loop_ticks reports: why it stopped, whether the hard limit triggered
CLOCK_NS, CLOCK_TICK, CLOCK_DRAW, CLOCK_WHY, CLOCK_STATUS, CLOCK_HARD = range(6)
NOISE_DRAWS = 1000  # current-sensor noise drawn per block
# why closed_loop_ticks stopped
RAN_ALL, NEEDS_PYTHON, NEEDS_NOISE, STATE_INVALID, CLOCK_JUMPED, NOT_FINITE, TOO_MANY_POINTS = (
    range(7)
)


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


MEASURE_TYPES = ("i8[:]", "f8[:]", "f8[:]", "f8[:, :]", "i8[:]", "f8[:]")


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
):
    """:func:`_drive_and_friction` with the next current-sensor noise draw, MuJoCo's second
    half-step, the clock's tick, :func:`_contact_truth`. Returns -2 (and does nothing) for
    a command that is not finite, else what the truth returned."""
    noise_now = noise[clock[CLOCK_DRAW]]
    if not _drive_and_friction(tau_cmd, qpos, qvel, noise_now, ctrl, qfrc_applied, state):
        return -2
    call_model_data(mj[1], mj[2], mj[3])
    clock[CLOCK_DRAW] += 1
    clock[CLOCK_NS] += clock[CLOCK_TICK]
    return _contact_truth(sensordata, n_robot, force, total, point, which)


@kernel("void", "f8[:]", "i4[:]", "i4[:, :]", "i8[:]", "f8[:]")
def human_contact_rows(efc_force, address, geom, geom_owner, masked):
    """``efc_force`` with only the rows of the human-robot contacts kept, into ``masked``.
    ``geom_owner`` is ``[body part of each geom, robot geom of each geom]`` (-1: neither)."""
    n_geom = len(geom_owner) // 2
    masked[:] = 0.0
    for i in range(len(address)):
        g0, g1 = geom[i, 0], geom[i, 1]
        a = address[i]
        human = max(geom_owner[g0], geom_owner[g1])
        robot = max(geom_owner[n_geom + g0], geom_owner[n_geom + g1])
        if human >= 0 and robot >= 0 and a >= 0:
            for r in range(3):
                masked[a + r] = efc_force[a + r]


@kernel(
    "i8",
    *MEASURE_TYPES,
    *APPLY_TYPES[3:7],  # noise, clock, ctrl, qfrc_applied
    *APPLY_TYPES[8:],  # sensordata, ...
    *STACK_TICK_TYPES[4:11],  # the realtime model, the stack's state and settings
    *("i8", "i8[:]", "f8[:]"),  # mode, flags, the stack's torque command
    *("i8", "f8[:]"),  # ticks, largest contact force of the first body part after each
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
):
    """Up to ``n`` ticks of the plant and the stack, the ones that keep the stack's mode,
    as :meth:`~prcontact.sim.plant.Plant.measure`, the stack's ``stack_tick`` and
    :meth:`~prcontact.sim.plant.Plant.apply` run them.

    Returns the ticks done; ``clock[CLOCK_WHY]`` says why it stopped: all done, a tick
    that changes the stack's mode (measured and ticked, for Python to finish), the noise
    draws used up, or a fault for the plant to raise (before the tick for an invalid
    state, with :func:`_sense`'s status in ``clock[CLOCK_STATUS]``, or a jumped clock,
    after it for too many contact points). ``clock[CLOCK_HARD]`` is set if the hard limit
    triggered on a tick that completed."""
    clock_sensor = len(sensordata) - 1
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
        controlled = stack_tick(
            t, qa, qp, tau_m, L, Pf, model_settings, model, info, s, c, False, mode, False, flags
        )
        if not controlled:
            clock[CLOCK_WHY] = NEEDS_PYTHON
            return k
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
        )
        if touching == -2:
            clock[CLOCK_WHY] = NOT_FINITE
            return k
        if touching == -1:
            clock[CLOCK_WHY] = TOO_MANY_POINTS
            return k + 1
        if flags[FLAG_HARD]:
            clock[CLOCK_HARD] = 1
        if len(force):
            contact_force[k] = force[0]
    clock[CLOCK_WHY] = RAN_ALL
    return n
