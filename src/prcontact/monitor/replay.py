"""Recording and replaying the monitor's decisions: Parquet logs and ROS 2 bags (MCAP).

A measurement stream is an iterator of :class:`~prcontact.control.stack.Measurement`:

- :func:`parquet_measurements` reads the project's own 1 kHz logs
  (``prcontact simulate-one``: columns ``t``, ``qa_i``, ``qp_i``, ``tau_meas_i``);
- :func:`mcap_measurements` reads ``sensor_msgs/msg/JointState`` messages of a ROS 2 bag
  in MCAP (``mcap`` and ``mcap-ros2-support``, no ROS installation): ``position`` of the
  three active and three passive joints, named by :class:`JointMapping`, and ``effort``
  of the active ones (the motor torques); the time is the message header's stamp, in
  seconds since the first message (integer nanoseconds subtracted first: epoch stamps as
  floats would lose the microseconds).

:func:`replay` streams one through a monitor; :class:`DecisionLog` holds the decisions,
one row per tick, in the same columns the simulated bench records. Everything here needs
only numpy (and pyarrow to read and write Parquet), so a robot PC replays without pandas.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prcontact.control.interface import IMU_AXES, Measurement, seconds
from prcontact.control.reactions import Action
from prcontact.errors import ReplayError
from prcontact.io import read_parquet_table, write_with
from prcontact.monitor.monitor import ContactMonitor, Decision, MonitorReason

AXES = ("x", "y", "phi")


MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first bytes of every MCAP file (its specification)

WATCHDOG_TOPIC = "/contact_monitor/watchdog"
"""The ``diagnostic_msgs/msg/DiagnosticStatus`` topic of a live session's watchdog: a
measurement it refused (late, out of order, malformed), with the reason it latched."""


@dataclass(frozen=True)
class WatchdogFault:
    """A live watchdog's verdict in a recorded session: in the stream where the refused
    measurement was, the monitor latches it (:meth:`ContactMonitor.fail`).

    Parameters
    ----------
    reason : MonitorReason
        The fault.
    detail : str
        What the watchdog saw.
    """

    reason: MonitorReason
    detail: str


# what a log to replay is
_LOG_FIX = "give a 1 kHz log of prcontact simulate-one (.parquet) or a ROS 2 bag (.mcap)"


@dataclass(frozen=True)
class JointMapping:
    """Where a ROS 2 bag keeps the measurements the monitor needs.

    Parameters
    ----------
    topic : str
        The ``sensor_msgs/msg/JointState`` topic.
    active : tuple of str
        Joint names of the three actuated base joints (``position``: encoder angle in
        rad; ``effort``: motor torque in N m), legs 1-3.
    passive : tuple of str
        Joint names of the three passive elbow joints (``position`` in rad), legs 1-3.
    imu_topic : str
        The platform IMU's ``sensor_msgs/msg/Imu`` topic, in the IMU's frame
        (``linear_acceleration.x``, ``.y`` in the plane, ``angular_velocity.z`` about its
        normal); each joint state gets the last sample before it. A bag without it has
        measurements without ``imu``.
    """

    topic: str = "/joint_states"
    active: tuple[str, str, str] = ("qa_1", "qa_2", "qa_3")
    passive: tuple[str, str, str] = ("qp_1", "qp_2", "qp_3")
    imu_topic: str = "/imu"


DECISION_COLUMNS = (
    "t",
    "action",
    "reason",
    "chain",
    "contact",
    "contact_type",
    "p_clamping",
    "evidence",
    "p_chain_1",
    "p_chain_2",
    "p_chain_3",
    "waited",
    *(f"setpoint_{a}" for a in AXES),
    *(f"F_ext_hat_{a}" for a in AXES),
    *(f"x_hat_{a}" for a in AXES),
    "tau_cmd_1",
    "tau_cmd_2",
    "tau_cmd_3",
)


class DecisionLog:
    """Preallocated per-tick decisions, filled in place.

    Parameters
    ----------
    n : int
        Ticks to hold; more come in further blocks of as many rows (a live session of
        unknown length), so that no tick copies what is already recorded.
    """

    def __init__(self, n: int = 4096) -> None:
        self._block = max(n, 1)
        self._blocks = [self._new_block()]
        self._values = self._blocks[0]  # the block being filled
        self._row = 0  # the next row of it
        self._details: dict[int, str] = {}
        self.n = 0

    def _new_block(self) -> np.ndarray:
        # not filled: each record writes its whole row, and the memory behind an unwritten
        # array is mapped page by page as the rows come, not all in one tick
        return np.empty((self._block, len(DECISION_COLUMNS)))

    def record(self, d: Decision) -> None:
        """Append one decision.

        Parameters
        ----------
        d : Decision
            The monitor's decision of this tick.
        """
        if self._row == self._block:
            self._values = self._new_block()
            self._blocks.append(self._values)
            self._row = 0
        row = self._values[self._row]
        row[:12] = (
            d.t,
            int(d.action),
            int(d.reason),
            d.chain,
            d.contact,
            d.contact_type,
            d.p_clamping,
            d.evidence,
            *d.p_chain,
            d.waited,
        )
        row[12:15], row[15:18], row[18:21], row[21:24] = d.setpoint, d.F_ext_hat, d.x_hat, d.tau_a
        if d.detail:
            self._details[self.n] = d.detail
        self._row += 1  # only a row written in full counts
        self.n += 1

    def columns(self) -> dict[str, np.ndarray]:
        """The decisions as named columns (``pandas.DataFrame(log.columns())`` is a table).

        Returns
        -------
        dict of str to numpy.ndarray
            :data:`DECISION_COLUMNS`, with ``action`` and ``reason`` also by name
            (``action_name``, ``reason_name``) and a fault's ``detail``.
        """
        values = np.concatenate([*self._blocks[:-1], self._values[: self._row]])
        out = {c: values[:, j].copy() for j, c in enumerate(DECISION_COLUMNS)}
        for column in ("action", "reason", "chain", "contact_type"):
            out[column] = out[column].astype(np.int64)
        out["contact"] = out["contact"].astype(bool)
        out["action_name"] = np.array([Action(a).name for a in out["action"]], dtype=object)
        out["reason_name"] = np.array([MonitorReason(r).name for r in out["reason"]], dtype=object)
        out["detail"] = np.array([self._details.get(k, "") for k in range(self.n)], dtype=object)
        return out

    def write_parquet(self, path: str | Path) -> Path:
        """Write the decisions as a Parquet table, atomically.

        Parameters
        ----------
        path : str or Path
            The file.

        Returns
        -------
        Path
            The written file.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(self.columns())
        return write_with(path, lambda tmp: pq.write_table(table, tmp))


def read_decisions(path: str | Path) -> dict[str, np.ndarray]:
    """A decision log written by :meth:`DecisionLog.write_parquet` (or the bench).

    Parameters
    ----------
    path : str or Path
        The Parquet file.

    Returns
    -------
    dict of str to numpy.ndarray
        Its columns.

    Raises
    ------
    ReplayError
        If the file is missing or not a Parquet file.
    """
    table = read_parquet_table(
        path, ReplayError, "delete it or give the decisions written with its log"
    )
    return {name: table.column(name).to_numpy() for name in table.column_names}


def parquet_measurements(path: str | Path) -> Iterator[Measurement]:
    """The measurements of one of the project's 1 kHz logs.

    Parameters
    ----------
    path : str or Path
        A log of ``prcontact simulate-one`` (or any Parquet file with ``t``, ``qa_1`` ..
        ``qa_3``, ``qp_1`` .. ``qp_3``, ``tau_meas_1`` .. ``tau_meas_3``; and, from a
        robot with a platform IMU, ``imu_a_x``, ``imu_a_y``, ``imu_omega``).

    Returns
    -------
    iterator of Measurement
        One per row, in the file's order.

    Raises
    ------
    ReplayError
        If the file is not a Parquet file or lacks a column (here, before the first
        measurement is asked for).
    """
    columns = ["t", *(f"{v}_{i}" for v in ("qa", "qp", "tau_meas") for i in (1, 2, 3))]
    imu = [f"imu_{axis}" for axis in IMU_AXES]
    table = read_parquet_table(path, ReplayError, _LOG_FIX)
    present = set(table.column_names)
    missing = [c for c in columns if c not in present]
    if missing:
        raise ReplayError(
            f"{path}: not a measurement log, it lacks the columns {missing}; {_LOG_FIX}"
        )
    with_imu = all(c in present for c in imu)  # logs of robots without one, or from before
    if with_imu:
        columns += imu
    values = np.column_stack([table.column(c).to_numpy().astype(float) for c in columns])
    return (
        Measurement(
            float(row[0]),
            row[1:4].copy(),
            row[4:7].copy(),
            row[7:10].copy(),
            row[10:13].copy() if with_imu and not np.isnan(row[10:13]).all() else None,
        )
        for row in values
    )


def mcap_measurements(
    path: str | Path, mapping: JointMapping | None = None
) -> Iterator[Measurement]:
    """The measurements of the ``JointState`` messages of a ROS 2 bag (MCAP), each with
    the last ``Imu`` message before it where the bag has the IMU's topic.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    mapping : JointMapping, optional
        Topics and joint names (default: ``/joint_states``, ``qa_1`` .. ``qp_3``,
        ``/imu``).

    Yields
    ------
    Measurement or WatchdogFault
        One per message, in log-time order (a :class:`WatchdogFault` where a live
        session's watchdog refused a measurement).

    Raises
    ------
    ReplayError
        If the bag is damaged, the topic has no message, or a message lacks a joint or
        its effort.
    """
    mapping = mapping or JointMapping()
    wanted = (*mapping.active, *mapping.passive)
    count = 0
    index = None
    ns0 = None
    imu = None
    topics = [mapping.topic, mapping.imu_topic, WATCHDOG_TOPIC]
    for message in _bag_messages(path, topics):
        msg = message.ros_msg
        if message.channel.topic == WATCHDOG_TOPIC:
            values = {kv.key: kv.value for kv in msg.values}
            yield WatchdogFault(MonitorReason[values["reason"]], msg.message)
            continue
        if message.channel.topic == mapping.imu_topic:
            a, w = msg.linear_acceleration, msg.angular_velocity
            imu = np.array([a.x, a.y, w.z], dtype=float)
            continue
        names = list(msg.name)
        if index is None or names != index[0]:
            missing = [n for n in wanted if n not in names]
            if missing:
                raise ReplayError(
                    f"{path}: {mapping.topic} has no joint {missing} (it has {names}); map the "
                    "robot's joint names with --active-joints and --passive-joints"
                )
            index = (names, [names.index(n) for n in wanted])
        rows = index[1]
        position = np.asarray(msg.position, dtype=float)
        effort = np.asarray(msg.effort, dtype=float)
        if len(position) < max(rows) + 1:
            raise ReplayError(
                f"{path}: {mapping.topic} message {count} has {len(position)} positions for "
                f"{len(names)} joints"
            )
        if len(effort) < max(rows[:3]) + 1:
            raise ReplayError(
                f"{path}: {mapping.topic} message {count} has no effort for the active joints"
            )
        ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        ns0 = ns if ns0 is None else ns0
        yield Measurement(
            seconds(ns - ns0),
            position[rows[:3]],
            position[rows[3:]],
            effort[rows[:3]],
            None if imu is None else imu.copy(),
        )
        count += 1
    if count == 0:
        raise ReplayError(f"{path}: no message on {mapping.topic}")


def _bag_messages(path: str | Path, topics: list[str]) -> Iterator:
    """The messages of a ROS 2 bag on ``topics``; a damaged bag is a :class:`ReplayError`."""
    from mcap_ros2.reader import read_ros2_messages

    messages = read_ros2_messages(str(path), topics=topics)
    while True:
        try:
            message = next(messages)
        except StopIteration:
            return
        # the reader meets a damaged bag with errors of many kinds (McapError, OSError,
        # struct.error, a decoder's); only the reader's own are caught here
        except Exception as e:
            raise ReplayError(f"{path}: a damaged MCAP file ({e}); {_LOG_FIX}") from None
        yield message


def measurements(path: str | Path, mapping: JointMapping | None = None):
    """The measurement stream of a log, by its suffix (``.parquet`` or ``.mcap``).

    Parameters
    ----------
    path : str or Path
        The log.
    mapping : JointMapping, optional
        For an MCAP bag.

    Returns
    -------
    iterator of Measurement
        The stream.

    Raises
    ------
    ReplayError
        For a missing file, another suffix, or a file that is not what its suffix says.
    """
    path = Path(path)
    if not path.is_file():
        problem = "is a directory" if path.is_dir() else "no such file"
        raise ReplayError(f"{path}: {problem}; {_LOG_FIX}")
    if path.suffix == ".parquet":
        return parquet_measurements(path)
    if path.suffix == ".mcap":
        with path.open("rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise ReplayError(
                    f"{path}: not an MCAP file (it does not start as one); {_LOG_FIX}"
                )
        return mcap_measurements(path, mapping)
    raise ReplayError(
        f"{path}: replay reads .parquet logs and .mcap bags, not {path.suffix!r}; {_LOG_FIX}"
    )


def replay(monitor: ContactMonitor, stream: Iterable[Measurement]) -> DecisionLog:
    """Step the monitor through a measurement stream.

    Parameters
    ----------
    monitor : ContactMonitor
        A monitor (it is reset first).
    stream : iterable of Measurement or WatchdogFault
        The ticks.

    Returns
    -------
    DecisionLog
        The decisions.
    """
    monitor.reset()
    log = DecisionLog()
    for m in stream:
        if isinstance(m, WatchdogFault):
            log.record(monitor.fail(m.reason, m.detail))
        else:
            log.record(monitor.step(m))
    return log


def same_decisions(a: Mapping, b: Mapping) -> bool:
    """Whether two decision logs hold the same decisions, tick by tick (bit for bit).

    Parameters
    ----------
    a, b : mapping of str to array_like
        Decision columns (:meth:`DecisionLog.columns`, :func:`read_decisions`, or a
        table with those columns), for example a simulation's and its replay's.

    Returns
    -------
    bool
        Same length, and equal ``action``, ``reason``, ``chain``, ``p_clamping`` and
        ``evidence`` (NaN equal to NaN).
    """
    columns = ("action", "reason", "chain", "p_clamping", "evidence")
    first, second = ([np.asarray(x[c], dtype=float) for c in columns] for x in (a, b))
    return all(
        u.shape == v.shape and np.array_equal(u, v, equal_nan=True)
        for u, v in zip(first, second, strict=True)
    )
