"""Jerk-limited point-to-point trajectories in platform coordinates (Ruckig).

Ruckig computes the time-optimal trajectory with bounded velocity, acceleration and jerk
from any current state (also a moving one, as at the start of a reaction) to a target at
rest, with all axes synchronised so that the path is a straight line where possible.
Such a trajectory is piecewise constant jerk per axis: an optional braking part (a start
beyond the limits) and seven phases. :func:`jerk_segments` lays them out as one table,
which the stack's compiled tick samples (:func:`prcontact.control.kernels.sample_segments`)
without calling back into Ruckig.

A motion from rest (a reaction that starts at rest, the first motion of a run) is a
straight line whatever the synchronisation; it is planned by the compiled
:func:`prcontact.control.kernels.rest_to_rest` instead, within the tick that starts it.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from prcontact.control.config import MotionLimits
from prcontact.control.kernels import SEGMENTS, rest_to_rest, sample_segments, sample_segments_at
from prcontact.errors import ConfigError
from prcontact.robot.buffers import check_output


class PointToPoint:
    """A jerk-limited motion from a start state to a target pose at rest.

    Parameters
    ----------
    x0 : array_like
        Start pose ``[x, y, phi]``.
    x_goal : array_like
        Target pose.
    limits : MotionLimits
        Velocity, acceleration and jerk bounds per axis.
    xd0 : array_like, optional
        Start twist (default at rest).
    xdd0 : array_like, optional
        Start acceleration (default zero).

    Attributes
    ----------
    duration : float
        Time to reach the target (s).
    """

    def __init__(
        self,
        x0: np.ndarray,
        x_goal: np.ndarray,
        limits: MotionLimits,
        xd0: np.ndarray | None = None,
        xdd0: np.ndarray | None = None,
    ) -> None:
        self.x_goal = np.array(x_goal, dtype=float)
        if not np.any(xd0) and not np.any(xdd0):
            # from rest: a straight line, compiled (a hold at rest included)
            self.segments = np.empty((3, SEGMENTS, 5))
            self.duration = rest_to_rest(
                np.array(x0, dtype=float),
                self.x_goal,
                np.array(limits.velocity, dtype=float),
                np.array(limits.acceleration, dtype=float),
                np.array(limits.jerk, dtype=float),
                self.segments,
            )
            return
        inp = InputParameter(3)
        inp.current_position = list(map(float, x0))
        inp.current_velocity = [0.0] * 3 if xd0 is None else list(map(float, xd0))
        inp.current_acceleration = [0.0] * 3 if xdd0 is None else list(map(float, xdd0))
        inp.target_position = list(map(float, x_goal))
        inp.target_velocity = [0.0] * 3
        inp.target_acceleration = [0.0] * 3
        inp.max_velocity = list(limits.velocity)
        inp.max_acceleration = list(limits.acceleration)
        inp.max_jerk = list(limits.jerk)
        # A start faster than the limits (a reaction from a fast motion) is braked first.
        inp.synchronization = Synchronization.Phase
        self._trajectory = Trajectory(3)
        result = Ruckig(3).calculate(inp, self._trajectory)
        if result not in (Result.Working, Result.Finished):
            inp.synchronization = Synchronization.Time
            result = Ruckig(3).calculate(inp, self._trajectory)
        if result not in (Result.Working, Result.Finished):
            raise ConfigError(
                f"no jerk-limited trajectory from {list(x0)} to {list(x_goal)} ({result}); "
                "check that the limits are positive and the start state within them"
            )
        self.duration = float(self._trajectory.duration)
        self.segments = jerk_segments(self._trajectory)

    def __deepcopy__(self, memo: dict) -> PointToPoint:
        # immutable once computed (sampling reads it only): copies may share it
        return self

    def sample(self, t: float, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> None:
        """Write pose, twist and acceleration at time ``t`` after the start into the buffers.

        Parameters
        ----------
        t : float
            Time since the start (s); after ``duration`` the target at rest.
        x, xd, xdd : numpy.ndarray
            Output buffers, (3,).
        """
        for name, out in (("x", x), ("xd", xd), ("xdd", xdd)):
            check_output(out, name)
        sample_segments(self.segments, float(t), x, xd, xdd)

    def sample_times(self, t: np.ndarray) -> np.ndarray:
        """Pose, twist and acceleration at many times (as :meth:`sample` at each).

        Parameters
        ----------
        t : array_like
            Times since the start (s), (n,).

        Returns
        -------
        numpy.ndarray
            Rows ``[x, y, phi, x', y', phi', x'', y'', phi'']``, (n, 9).
        """
        t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        out = np.empty((len(t), 9))
        sample_segments_at(self.segments, t, out)
        return out


def jerk_segments(trajectory: Trajectory) -> np.ndarray:
    """A Ruckig trajectory without intermediate waypoints as a table of constant-jerk
    segments.

    Parameters
    ----------
    trajectory : ruckig.Trajectory
        A calculated trajectory of 3 axes.

    Returns
    -------
    numpy.ndarray
        (3, :data:`SEGMENTS`, 5): per axis and segment the start time (s from the
        trajectory's start) and the position, velocity, acceleration and jerk at that
        start; the last used row is the end state (jerk 0), unused rows repeat it.
    """
    table = np.zeros((3, SEGMENTS, 5))
    for axis, profile in enumerate(trajectory.profiles[0]):
        rows, start = [], 0.0
        brake = profile.brake  # each attribute read converts a whole list: read each once
        if brake.duration > 0.0:
            for row in zip(brake.t, brake.p, brake.v, brake.a, brake.j, strict=True):
                if row[0] > 0.0:
                    rows.append((start, *row[1:]))
                    start += row[0]
        if profile.accel.duration > 0.0:  # only for a target acceleration beyond the limits
            raise ValueError("a trajectory to a target at rest has no acceleration phase")
        p, v, a = profile.p, profile.v, profile.a
        for i, (t, j) in enumerate(zip(profile.t, profile.j, strict=True)):
            rows.append((start, p[i], v[i], a[i], j))
            start += t
        rows.append((start, p[7], v[7], a[7], 0.0))
        table[axis, : len(rows)] = rows
        table[axis, len(rows) :] = rows[-1]
    return table
