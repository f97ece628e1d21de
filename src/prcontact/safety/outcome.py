"""What happened to the people of a campaign: the outcome table of its events.

Each event row carries the person's outcome (:mod:`prcontact.data.outcome`, filled in by
the campaign); this summarises them per contact type, as the real robot's experiments
are reported: how many contacts were detected, how soon after detection they ended
(within 130 ms, the real robot's figure, and 300 ms), how hard they pressed after the
detection against the body region's ISO/TS 15066 limit, and what the monitor decided.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.data.outcome import release_quantile, release_shares


def outcome_table(events: pd.DataFrame) -> pd.DataFrame:
    """One row per contact type and one for all contacts.

    Parameters
    ----------
    events : pandas.DataFrame
        The events table of a campaign (failed runs are counted apart).

    Returns
    -------
    pandas.DataFrame
        ``contacts``, ``detected`` (share), ``t_detect_p50`` (s), among the detected:
        ``released_130ms``, ``released_300ms``, ``never_released`` (shares),
        ``t_free_p50``, ``t_free_p90``, ``t_free_max`` (s; infinite where some contact
        was never released), ``over_iso_limit`` (contacts whose peak after detection
        exceeds the limit), ``peak_iso_ratio_max``, ``recontact`` (share), the shares of
        the decisions (``retraction``, ``structure_opening``, ``zero_g``, ``none``) and
        ``failed`` (runs the watchdogs stopped).
    """
    ok = events[events["failure"].astype(str) == ""]
    rows = []
    for kind, group in [*ok.groupby("contact_type", sort=True), ("all", ok)]:
        detected = group[group["detected"].astype(bool)]
        t_free = detected["t_free"].to_numpy(dtype=float)
        never = ~np.isfinite(t_free)
        decision = detected["decision"].astype(str).str.replace(r"_\d$", "", regex=True)
        row = {
            "contact_type": kind,
            "contacts": len(group),
            "detected": float(group["detected"].mean()) if len(group) else np.nan,
            "t_detect_p50": float(np.nanmedian(detected["detection_delay"]))
            if len(detected)
            else np.nan,
            **release_shares(t_free),
            "never_released": float(never.mean()) if len(detected) else np.nan,
            "t_free_p50": release_quantile(t_free, 0.5),
            "t_free_p90": release_quantile(t_free, 0.9),
            "t_free_max": release_quantile(t_free, 1.0),
            "over_iso_limit": int((detected["peak_iso_ratio_after_detection"] > 1.0).sum()),
            "peak_iso_ratio_max": float(detected["peak_iso_ratio_after_detection"].max())
            if len(detected)
            else np.nan,
            "recontact": float(detected["recontact"].mean()) if len(detected) else np.nan,
        }
        for action in ("retraction", "structure_opening", "zero_g"):
            row[action] = float((decision == action).mean()) if len(detected) else np.nan
        row["none"] = float((decision == "").mean()) if len(detected) else np.nan
        of_kind = events if kind == "all" else events[events["contact_type"] == kind]
        row["failed"] = int((of_kind["failure"].astype(str) != "").sum())
        rows.append(row)
    return pd.DataFrame(rows)


__all__ = ["outcome_table"]
