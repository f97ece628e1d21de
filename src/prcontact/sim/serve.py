"""The MuJoCo bench as a robot on the network: measurements out, torque commands in.

:class:`BenchServer` runs a scenario's plant tick by tick; each tick it publishes the
measurement as a ROS 2 robot driver would (``sensor_msgs/msg/Imu`` of the platform IMU,
then ``sensor_msgs/msg/JointState``: the active and passive joints' ``position``, the
active ones' ``effort``, the tick's stamp) and drives the motors with the command that
answers it (``sensor_msgs/msg/JointState`` on the command topic, the same stamp).

- *lockstep*: each tick waits for its command, so two processes run bit for bit as the
  closed loop in one (:class:`~prcontact.sim.bench.ClosedLoop`);
- *paced*: ticks at wall-clock 1 kHz; a command that is not there by the end of its
  period is not waited for, as on a real drive: the drive latches zero torque, with the
  reason, and never applies a command of an earlier tick. As drives are switched on
  once their controller answers, the first tick waits for its command (as in lockstep)
  and the wall clock starts from its answer: a monitor's first tick, slower than the
  period, does not latch the drives before the run has begun.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from prcontact.errors import ServeError
from prcontact.monitor.live import COMMAND_TOPIC
from prcontact.monitor.replay import JointMapping
from prcontact.monitor.ros2 import Header, Imu, JointState, Node, Time, Vector3
from prcontact.sim.bench import ClosedLoop

SPIN = 200_000  # ns before a tick's start that the paced loop stops sleeping and spins


@dataclass
class ServeResult:
    """What a served run did.

    Attributes
    ----------
    ticks : int
        Ticks run.
    latency : numpy.ndarray
        Measurement published to its command taken, per tick (s); NaN where none came in
        its period.
    tau : numpy.ndarray
        The torque the drives applied per tick (N m), (ticks, 3).
    missed : int
        Periods without their command (paced).
    fallback : str
        Why the drives latched zero torque ('' if they did not).
    """

    ticks: int = 0
    latency: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    missed: int = 0
    fallback: str = ""


class BenchServer:
    """A scenario's plant as a robot on a DDS domain.

    Parameters
    ----------
    loop : ClosedLoop
        The scenario's plant (its stack is not used: the monitor runs its own).
    node : Node
        The DDS participant.
    mapping : JointMapping, optional
        Topics and joint names to publish.
    paced : bool
        Wall-clock 1 kHz (else lockstep).
    wait : float
        Lockstep: the longest wait for a command (s) before giving up.
    command_topic : str
        Where the commands come from.
    """

    def __init__(
        self,
        loop: ClosedLoop,
        node: Node,
        mapping: JointMapping | None = None,
        paced: bool = False,
        wait: float = 10.0,
        command_topic: str = COMMAND_TOPIC,
    ) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        self.loop = loop
        self.node = node  # the participant lives as long as its writers
        self.mapping = mapping = mapping or JointMapping()
        self.paced = paced
        self.wait = wait
        self.period = round(loop.stack.config.dt * 1e9)
        self._joints = node.writer(mapping.topic, JointState)
        self._imu = node.writer(mapping.imu_topic, Imu)
        self._commands = node.reader(command_topic, JointState)
        self._waitset = WaitSet(node.participant)
        mask = SampleState.Any | ViewState.Any | InstanceState.Any
        self._waitset.attach(ReadCondition(self._commands, mask))
        self._state = JointState(name=[*mapping.active, *mapping.passive])

    def wait_for_monitor(self, timeout: float = 30.0) -> None:
        """Wait until a monitor reads the measurements and publishes commands.

        Parameters
        ----------
        timeout : float
            Seconds.

        Raises
        ------
        ServeError
            If none appears in time.
        """
        end = time.monotonic() + timeout
        while not (
            self._joints.get_publication_matched_status().current_count
            and self._commands.get_subscription_matched_status().current_count
        ):
            if time.monotonic() > end:
                raise ServeError(
                    f"no monitor on {self.mapping.topic} within {timeout:g} s: start "
                    "prcontact monitor live on the same domain and DDS configuration"
                )
            time.sleep(0.01)
        time.sleep(0.2)  # both sides' matches: the monitor's reader sees this writer too

    def run(self, ticks: int | None = None) -> ServeResult:
        """Serve the scenario's ticks.

        Parameters
        ----------
        ticks : int, optional
            How many (default: the scenario's).

        Returns
        -------
        ServeResult
            Latencies, applied torques, missed periods, the fallback.

        Raises
        ------
        ServeError
            Lockstep: no command within ``wait``.
        """
        loop, plant = self.loop, self.loop.plant
        n = loop.n if ticks is None else ticks
        result = ServeResult(latency=np.full(n, np.nan), tau=np.zeros((n, 3)))
        start = None  # paced: the wall clock of tick 0, set by its command's arrival
        for k in range(n):
            paced = self.paced and start is not None
            if paced:
                sleep_until(start + k * self.period)
            m = plant.measure()
            stamp = round(m.t * 1e9)
            sent = self._publish(m, stamp)
            end = start + (k + 1) * self.period if paced else sent + round(self.wait * 1e9)
            command = self._command_for(stamp, end)
            if command is not None:
                result.latency[k] = (command[1] - sent) * 1e-9
            if command is None and not paced:
                raise ServeError(
                    f"no command for tick {k} within {self.wait:g} s: the monitor stopped"
                    if k
                    else f"no command for the first tick within {self.wait:g} s: the "
                    "drives stay off"
                )
            if self.paced and start is None:
                start = command[1]
            if command is None:
                result.missed += 1
                if not result.fallback:
                    result.fallback = (
                        f"tick {k} ({m.t:.3f} s): no command within its period of "
                        f"{self.period / 1e6:g} ms; the drives hold zero torque"
                    )
            elif not result.fallback:
                result.tau[k] = command[0]
            plant.apply(result.tau[k])
            result.ticks = k + 1
        return result

    def _publish(self, m, stamp: int) -> int:
        header = Header(Time.from_ns(stamp))
        if m.imu is not None:
            a_x, a_y, omega = m.imu.tolist()
            self._imu.write(
                Imu(
                    header,
                    linear_acceleration=Vector3(a_x, a_y),
                    angular_velocity=Vector3(z=omega),
                )
            )
        state = self._state
        state.header = header
        state.position = [*m.qa.tolist(), *m.qp.tolist()]
        state.effort = m.tau_a.tolist()
        sent = time.monotonic_ns()
        self._joints.write(state)
        return sent

    def _command_for(self, stamp: int, end: int) -> tuple[np.ndarray, int] | None:
        """The command of this tick's stamp and when it was taken, or None by ``end``; a
        command of an earlier tick is dropped."""
        while True:
            now = time.monotonic_ns()
            if now >= end:
                return None
            self._waitset.wait(end - now)
            for sample in self._commands.take(1):
                if isinstance(sample, JointState) and sample.header.stamp.ns() == stamp:
                    return np.array(sample.effort[:3], dtype=float), time.monotonic_ns()


def sleep_until(t: int) -> None:
    """Sleep to shortly before ``t`` (``SPIN`` ahead), then spin to it: the paced
    loop's wake-up, on time to a few microseconds where the system wakes it on time.

    Parameters
    ----------
    t : int
        The instant (``time.monotonic_ns``).
    """
    ahead = t - time.monotonic_ns() - SPIN
    if ahead > 0:
        time.sleep(ahead * 1e-9)
    while time.monotonic_ns() < t:
        pass
