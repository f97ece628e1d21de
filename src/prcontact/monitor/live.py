"""The contact monitor live beside a robot's controller, over ROS 2's DDS.

:class:`LiveMonitor` subscribes to the robot's ``sensor_msgs/msg/JointState`` (and the
platform IMU's ``sensor_msgs/msg/Imu``), mapped as a replay maps a bag
(:class:`~prcontact.monitor.replay.JointMapping`), steps the monitor on each message and
answers it with the motor torque command (``sensor_msgs/msg/JointState``, ``effort`` of
the active joints, the measurement's stamp) and the decision
(:class:`~prcontact.monitor.ros2.ContactDecision`).

Its watchdog checks each message before the monitor sees it: one that comes more than
``max_gap`` after the one before (or none at all within it), one whose stamp is not after
the last one's, one without the mapped joints or their values each latch the zero-g
fallback with its reason (:meth:`ContactMonitor.fail`), published on
:data:`~prcontact.monitor.replay.WATCHDOG_TOPIC` too.

A session is recorded as a ROS 2 bag (MCAP) of the measurements the monitor stepped and
the watchdog's verdicts where it refused one, with its decisions beside it
(``<name>_decisions.parquet``): ``prcontact monitor replay`` replays it with the same
decisions.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prcontact.control.interface import Measurement, seconds
from prcontact.monitor.monitor import ContactMonitor, Decision, MonitorReason
from prcontact.monitor.replay import WATCHDOG_TOPIC, DecisionLog, JointMapping
from prcontact.monitor.ros2 import (
    ContactDecision,
    DiagnosticStatus,
    Header,
    Imu,
    JointState,
    KeyValue,
    Node,
    Time,
    Vector3,
    Wrench,
    message_definition,
    ros_name,
)

COMMAND_TOPIC = "/joint_commands"
"""The torque command: ``sensor_msgs/msg/JointState``, ``effort`` (N m) of the active joints."""
DECISION_TOPIC = "/contact_monitor/decision"
"""The decisions: ``prcontact_msgs/msg/ContactDecision``."""
ERROR = 2  # diagnostic_msgs/msg/DiagnosticStatus.ERROR


@dataclass(frozen=True)
class Refusal:
    """Why the watchdog refused a measurement."""

    reason: MonitorReason
    detail: str


class Watchdog:
    """The checks of each arriving message, before the monitor sees it.

    Parameters
    ----------
    mapping : JointMapping
        The joints the message must have.
    max_gap : float or None
        Longest time between two messages' arrivals (s); None: not checked (a bench in
        lockstep, slower than real time).
    """

    def __init__(self, mapping: JointMapping, max_gap: float | None) -> None:
        self.mapping = mapping
        self.max_gap_ns = None if max_gap is None else round(max_gap * 1e9)
        self.last_arrival: int | None = None  # monotonic ns
        self.last_stamp: int | None = None
        self._names: list[str] | None = None
        self._rows: list[int] = []

    def deadline(self) -> int | None:
        """When the next message is due at the latest.

        Returns
        -------
        int or None
            Monotonic ns; None before the first message or without a gap to check.
        """
        if self.max_gap_ns is None or self.last_arrival is None:
            return None
        return self.last_arrival + self.max_gap_ns

    def restart(self, now: int) -> None:
        """Count the gap to the next message from ``now`` instead of the last arrival.

        Parameters
        ----------
        now : int
            Monotonic ns.
        """
        self.last_arrival = now

    def silence(self, now: int) -> Refusal:
        """The verdict when no message came by the deadline.

        Parameters
        ----------
        now : int
            Monotonic ns.

        Returns
        -------
        Refusal
            The fault.
        """
        return Refusal(
            MonitorReason.TIMING,
            f"no measurement for {(now - self.last_arrival) / 1e6:.3f} ms (at most "
            f"{self.max_gap_ns / 1e6:.3f} ms allowed)",
        )

    def check(self, msg: JointState, arrival: int) -> tuple[np.ndarray, int] | Refusal:
        """The mapped values and the stamp of a message, or why it is refused.

        Parameters
        ----------
        msg : JointState
            The message.
        arrival : int
            When it arrived (monotonic ns).

        Returns
        -------
        tuple or Refusal
            ``(qa, qp, tau_a)`` as one (9,) array with the stamp (ns), or the refusal.
        """
        late = self.deadline() is not None and arrival > self.deadline()
        gap = None if self.last_arrival is None else arrival - self.last_arrival
        self.last_arrival = arrival
        if late:
            return Refusal(
                MonitorReason.TIMING,
                f"measurement arrived {gap / 1e6:.3f} ms after the last one (at most "
                f"{self.max_gap_ns / 1e6:.3f} ms allowed)",
            )
        stamp = msg.header.stamp.ns()
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return Refusal(
                MonitorReason.TIMING,
                f"measurement out of order: stamp {stamp} ns is not after {self.last_stamp} ns",
            )
        self.last_stamp = stamp
        values = self._values(msg)
        return values if isinstance(values, Refusal) else (values, stamp)

    def _values(self, msg: JointState) -> np.ndarray | Refusal:
        mapping = self.mapping
        if msg.name != self._names:
            missing = [n for n in (*mapping.active, *mapping.passive) if n not in msg.name]
            if missing:
                return Refusal(
                    MonitorReason.OUT_OF_RANGE,
                    f"malformed {mapping.topic}: no joint {missing} (it has {msg.name})",
                )
            self._names = list(msg.name)
            self._rows = [msg.name.index(n) for n in (*mapping.active, *mapping.passive)]
        rows = self._rows
        if len(msg.position) < max(rows) + 1 or len(msg.effort) < max(rows[:3]) + 1:
            return Refusal(
                MonitorReason.OUT_OF_RANGE,
                f"malformed {mapping.topic}: {len(msg.position)} positions and "
                f"{len(msg.effort)} efforts for {len(msg.name)} joints",
            )
        position, effort = msg.position, msg.effort
        return np.array([*(position[r] for r in rows), *(effort[r] for r in rows[:3])])


class SessionRecorder:
    """A live session as a ROS 2 bag (MCAP, messages in CDR as on the wire).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file (written as it goes, closed by :meth:`close`).
    mapping : JointMapping
        The topics.
    """

    def __init__(self, path: str | Path, mapping: JointMapping) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        # uncompressed small chunks: no tick pays for compressing a large one
        self._writer = Writer(self._file, chunk_size=64 * 1024, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library="prcontact")
        self._channels = {}
        self._logged = 0  # log times strictly increase: a replay reads in their order
        for topic, cls in (
            (mapping.topic, JointState),
            (mapping.imu_topic, Imu),
            (WATCHDOG_TOPIC, DiagnosticStatus),
        ):
            schema = self._writer.register_schema(
                ros_name(cls), "ros2msg", message_definition(cls).encode()
            )
            self._channels[cls] = self._writer.register_channel(topic, "cdr", schema)

    def write(self, msg, stamp: int) -> None:
        """Append a message, logged now.

        Parameters
        ----------
        msg : JointState or Imu or DiagnosticStatus
            The message.
        stamp : int
            Its stamp (ns), the record's publish time.
        """
        self._logged = max(time.time_ns(), self._logged + 1)
        self._writer.add_message(self._channels[type(msg)], self._logged, msg.serialize(), stamp)

    def close(self) -> None:
        """Finish the bag."""
        self._writer.finish()
        self._file.close()


class LiveMonitor:
    """A contact monitor as a DDS participant beside the robot's controller.

    Parameters
    ----------
    monitor : ContactMonitor
        The monitor (its stack computes the torque command).
    node : Node
        The DDS participant.
    mapping : JointMapping, optional
        The measurement topics and joint names.
    max_gap : float or None
        The watchdog's longest time between two measurements (s); None: not checked.
    record : str or Path, optional
        Record the session into this ``.mcap`` bag, its decisions beside it.
    command_topic, decision_topic : str
        Where the commands and decisions go.
    """

    def __init__(
        self,
        monitor: ContactMonitor,
        node: Node,
        mapping: JointMapping | None = None,
        max_gap: float | None = 0.003,
        record: str | Path | None = None,
        command_topic: str = COMMAND_TOPIC,
        decision_topic: str = DECISION_TOPIC,
    ) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        self.monitor = monitor
        self.mapping = mapping = mapping or JointMapping()
        self.watchdog = Watchdog(mapping, max_gap)
        self.node = node
        self._joints = node.reader(mapping.topic, JointState)
        self._imu = node.reader(mapping.imu_topic, Imu)
        self._commands = node.writer(command_topic, JointState)
        self._decisions = node.writer(decision_topic, ContactDecision)
        self._verdicts = node.writer(WATCHDOG_TOPIC, DiagnosticStatus)
        self._waitset = WaitSet(node.participant)
        self._waitset.attach(
            ReadCondition(self._joints, SampleState.Any | ViewState.Any | InstanceState.Any)
        )
        self.recorder = None if record is None else SessionRecorder(record, mapping)
        self.log = DecisionLog()
        self.ticks = 0
        self._ns0: int | None = None
        self._imu_sample: Imu | None = None
        self._imu_recorded: Imu | None = None
        self._command = JointState(name=list(mapping.active), effort=[0.0, 0.0, 0.0])

    def run(self, ticks: int | None = None, idle: float | None = None) -> DecisionLog:
        """Answer measurements until ``ticks`` of them, or ``idle`` seconds without one.

        Parameters
        ----------
        ticks : int, optional
            Stop after this many answers (default: never).
        idle : float, optional
            Stop after this long without a measurement (s; default never).

        Returns
        -------
        DecisionLog
            Every decision, one row per answer.
        """
        idle_ns = None if idle is None else round(idle * 1e9)
        self._started = time.monotonic_ns()
        collecting = gc.isenabled()
        gc.freeze()  # no collector pause in a period (refcounting frees each tick's samples)
        gc.disable()
        try:
            self._serve(ticks, idle_ns)
        finally:
            if collecting:
                gc.enable()
        return self.log

    def _serve(self, ticks: int | None, idle_ns: int | None) -> None:
        while ticks is None or self.ticks < ticks:
            now = time.monotonic_ns()
            due = self.watchdog.deadline()
            waits = [t for t in (due, self._idle_end(idle_ns)) if t is not None]
            self._waitset.wait(max(min(waits) - now, 0) if waits else 10**18)
            samples = [s for s in self._joints.take(1) if isinstance(s, JointState)]
            now = time.monotonic_ns()
            if samples:
                self.answer(samples[0], now)
            elif due is not None and now > due and self.monitor.fault is None:
                self._refuse(self.watchdog.silence(now), self.watchdog.last_stamp or 0)
                self.watchdog.max_gap_ns = None  # latched: nothing more to watch for
            elif (end := self._idle_end(idle_ns)) is not None and now >= end:
                break

    def _idle_end(self, idle_ns: int | None) -> int | None:
        last = self.watchdog.last_arrival
        return None if idle_ns is None else (last or self._started) + idle_ns

    def answer(self, msg: JointState, arrival: int) -> Decision:
        """Check one measurement, step the monitor, publish the command and the decision.

        Parameters
        ----------
        msg : JointState
            The measurement.
        arrival : int
            When it arrived (monotonic ns).

        Returns
        -------
        Decision
            The monitor's decision (its buffer).
        """
        for imu in self._imu.take(1):  # the platform IMU's last sample, if it has one
            if isinstance(imu, Imu):
                self._imu_sample = imu
        checked = self.watchdog.check(msg, arrival)
        stamp = msg.header.stamp.ns()
        if isinstance(checked, Refusal):
            return self._refuse(checked, stamp)
        values, stamp = checked
        first = self._ns0 is None
        if first:
            self._ns0 = stamp  # seconds since the first measurement, as a replay counts
        imu = self._imu_sample
        imu_values = (
            None
            if imu is None
            else np.array(
                [imu.linear_acceleration.x, imu.linear_acceleration.y, imu.angular_velocity.z]
            )
        )
        m = Measurement(
            seconds(stamp - self._ns0), values[:3], values[3:6], values[6:9], imu_values
        )
        d = self.monitor.step(m)
        self._publish(d, msg.header.stamp)
        if first:
            # the first answer switches the drives on (prcontact.sim.serve): the gap to
            # the next measurement counts from it, on both sides, not from the first
            # measurement, which the monitor's slower first step may have held longer
            self.watchdog.restart(time.monotonic_ns())
        if self.recorder is not None:
            if imu is not None and imu is not self._imu_recorded:
                self.recorder.write(imu, imu.header.stamp.ns())
                self._imu_recorded = imu
            self.recorder.write(msg, stamp)
        return d

    def _refuse(self, refusal: Refusal, stamp: int) -> Decision:
        d = self.monitor.fail(refusal.reason, refusal.detail)
        time_stamp = Time.from_ns(stamp)
        self._publish(d, time_stamp)
        verdict = DiagnosticStatus(
            ERROR,
            "contact_monitor/watchdog",
            refusal.detail,
            "",
            [KeyValue("reason", refusal.reason.name), KeyValue("stamp", str(stamp))],
        )
        self._verdicts.write(verdict)
        if self.recorder is not None:
            self.recorder.write(verdict, stamp)
        return d

    def _publish(self, d: Decision, stamp: Time) -> None:
        command = self._command
        command.header = Header(stamp)
        command.effort = d.tau_a.tolist()
        self._commands.write(command)
        self.log.record(d)
        self.ticks += 1
        f = d.F_ext_hat
        self._decisions.write(
            ContactDecision(
                Header(stamp),
                int(d.action),
                int(d.reason),
                d.chain,
                bool(d.contact),
                float(d.p_clamping),
                float(d.evidence),
                d.p_chain.tolist(),
                Wrench(Vector3(f[0], f[1], 0.0), Vector3(0.0, 0.0, f[2])),
                d.detail,
            )
        )

    def close(self, decisions: str | Path | None = None) -> None:
        """Finish the recording (its decisions beside it) and leave the domain.

        Parameters
        ----------
        decisions : str or Path, optional
            Where the decisions go (default ``<bag>_decisions.parquet`` beside a bag).
        """
        if self.recorder is not None:
            self.recorder.close()
            path = self.recorder.path
            decisions = decisions or path.with_name(f"{path.stem}_decisions.parquet")
        if decisions is not None:
            self.log.write_parquet(decisions)
