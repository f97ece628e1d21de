"""How soon the robot detects a contact: per event, the delay from the first instant the
true external wrench is above the detection threshold and stays there (a contact the
robot's observer should see) and from the first touch, and the contacts it misses.

Tables in, numbers out: the samples' true wrench (``F_ext_true_*``, simulation truth,
for scoring only) against :data:`REFERENCE_THRESHOLD`, and the events' detection time.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

F_EXT_TRUE = ("F_ext_true_x", "F_ext_true_y", "F_ext_true_phi")
REFERENCE_THRESHOLD = (10.0, 10.0, 1.0)
"""The contact a robot should detect: its true wrench above the authors' detection
threshold (N, N, N m; docs/sources.md) for :data:`SUSTAINED`. Fixed, whatever threshold the
stack detects with, so that every detector is measured against the same contacts."""
# how long the true wrench must stay above the threshold to count as a contact the robot
# should detect: an impact spike of a millisecond or two is not one
SUSTAINED = 0.005
# the contact speeds reported apart (m/s): the campaign's range and the real robot's up to
# 1.5 m/s (SafePR, T-RO 2026)
SPEED_BINS = (0.0, 0.15, 0.3, 0.45, 0.9, 1.5)


def sustained_crossing(
    t: np.ndarray, wrench: np.ndarray, threshold, hold: float = SUSTAINED
) -> float:
    """The first instant from which some axis of the wrench stays above its threshold for
    ``hold``.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (s), increasing.
    wrench : numpy.ndarray
        ``(N, 3)``: the true external wrench (N, N, N m).
    threshold : sequence of float
        ``eps`` per axis.
    hold : float
        How long (s) the wrench must stay above it: every sample from the instant to the
        instant plus ``hold`` is above.

    Returns
    -------
    float
        That instant (s), NaN if the wrench never stays above for ``hold``.
    """
    above = (np.abs(np.asarray(wrench, dtype=float)) > np.asarray(threshold)).any(axis=1)
    t = np.asarray(t, dtype=float)
    if not above.any():
        return np.nan
    # runs of consecutive samples above: their first and last sample
    edges = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    long = t[ends] - t[starts] >= hold - 1e-9
    return float(t[starts[long][0]]) if long.any() else np.nan


def detection_table(
    events: pd.DataFrame,
    samples: pd.DataFrame,
    threshold=REFERENCE_THRESHOLD,
    hold: float = SUSTAINED,
) -> pd.DataFrame:
    """Per event, when its contact became detectable and when the robot detected it.

    Parameters
    ----------
    events, samples : pandas.DataFrame
        A dataset's tables.
    threshold : sequence of float
        What the true wrench must exceed (N, N, N m): :data:`REFERENCE_THRESHOLD`.
    hold : float
        For how long: :data:`SUSTAINED`.

    Returns
    -------
    pandas.DataFrame
        Indexed by ``event_id``: ``contact_type``, ``case``, ``body_part``, ``speed``,
        ``touched``, ``detected``, ``t_crossing`` (the true wrench's sustained crossing;
        NaN if none), ``from_crossing`` (crossing -> detection, s; negative where the
        robot detected before the crossing was sustained), ``from_contact`` (first touch
        -> detection, s) and ``missed`` (crossed, never detected).
    """
    crossing = {
        event: sustained_crossing(
            g["t"].to_numpy(), g[list(F_EXT_TRUE)].to_numpy(), threshold, hold
        )
        for event, g in samples.groupby("event_id", sort=False)
    }
    e = events.set_index("event_id")
    t_crossing = e.index.map(lambda k: crossing.get(k, np.nan)).to_numpy(dtype=float)
    detected = e["detected"].astype(bool).to_numpy()
    t_detection = np.where(detected, e["t_detection"].to_numpy(dtype=float), np.nan)
    return pd.DataFrame(
        {
            "contact_type": e["contact_type"].astype(str).to_numpy(),
            "case": e["case"].astype(str).to_numpy(),
            "body_part": e["body_part"].astype(str).to_numpy(),
            "speed": e["speed"].to_numpy(dtype=float),
            "touched": np.isfinite(e["t_first_contact"].to_numpy(dtype=float)),
            "detected": detected,
            "t_crossing": t_crossing,
            "from_crossing": t_detection - t_crossing,
            "from_contact": t_detection - e["t_first_contact"].to_numpy(dtype=float),
            "missed": np.isfinite(t_crossing) & ~detected,
        },
        index=e.index,
    )


def detection_line(row) -> str:
    """One row of :func:`detection_summary` (by ``contact_type``) as one line of text.

    Parameters
    ----------
    row : mapping
        The row.

    Returns
    -------
    str
        The counts and the delays, in ms.
    """
    return (
        f"detection, {row['contact_type']}: {row['detected']} of {row['contacts']} detected, "
        f"{row['missed']} missed of {row['crossed']} whose true wrench stayed above the "
        f"threshold; from that crossing median {1e3 * row['from_crossing_p50']:.0f} ms, p95 "
        f"{1e3 * row['from_crossing_p95']:.0f} ms; from the first touch median "
        f"{1e3 * row['from_contact_p50']:.0f} ms"
    )


def detection_summary(table: pd.DataFrame, by: str | list[str]) -> pd.DataFrame:
    """:func:`detection_table` per group, and over all contacts.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`detection_table`.
    by : str or list of str
        Its columns to group by; ``speed`` is grouped into :data:`SPEED_BINS`.

    Returns
    -------
    pandas.DataFrame
        One row per group (and ``all``): ``contacts``, ``touched``, ``crossed``,
        ``detected``, ``missed``; the delays from the crossing and from the first touch
        (``from_crossing_p50``, ``_p95``, ``_max``; ``from_contact_...``; s, over the
        detected contacts that crossed, and that touched).
    """
    by = [by] if isinstance(by, str) else list(by)
    table = table.assign(
        speed=pd.cut(table["speed"], SPEED_BINS).astype(str) if "speed" in by else table["speed"]
    )
    rows = []
    groups = list(table.groupby(by, sort=True)) + [(("all",) * len(by), table)]
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip(by, key, strict=True))
        row.update(
            contacts=len(group),
            touched=int(group["touched"].sum()),
            crossed=int(np.isfinite(group["t_crossing"]).sum()),
            detected=int(group["detected"].sum()),
            missed=int(group["missed"].sum()),
        )
        for column in ("from_crossing", "from_contact"):
            delay = group[column].dropna().to_numpy()
            stats = np.percentile(delay, [50, 95, 100]) if len(delay) else np.full(3, np.nan)
            row.update(
                {
                    f"{column}_{s}": float(v)
                    for s, v in zip(("p50", "p95", "max"), stats, strict=True)
                }
            )
        rows.append(row)
    return pd.DataFrame(rows)
