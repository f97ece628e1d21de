"""How much each reaction relieves the person: the counterfactual branches summarised.

For every true contact type, reaction and opening variant: how often the contact ended
within 130 ms (the real robot's figure, ``docs/sources.md``) and 300 ms of the decision
and by the end of the branch, the release time's quantiles, the final force against the decision
instant's and against the zero-g fallback's branch from the same instant, the force-time
integral, how often the branch raised the force (against the decision instant, and
beyond the fallback: harm) or exceeded the ISO/TS 15066 limit, how often the motion was
shortened to stay within reach, and how many branches the plant's watchdogs stopped.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.control.reactions import FALLBACK
from prcontact.data.outcome import REAL_ROBOT_RELEASE, release_quantile

FREED_WITHIN = 0.3  # s after the decision


def relief_table(
    events: pd.DataFrame,
    counterfactuals: pd.DataFrame,
    margin: float,
    at_detection: bool = True,
) -> pd.DataFrame:
    """One row per true contact type, reaction and variant.

    Parameters
    ----------
    events : pandas.DataFrame
        ``event_id``, ``contact_type`` and (to tell the clamped chain's opening from
        another chain's) ``chain``.
    counterfactuals : pandas.DataFrame
        Branches in the dataset's counterfactuals schema.
    margin : float
        How far a force must rise to count (N).
    at_detection : bool
        Only the branches started at detection (the first decision instant); else all.

    Returns
    -------
    pandas.DataFrame
        ``contact_type``, ``reaction``, ``variant``, ``branches``, ``freed_0.13s`` (the
        real robot's figure), ``freed_0.3s``, ``release_p50``, ``release_p90``,
        ``release_max`` (s after the decision; a branch never freed counts as never),
        ``freed_by_end``, ``final_below_zero_g`` (strictly lower, or both freed),
        ``median_final_over_decision``, ``median_impulse``, ``raised_vs_decision``,
        ``harmful`` (beyond zero-g's branch by the margin, or over the limit, or failed),
        ``exceeds_iso_limit``, ``shortened``, ``failed``; shares in [0, 1].
    """
    cf = counterfactuals
    if at_detection:
        cf = cf[cf["decision"] == 0]
    by_event = events.set_index("event_id")
    kind = by_event["contact_type"].loc[cf["event_id"]].to_numpy()
    # an opening is judged as the clamped chain's or another's, not by its number
    reaction = cf["reaction"].astype(str).to_numpy()
    opening = np.char.startswith(reaction.astype(str), "structure_opening")
    if "chain" in by_event:
        chain = by_event["chain"].loc[cf["event_id"]].to_numpy()
        number = np.char.add("structure_opening_", (chain + 1).astype(str))
        own = np.where(
            reaction == number,
            "structure_opening (clamped chain)",
            "structure_opening (another chain)",
        )
        reaction = np.where(
            opening, np.where(kind == "clamping", own, "structure_opening"), reaction
        )
    cf = cf.assign(contact_type=kind, reaction=reaction)
    key = ["event_id", "decision"]
    fb = cf[cf["reaction"] == FALLBACK].set_index(key)
    rows = []
    for (contact, reaction, variant), g in cf.groupby(
        ["contact_type", "reaction", "variant"], sort=True, observed=True
    ):
        g = g.set_index(key)
        ref = fb.reindex(g.index)
        failed = g["failure"].astype(str) != ""
        released = g["release_time"].notna() & ~failed
        ref_released = ref["release_time"].notna()
        harmful = (
            (g["peak_force"] > ref["peak_force"] + margin)
            | g["exceeds_iso_limit"]
            | failed
            | ref["peak_force"].isna()
        )
        if reaction == FALLBACK:
            harmful = g["exceeds_iso_limit"] | failed
        rows.append(
            {
                "contact_type": contact,
                "reaction": reaction,
                "variant": variant,
                "branches": len(g),
                "freed_0.13s": float(
                    (released & (g["release_time"] <= REAL_ROBOT_RELEASE)).mean()
                ),
                "freed_0.3s": float((released & (g["release_time"] <= FREED_WITHIN)).mean()),
                "release_p50": release_quantile(g["release_time"].where(~failed), 0.5),
                "release_p90": release_quantile(g["release_time"].where(~failed), 0.9),
                "release_max": release_quantile(g["release_time"].where(~failed), 1.0),
                "freed_by_end": float(released.mean()),
                "final_below_zero_g": float(
                    ((g["final_force"] < ref["final_force"]) | (released & ref_released)).mean()
                ),
                "median_final_over_decision": float(
                    np.nanmedian(g["final_force"] / g["force_at_decision"].clip(lower=1e-9))
                ),
                "median_impulse": float(np.nanmedian(g["impulse"])),
                "raised_vs_decision": float((g["raised_force"] | failed).mean()),
                "harmful": float(harmful.mean()),
                "exceeds_iso_limit": float(g["exceeds_iso_limit"].mean()),
                "shortened": float((g["fraction"] < 1.0).mean()),
                "failed": int(failed.sum()),
            }
        )
    return pd.DataFrame(rows)


__all__ = ["FREED_WITHIN", "relief_table"]
