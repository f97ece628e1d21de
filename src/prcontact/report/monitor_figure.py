"""The figure of a monitor run: the estimated wrench, the probabilities and the decisions."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from prcontact.control.reactions import Action
from prcontact.io import write_with
from prcontact.monitor.config import DecisionConfig
from prcontact.monitor.monitor import MonitorReason


def save_decision_figure(
    decisions: Mapping, path: str | Path, policy: DecisionConfig, title: str = ""
) -> Path:
    """Three panels over time: ``F_ext_hat``; ``p(clamping)`` and its evidence with the
    thresholds; the action and the reason.

    Parameters
    ----------
    decisions : mapping of str to array_like
        Decision columns (:meth:`prcontact.monitor.replay.DecisionLog.columns`,
        :func:`~prcontact.monitor.replay.read_decisions`, or such a table).
    path : str or Path
        The PNG to write.
    policy : DecisionConfig
        The thresholds to draw.
    title : str
        Figure title.

    Returns
    -------
    Path
        The written file.
    """
    decisions = pd.DataFrame(dict(decisions))
    t = decisions["t"].to_numpy() - decisions["t"].iloc[0]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    ax = axes[0]
    for axis, colour in zip(("x", "y"), ("tab:blue", "tab:orange"), strict=True):
        ax.plot(t, decisions[f"F_ext_hat_{axis}"], color=colour, label=f"F_ext_hat {axis} (N)")
    ax.plot(t, 10 * decisions["F_ext_hat_phi"], color="tab:green", label="10 x M_z (N m)")
    contact = decisions["contact"].to_numpy()
    if contact.any():
        ax.axvspan(t[contact][0], t[contact][-1], color="0.9", label="contact detected")
    ax.set_ylabel("estimated wrench")
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[1]
    ax.plot(t, decisions["p_clamping"], ".", ms=2, color="tab:red", label="p(clamping), tick")
    ax.plot(t, decisions["evidence"], color="k", lw=1.2, label="evidence since detection")
    for level in (policy.t_low, policy.t_high):
        ax.axhline(level, color="0.5", ls=":", lw=0.9)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("p(clamping)")
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[2]
    ax.step(t, decisions["action"], where="post", color="k", label="action")
    ax.set_yticks([a.value for a in Action], [a.name.lower() for a in Action])
    faults = decisions["reason"].to_numpy() >= MonitorReason.NON_FINITE
    if faults.any():
        ax.axvline(t[np.argmax(faults)], color="tab:red", lw=1.5, label="fault")
        ax.legend(fontsize=8, loc="upper left")
    last = decisions.iloc[-1]
    ax.set_title(f"last: {last['action_name']} ({last['reason_name']})", fontsize=9)
    ax.set_xlabel("time since the first tick (s)")
    fig.suptitle(title or "contact monitor decisions")
    fig.tight_layout()
    try:
        return write_with(Path(path), lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    finally:
        plt.close(fig)
