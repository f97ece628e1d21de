"""ROS 2 messages over Eclipse Cyclone DDS, without a ROS installation.

ROS 2's default middleware is DDS: a ROS topic ``/joint_states`` of type
``sensor_msgs/msg/JointState`` is the DDS topic ``rt/joint_states`` of the IDL type
``sensor_msgs::msg::dds_::JointState_``, its samples in plain CDR (XCDR1, little endian).
The classes here declare those types with ``cyclonedds.idl`` (their IDL names and
fields as ROS 2 generates them), so ``ros2 topic echo`` on the same domain sees what the
monitor and the bench publish, and the monitor reads what a ROS 2 driver publishes.

Cyclone DDS's Python binding encodes a sample field by field in Python (about 0.1 ms for a
joint state here); at 1 kHz that is most of the period, so each type here encodes and
decodes plain CDR with :mod:`struct` from the same field declarations (a test holds the
bytes equal to the binding's own), and hands any other encoding to the binding.

:func:`participant` opens the DDS domain with a Cyclone DDS configuration:
:data:`LOOPBACK_CONFIG`, shipped with the package, keeps discovery and data on this
machine (127.0.0.1, multicast off, the peers listed); a robot's network needs its own.
"""

# no postponed annotations: the binding resolves the fields' types when the class is made
import os
import struct
import typing
from dataclasses import dataclass, field
from pathlib import Path

from cyclonedds.core import DDSException
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int8, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from prcontact.errors import ConfigError, RealtimePriorityError

LOOPBACK_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "dds_loopback.xml"
"""A Cyclone DDS configuration (a ``CYCLONEDDS_URI``) for this machine only: the loopback
interface, multicast off, 127.0.0.1 as the one peer."""

QOS = Qos(
    Policy.Reliability.BestEffort,
    Policy.History.KeepLast(1),
    Policy.Durability.Volatile,
)
"""Every topic's QoS: best effort, keep last 1 (a late sample is worth nothing at 1 kHz)."""


# --- plain CDR (XCDR1, little endian) from the field declarations ------------------------

_CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header: plain CDR, little endian
_PRIMITIVES = {"int8": "b", "uint8": "B", "int32": "i", "uint32": "I", "float64": "d"}


def _kind(annotation) -> tuple:
    """How a field is encoded: ('p', format, size), ('s',), ('struct', type),
    ('seq', item kind) or ('array', item kind, length)."""
    if annotation is str:
        return ("s",)
    if annotation is bool:
        return ("p", "?", 1)
    if isinstance(annotation, type) and issubclass(annotation, IdlStruct):
        return ("struct", annotation)
    meta = annotation.__metadata__[0]
    if isinstance(meta, str):
        fmt = _PRIMITIVES[meta]
        return ("p", fmt, struct.calcsize(fmt))
    if isinstance(meta, sequence):
        return ("seq", _kind(meta.subtype))
    if isinstance(meta, array):
        return ("array", _kind(meta.subtype), meta.length)
    raise TypeError(f"no plain CDR encoding for {annotation!r}")


def _layout(cls) -> list[tuple[str, tuple]]:
    hints = typing.get_type_hints(cls, include_extras=True)
    return [(name, _kind(hints[name])) for name in cls.__dataclass_fields__]


def _pad(buf: bytearray, size: int) -> None:
    buf += bytes(-(len(buf) - 4) % size)  # aligned from the end of the header


def _write(buf: bytearray, kind: tuple, value) -> None:
    tag = kind[0]
    if tag == "p":
        _pad(buf, kind[2])
        buf += struct.pack("<" + kind[1], value)
    elif tag == "s":
        data = value.encode() + b"\0"
        _pad(buf, 4)
        buf += struct.pack("<I", len(data))
        buf += data
    elif tag == "struct":
        for name, item in kind[1]._cdr_layout:
            _write(buf, item, getattr(value, name))
    else:
        if tag == "seq":
            _pad(buf, 4)
            buf += struct.pack("<I", len(value))
        elif len(value) != kind[2]:
            raise ValueError(f"an array of {kind[2]} values has {len(value)}")
        item = kind[1]
        if item[0] == "p":
            if len(value):
                _pad(buf, item[2])
                buf += struct.pack(f"<{len(value)}{item[1]}", *value)
        else:
            for v in value:
                _write(buf, item, v)


def _read(data: bytes, at: int, kind: tuple) -> tuple[object, int]:
    tag = kind[0]
    if tag == "p":
        at += -(at - 4) % kind[2]
        return struct.unpack_from("<" + kind[1], data, at)[0], at + kind[2]
    if tag == "s":
        at += -(at - 4) % 4
        (n,) = struct.unpack_from("<I", data, at)
        return data[at + 4 : at + 3 + n].decode(), at + 4 + n
    if tag == "struct":
        cls = kind[1]
        values = {}
        for name, item in cls._cdr_layout:
            values[name], at = _read(data, at, item)
        return cls(**values), at
    if tag == "seq":
        at += -(at - 4) % 4
        (n,) = struct.unpack_from("<I", data, at)
        at += 4
    else:
        n = kind[2]
    item = kind[1]
    if item[0] == "p":
        if n == 0:
            return [], at
        at += -(at - 4) % item[2]
        return list(struct.unpack_from(f"<{n}{item[1]}", data, at)), at + n * item[2]
    values = []
    for _ in range(n):
        v, at = _read(data, at, item)
        values.append(v)
    return values, at


def _plain_cdr(cls):
    """Give an IDL struct a plain-CDR ``serialize`` and ``deserialize`` of its fields (the
    binding's own for any other encoding)."""
    cls._cdr_layout = _layout(cls)
    binding_serialize, binding_deserialize = cls.serialize, cls.deserialize.__func__

    def serialize(self, buffer=None, endianness=None, use_version_2=None) -> bytes:
        """The sample in plain CDR with its encapsulation header.

        Parameters
        ----------
        buffer, endianness, use_version_2
            As the binding's ``serialize``; any of them set: its own encoder.

        Returns
        -------
        bytes
            The sample.
        """
        if buffer is not None or endianness is not None or use_version_2:
            return binding_serialize(self, buffer, endianness, use_version_2)
        buf = bytearray(_CDR_LE)
        _write(buf, ("struct", cls), self)
        return bytes(buf)

    def deserialize(klass, data: bytes, has_header: bool = True, use_version_2=None):
        """A sample from plain CDR with its encapsulation header (the binding's own
        decoder for any other encoding)."""
        if not has_header or use_version_2 or bytes(data[:2]) != _CDR_LE[:2]:
            return binding_deserialize(klass, data, has_header, use_version_2)
        return _read(bytes(data), 4, ("struct", klass))[0]

    cls.serialize = serialize
    cls.deserialize = classmethod(deserialize)
    return cls


def ros_name(message_type) -> str:
    """A type's ROS 2 name from its IDL name (``sensor_msgs/msg/JointState``).

    Parameters
    ----------
    message_type : type
        One of this module's message types.

    Returns
    -------
    str
        The name.
    """
    package, msg, _, name = message_type.__idl_typename__.split("::")
    return f"{package}/{msg}/{name.rstrip('_')}"


def message_definition(message_type) -> str:
    """The ``ros2msg`` definition of a type, the types it uses appended, as ROS 2 bags
    (MCAP) store a channel's schema.

    Parameters
    ----------
    message_type : type
        One of this module's message types.

    Returns
    -------
    str
        The definition.
    """

    def field_type(kind: tuple) -> str:
        if kind[0] == "p":
            return {v: k for k, v in _PRIMITIVES.items()}.get(kind[1], "bool")
        if kind[0] == "s":
            return "string"
        if kind[0] == "struct":
            return ros_name(kind[1]).replace("/msg/", "/")
        return field_type(kind[1]) + ("[]" if kind[0] == "seq" else f"[{kind[2]}]")

    def uses(kind: tuple) -> list:
        if kind[0] == "struct":
            return [kind[1]]
        return uses(kind[1]) if kind[0] in ("seq", "array") else []

    def lines(c) -> str:
        return "".join(f"{field_type(kind)} {name}\n" for name, kind in c._cdr_layout)

    text, seen, pending = lines(message_type), {message_type}, [message_type]
    while pending:
        for _, kind in pending.pop(0)._cdr_layout:
            for used in uses(kind):
                if used not in seen:
                    seen.add(used)
                    pending.append(used)
                    name = ros_name(used).replace("/msg/", "/")
                    text += f"{'=' * 80}\nMSG: {name}\n{lines(used)}"
    return text


# --- the messages ------------------------------------------------------------------------


@_plain_cdr
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """``builtin_interfaces/msg/Time``."""

    sec: int32 = 0
    nanosec: uint32 = 0

    @classmethod
    def from_ns(cls, ns: int) -> "Time":
        """The stamp of integer nanoseconds."""
        return cls(ns // 1_000_000_000, ns % 1_000_000_000)

    def ns(self) -> int:
        """The stamp in integer nanoseconds.

        Returns
        -------
        int
            Nanoseconds.
        """
        return self.sec * 1_000_000_000 + self.nanosec


@_plain_cdr
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """``std_msgs/msg/Header``."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@_plain_cdr
@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    """``sensor_msgs/msg/JointState``: the robot's measurements, and the torque command
    (``effort`` of the active joints)."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@_plain_cdr
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """``geometry_msgs/msg/Vector3``."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@_plain_cdr
@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """``geometry_msgs/msg/Quaternion``."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@_plain_cdr
@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    """``sensor_msgs/msg/Imu``: the platform IMU (no orientation: its covariance's first
    element is -1, as the message's convention says)."""

    header: Header = field(default_factory=Header)
    orientation: Quaternion = field(default_factory=Quaternion)
    orientation_covariance: array[float64, 9] = field(default_factory=lambda: [-1.0] + [0.0] * 8)
    angular_velocity: Vector3 = field(default_factory=Vector3)
    angular_velocity_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    linear_acceleration: Vector3 = field(default_factory=Vector3)
    linear_acceleration_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)


@_plain_cdr
@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    """``geometry_msgs/msg/Wrench``."""

    force: Vector3 = field(default_factory=Vector3)
    torque: Vector3 = field(default_factory=Vector3)


@_plain_cdr
@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    """``diagnostic_msgs/msg/KeyValue``."""

    key: str = ""
    value: str = ""


@_plain_cdr
@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    """``diagnostic_msgs/msg/DiagnosticStatus``: the watchdog's verdict (level 2, ERROR)."""

    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@_plain_cdr
@dataclass
class ContactDecision(IdlStruct, typename="prcontact_msgs::msg::dds_::ContactDecision_"):
    """``prcontact_msgs/msg/ContactDecision``: the monitor's decision of one tick.

    ``action`` is :class:`~prcontact.control.reactions.Action` (0 none, 1 retraction,
    2 structure opening, 3 zero-g), ``reason`` a
    :class:`~prcontact.monitor.monitor.MonitorReason`, ``chain`` 0-based (-1 none), the
    wrench ``F_ext_hat`` in platform coordinates (``force.x``, ``force.y`` in N,
    ``torque.z`` in N m); the stamp is the measurement's.
    """

    header: Header = field(default_factory=Header)
    action: uint8 = 0
    reason: uint8 = 0
    chain: int8 = -1
    contact: bool = False
    p_clamping: float64 = 0.0
    evidence: float64 = 0.0
    p_chain: array[float64, 3] = field(default_factory=lambda: [0.0] * 3)
    wrench: Wrench = field(default_factory=Wrench)
    detail: str = ""


# --- topics and participants -------------------------------------------------------------


def dds_topic(name: str) -> str:
    """The DDS topic of a ROS 2 topic, as ROS 2's middleware names it (``rt/...``).

    Parameters
    ----------
    name : str
        The ROS 2 topic, e.g. ``/joint_states``.

    Returns
    -------
    str
        ``rt/joint_states``.
    """
    return "rt/" + name.lstrip("/")


def set_realtime_priority(priority: int) -> None:
    """Schedule the calling thread first-in first-out at a real-time priority (Linux's
    ``SCHED_FIFO``), or back as an ordinary thread with 0.

    A thread so scheduled runs whenever it is ready, before every ordinary one: the other
    work of the machine no longer delays a 1 kHz loop (only the kernel and threads of a
    higher priority do). The threads it starts inherit the priority.

    Parameters
    ----------
    priority : int
        1 (lowest) to 99; 0 for ordinary scheduling.

    Raises
    ------
    RealtimePriorityError
        Where the system does not allow it, naming what to change.
    """
    if not 0 <= priority <= 99:
        raise RealtimePriorityError(f"a real-time priority is 1 to 99 (0: none), not {priority}")
    policy = os.SCHED_FIFO if priority else os.SCHED_OTHER
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except PermissionError as e:
        raise RealtimePriorityError(
            f"real-time priority {priority} is not allowed for this user ({e.strerror}): "
            "run as root, or allow it (an rtprio limit in /etc/security/limits.conf, or "
            "CAP_SYS_NICE), or use priority 0"
        ) from None


class Node:
    """A DDS participant with ROS 2-named topics, all of :data:`QOS`.

    Parameters
    ----------
    domain : int
        The DDS domain (ROS 2's ``ROS_DOMAIN_ID``).
    config : str or Path, optional
        A Cyclone DDS configuration file (default :data:`LOOPBACK_CONFIG`).
    priority : int
        0: ordinary scheduling. Else the real-time priority (1-98,
        :func:`set_realtime_priority`) of the calling thread from now on, and one above
        it for the threads of Cyclone DDS that receive and send the samples (started
        with the domain): a sample that arrives is delivered at once, even while the
        calling thread runs.
    """

    def __init__(
        self, domain: int = 0, config: str | Path | None = None, priority: int = 0
    ) -> None:
        path = Path(config or LOOPBACK_CONFIG)
        if not path.is_file():
            raise ConfigError(
                f"{path}: no such Cyclone DDS configuration file (give an XML file, as "
                "configs/dds_loopback.xml)"
            )
        if priority:
            if not 0 < priority <= 98:
                raise RealtimePriorityError(
                    f"a node's real-time priority is 1 to 98 (its DDS threads run one "
                    f"above), not {priority}"
                )
            before = os.sched_getscheduler(0), os.sched_getparam(0)
            try:
                set_realtime_priority(priority + 1)  # what the domain's threads inherit
            except RealtimePriorityError as e:
                raise RealtimePriorityError(
                    f"priority {priority} runs the DDS threads at {priority + 1}: {e}"
                ) from None
        try:
            # the domain holds the configuration; the participant joins it
            self.domain = Domain(domain, path.resolve().as_uri())
            self.participant = DomainParticipant(domain)
        except BaseException as e:
            if priority:  # the caller's scheduling as it was
                os.sched_setscheduler(0, *before)
            if isinstance(e, DDSException):
                raise ConfigError(
                    f"{path}: Cyclone DDS cannot open domain {domain} with this "
                    f"configuration ({e}); check its XML against configs/dds_loopback.xml"
                ) from None
            raise
        if priority:
            set_realtime_priority(priority)
        self._topics: dict[str, Topic] = {}

    def _topic(self, name: str, cls) -> Topic:
        if name not in self._topics:
            self._topics[name] = Topic(self.participant, dds_topic(name), cls, qos=QOS)
        return self._topics[name]

    def writer(self, name: str, cls) -> DataWriter:
        """A writer of a ROS 2 topic.

        Parameters
        ----------
        name : str
            The ROS 2 topic.
        cls : type
            Its message type.

        Returns
        -------
        DataWriter
            The writer.
        """
        return DataWriter(self.participant, self._topic(name, cls), qos=QOS)

    def reader(self, name: str, cls) -> DataReader:
        """A reader of a ROS 2 topic.

        Parameters
        ----------
        name : str
            The ROS 2 topic.
        cls : type
            Its message type.

        Returns
        -------
        DataReader
            The reader.
        """
        return DataReader(self.participant, self._topic(name, cls), qos=QOS)
