"""The log of one closed-loop run: one row per 1 kHz tick of the measurements, the
stack's outputs and the plant's truth (:class:`ScenarioLog`), the preallocated matrices the
loop fills (:class:`Recorder`) and a run's headline figures (:func:`summarize`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

from prcontact.control.interface import IMU_AXES, Measurement, StackOutput
from prcontact.control.stack import NO_IMU
from prcontact.data.outcome import RELEASE_FORCE, contact_outcome
from prcontact.data.schema import AXES, CHAINS, log_columns
from prcontact.io import write_with
from prcontact.sim.mjcf import HumanBody
from prcontact.sim.plant import Plant
from prcontact.sim.scenario import Scenario


@dataclass
class ScenarioLog:
    """Everything recorded in one run, one row per 1 kHz tick.

    Attributes
    ----------
    scenario : Scenario
        What was run.
    human : HumanBody or None
        The placed body part.
    t_contact_planned : float
        Planned contact time (s), NaN without contact.
    columns : dict of str to numpy.ndarray
        The per-tick signals (see :func:`prcontact.data.schema.log_columns`).
    decisions : pandas.DataFrame or None
        A contact monitor's decisions per tick, if one ran the stack
        (:class:`prcontact.monitor.replay.DecisionLog`).
    """

    scenario: Scenario
    human: HumanBody | None
    t_contact_planned: float
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    decisions: pd.DataFrame | None = None

    def frame(self) -> pd.DataFrame:
        """The log as a table, one row per tick.

        Returns
        -------
        pandas.DataFrame
            Columns as in :func:`prcontact.data.schema.log_columns`.
        """
        return pd.DataFrame(self.columns)

    def write_parquet(self, path: str | Path) -> Path:
        """Write the log atomically as Parquet, with the scenario in the file metadata.

        Parameters
        ----------
        path : str or Path
            Output file.

        Returns
        -------
        Path
            The written file.
        """
        frame = self.frame()
        frame.attrs["scenario"] = repr(self.scenario)
        return write_with(path, lambda tmp: frame.to_parquet(tmp, index=False))


# the int columns, in the order of the recorder's int matrix (the kernels' LOG_ columns)
_INT_COLUMNS = {
    "contact_detected": bool,
    "hard_limit": bool,
    "mode": np.int8,
    "model_status": np.int8,
    "contact_points": np.int16,
    "contact_geom": np.int8,
    "contact_kind": np.int8,
    "contact_chain": np.int8,
}
# the truth of a touching contact, in the order of the recorder's contact matrix
_CONTACT_COLUMNS = (
    "contact_force",
    "contact_force_total",
    "contact_point_x",
    "contact_point_y",
    "iso_ratio",
)
# the float columns, in this order, are one row of the recorder's matrix
_VECTORS = (
    "qa",
    "qp",
    "tau_meas",
    "tau_cmd",
    "x_hat",
    "xd_hat",
    "x_d",
    "F_ext_hat",
    "x_true",
    "F_ext_true",
    "imu",
)
_SUFFIXES = {"qa": CHAINS, "qp": CHAINS, "tau_meas": CHAINS, "tau_cmd": CHAINS, "imu": IMU_AXES}


@njit(cache=True)
def _record_row(row, t, a, b, c, d, e, f, g, h, i, j, imu):
    row[0] = t
    k = 1
    for v in (a, b, c, d, e, f, g, h, i, j, imu):
        for n in range(3):
            row[k] = v[n]
            k += 1


class Recorder:
    """Preallocated per-tick matrices of a :class:`ScenarioLog`, filled in place (by
    :meth:`record`, or by the compiled ticks of :meth:`~prcontact.sim.bench.ClosedLoop.run`).

    Parameters
    ----------
    n : int
        Number of ticks.

    Attributes
    ----------
    floats : numpy.ndarray
        ``t`` and the vectors of the tick, (n, 34).
    contact : numpy.ndarray
        The contact truth while the body part touches, (n, 5), zeros otherwise.
    int_matrix : numpy.ndarray
        Flags, mode, status and contact labels, (n, 8) int64.
    """

    def __init__(self, n: int) -> None:
        names = list(log_columns())
        self.float_names = ["t"] + [f"{v}_{s}" for v in _VECTORS for s in _SUFFIXES.get(v, AXES)]
        expected = set(self.float_names) | set(_CONTACT_COLUMNS) | set(_INT_COLUMNS)
        if set(names) != expected:
            raise RuntimeError(f"the recorder misses log columns {set(names) ^ expected}")
        self.floats = np.zeros((n, len(self.float_names)))
        self.contact = np.zeros((n, len(_CONTACT_COLUMNS)))
        self.int_matrix = np.zeros((n, len(_INT_COLUMNS)), dtype=np.int64)
        self.int_matrix[:, list(_INT_COLUMNS).index("contact_geom")] = -1
        self.int_matrix[:, list(_INT_COLUMNS).index("contact_chain")] = -1
        self.names = names

    def record(
        self,
        k: int,
        m: Measurement,
        out: StackOutput,
        plant: Plant,
        limit: float,
        kind: int,
        chain: int,
    ) -> None:
        """Write tick ``k``: the measurement, the stack's output and the plant's truth.

        Parameters
        ----------
        k : int
            Tick.
        m : Measurement
            The tick's measurement.
        out : StackOutput
            The stack's output.
        plant : Plant
            The plant after the tick (its contact truth).
        limit : float
            ISO/TS 15066 limit of the body part (N), for ``iso_ratio``.
        kind : int
            1 collision, 2 clamping (logged while touching).
        chain : int
            Clamped chain (logged while touching), -1 otherwise.
        """
        _record_row(
            self.floats[k],
            m.t,
            m.qa,
            m.qp,
            m.tau_a,
            out.tau_a,
            out.x_hat,
            out.xd_hat,
            out.x_d,
            out.F_ext_hat,
            plant.x_true,
            plant.F_ext_true,
            NO_IMU if m.imu is None else m.imu,
        )
        ints = self.int_matrix[k]
        ints[:4] = out.contact, out.hard_limit, out.mode, out.model_status
        if plant.humans and plant.contact_points[0]:
            force = plant.contact_force[0]
            self.contact[k] = force, plant.contact_force_total[0], *plant.contact_point[0], 0.0
            self.contact[k, 4] = force / limit
            ints[4:] = plant.contact_points[0], plant.contact_geom[0], kind, chain

    def columns(self, n: int | None = None) -> dict[str, np.ndarray]:
        """The signals of the first ``n`` ticks (default all) by column name, in
        :func:`prcontact.data.schema.log_columns` order.

        Parameters
        ----------
        n : int, optional
            Ticks.

        Returns
        -------
        dict of str to numpy.ndarray
            Views of the float matrices, the int columns in their dtypes.
        """
        rows = slice(None) if n is None else slice(0, n)
        cols = {name: self.floats[rows, i] for i, name in enumerate(self.float_names)}
        cols.update({name: self.contact[rows, i] for i, name in enumerate(_CONTACT_COLUMNS)})
        for i, (name, kind) in enumerate(_INT_COLUMNS.items()):
            cols[name] = self.int_matrix[rows, i].astype(kind)
        return {name: cols[name] for name in self.names}


def summarize(log: ScenarioLog) -> dict:
    """Headline figures of a run.

    Parameters
    ----------
    log : ScenarioLog
        The run.

    Returns
    -------
    dict
        First contact and detection times (s, NaN if none), detection -> release
        (``t_free_s``: the contact force below the default release level for the hold
        time, :mod:`prcontact.data.outcome`; NaN if not released before the run ends),
        peak contact-point force (N) and its ratio to the ISO/TS 15066 limit, the
        contact's duration (s), the peak true and estimated ``F_ext`` per axis, and the
        RMS observer error per axis over the contact from 0.1 s after its start.
    """
    c = log.columns
    t = c["t"]
    touching = np.flatnonzero(c["contact_points"] > 0)
    detected = np.flatnonzero(c["contact_detected"])
    true = np.column_stack([c[f"F_ext_true_{a}"] for a in AXES])
    est = np.column_stack([c[f"F_ext_hat_{a}"] for a in AXES])
    settled = touching[t[touching] >= t[touching[0]] + 0.1] if len(touching) else touching
    rms = (
        np.sqrt(np.mean((est[settled] - true[settled]) ** 2, axis=0))
        if len(settled)
        else (np.full(3, np.nan))
    )
    t_first = float(t[touching[0]]) if len(touching) else math.nan
    t_detection = float(t[detected[0]]) if len(detected) else math.nan
    # the one scorer of a force trace; no limit here (the ratio is the log's own column)
    outcome = contact_outcome(
        t, c["contact_force"], t_first, t_detection, math.nan, math.nan, RELEASE_FORCE
    )
    return {
        "scenario": log.scenario.name,
        "first_contact_s": t_first,
        "last_contact_s": float(t[touching[-1]]) if len(touching) else float("nan"),
        "detection_s": t_detection,
        "t_free_s": float(outcome.t_free),
        "peak_contact_force_N": float(c["contact_force"].max()),
        "peak_iso_ratio": float(c["iso_ratio"].max()),
        "peak_F_ext_true": np.abs(true).max(axis=0).tolist(),
        "peak_F_ext_hat": np.abs(est).max(axis=0).tolist(),
        "observer_error_rms_in_contact": rms.tolist(),
    }
