"""The person's outcome of a contact: how soon it ends and how hard it presses until then.

One place for how a contact-force trace is scored, whatever made it (a campaign's run,
a counterfactual branch, a closed-loop run with the monitor deciding, a real robot's
force-torque sensor). A contact has *ended* (is *released*) at the first tick from which
the contact force stays below the release level for the hold time: a body part that
bounces back within the hold is still in the same contact. Times per contact:

- ``t_detect``: first contact -> detection;
- ``t_wait``: detection -> decision (the reaction commanded);
- ``t_free``: detection -> release;
- ``t_total``: first contact -> release;

and the peak force after detection, against the body region's ISO/TS 15066 limit
(quasi-static for a clamping, transient for a collision), and the force-time integral
from detection to release.

The real robot's figure is the release within 130 ms: every collision and clamping on
the IMES 3-RRR ended within 130 ms (Mohammad et al., "Safe collision and clamping
reaction for parallel robots during human-robot collaboration", IROS 2023,
arXiv:2308.09656); the project reports it beside 300 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RELEASE_FORCE = 5.0  # N: the default release level (the campaigns' counterfactuals.release_force)
RELEASE_HOLD = 0.02  # s below the release level: a rebound within it is the same contact
REAL_ROBOT_RELEASE = 0.13  # s after detection: every contact of the real robot ended within
RELEASE_WITHIN = (REAL_ROBOT_RELEASE, 0.3)  # s after detection, the shares reported


def release_tick(forces: np.ndarray, release_force: float, hold: int) -> int:
    """The first tick from which the force stays below the release level.

    Parameters
    ----------
    forces : numpy.ndarray
        Contact force per tick (N), (n,).
    release_force : float
        The release level (N).
    hold : int
        Ticks the force must stay below it (at least 1). A run below that the end of the
        trace cuts short counts only if it reaches the end (the trace is all that is
        known).

    Returns
    -------
    int
        The tick, or -1 if the force never stays below.
    """
    below = np.asarray(forces, dtype=float) < release_force  # NaN is never below
    n = len(below)
    if n == 0:
        return -1
    hold = max(1, int(hold))
    runs = np.convolve(below, np.ones(hold, dtype=int), mode="full")[hold - 1 :]
    ended = np.flatnonzero(runs == np.minimum(hold, n - np.arange(n)))
    return int(ended[0]) if len(ended) else -1


@dataclass(frozen=True)
class ContactOutcome:
    """What one contact did to the person (times in s, forces in N; NaN where unknown).

    Attributes
    ----------
    t_detect : float
        First contact -> detection (NaN if never detected).
    t_wait : float
        Detection -> decision (NaN without a decision).
    t_free : float
        Detection -> release (NaN if never detected, or not released in the trace).
    t_total : float
        First contact -> release (NaN if not released in the trace).
    peak_after_detection : float
        Largest contact force from the detection on (from the first contact if never
        detected).
    peak_iso_ratio : float
        That peak over the body region's ISO/TS 15066 limit.
    impulse : float
        Force-time integral from the detection (or the first contact) to the release,
        or to the end of the trace (N s).
    recontact : bool
        The force rose above the release level again after the release (a second
        contact, which a detector must catch anew).
    """

    t_detect: float
    t_wait: float
    t_free: float
    t_total: float
    peak_after_detection: float
    peak_iso_ratio: float
    impulse: float
    recontact: bool


def contact_outcome(
    t: np.ndarray,
    force: np.ndarray,
    t_first_contact: float,
    t_detection: float,
    t_decision: float,
    iso_limit: float,
    release_force: float,
    hold: float = RELEASE_HOLD,
) -> ContactOutcome:
    """Score a contact from its force trace.

    Parameters
    ----------
    t : numpy.ndarray
        Time stamps of the ticks (s), increasing, evenly spaced.
    force : numpy.ndarray
        Contact force after each tick (N), as ``t``.
    t_first_contact : float
        Time of the first touch (s); NaN if the body part was never touched.
    t_detection : float
        Time of the detection (s); NaN if none.
    t_decision : float
        Time the reaction was commanded (s); NaN if none.
    iso_limit : float
        The body region's ISO/TS 15066 limit for this contact (N).
    release_force : float
        The release level (N).
    hold : float
        How long the force must stay below the release level (s).

    Returns
    -------
    ContactOutcome
        The outcome; a contact that never touched is released at once (zeros).

    Raises
    ------
    ValueError
        If ``t`` and ``force`` differ in length, or ``t`` is not increasing.
    """
    t = np.asarray(t, dtype=float)
    force = np.asarray(force, dtype=float)
    if t.shape != force.shape or t.ndim != 1:
        raise ValueError(f"t {t.shape} and force {force.shape} must be 1-D of one length")
    if len(t) > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t must increase tick by tick")
    nan = math.nan
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    if math.isnan(t_first_contact):
        return ContactOutcome(nan, nan, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    start = t_first_contact if math.isnan(t_detection) else t_detection
    # the tick of the detection: the first at or after it (time stamps are not exact)
    k0 = int(np.searchsorted(t, start - 0.5 * dt))
    after = force[k0:]
    k = release_tick(after, release_force, round(hold / dt))
    t_release = t[k0 + k] if k >= 0 else nan
    # a contact already below the release level at detection is released then
    if k >= 0 and t_release < start:
        t_release = start
    upto = after[:k] if k >= 0 else after
    peak = float(np.nanmax(after)) if len(after) else 0.0
    recontact = bool(k >= 0 and np.any(after[k:] >= release_force))
    detected = not math.isnan(t_detection)
    return ContactOutcome(
        t_detect=t_detection - t_first_contact if detected else nan,
        t_wait=t_decision - t_detection if detected else nan,
        t_free=t_release - t_detection if detected else nan,
        t_total=t_release - t_first_contact,
        peak_after_detection=peak,
        peak_iso_ratio=peak / iso_limit if iso_limit > 0 else nan,
        impulse=float(np.nansum(upto) * dt),
        recontact=recontact,
    )


def release_quantile(t_free: np.ndarray, q: float) -> float:
    """A quantile of release times, a contact never released (NaN) counting as never.

    Parameters
    ----------
    t_free : numpy.ndarray
        Release times (s); NaN for contacts not released.
    q : float
        The quantile, in [0, 1].

    Returns
    -------
    float
        The quantile (an observed time, or infinity where it falls on a contact never
        released); NaN for no contact.
    """
    t = np.asarray(t_free, dtype=float)
    t = np.where(np.isnan(t), np.inf, t)
    return float(np.quantile(t, q, method="higher")) if len(t) else math.nan


def release_shares(t_free: np.ndarray, within: tuple[float, ...] = RELEASE_WITHIN) -> dict:
    """The shares of contacts released within each time after detection.

    Parameters
    ----------
    t_free : numpy.ndarray
        Detection -> release per contact (s); NaN for one not released (it counts
        against every share).
    within : tuple of float
        The times (s).

    Returns
    -------
    dict
        ``released_<ms>ms`` -> share in [0, 1] (NaN for no contact).
    """
    t_free = np.asarray(t_free, dtype=float)
    return {
        f"released_{round(w * 1e3)}ms": float(np.mean(t_free <= w)) if len(t_free) else math.nan
        for w in within
    }


__all__ = [
    "REAL_ROBOT_RELEASE",
    "RELEASE_FORCE",
    "RELEASE_HOLD",
    "RELEASE_WITHIN",
    "ContactOutcome",
    "contact_outcome",
    "release_quantile",
    "release_shares",
    "release_tick",
]
