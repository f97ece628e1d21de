"""Figure of one simulated run: forces, contact force against its limit, joints, the scene."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from prcontact.io import write_with
from prcontact.report.robot_figure import draw_robot
from prcontact.robot.model import RobotModel
from prcontact.sim.mjcf import robot_geoms
from prcontact.sim.recording import ScenarioLog

AXIS_LABELS = (("x", "F_x (N)"), ("y", "F_y (N)"), ("phi", "M_z (N m)"))


def save_scenario_figure(
    log: ScenarioLog, model: RobotModel, path: str | Path, threshold: tuple = (10, 10, 1)
) -> Path:
    """Plot a run and write it atomically (format by suffix).

    Left: true and estimated ``F_ext`` per axis with the detection threshold. Right:
    the largest contact-point force against the body part's ISO/TS 15066 limit, the joint
    angles, and the robot with the body part at the first contact instant.

    Parameters
    ----------
    log : ScenarioLog
        The run.
    model : RobotModel
        The plant's geometry (for the drawing).
    path : str or Path
        Output file.
    threshold : tuple of float
        Detection thresholds ``eps`` to draw.

    Returns
    -------
    Path
        The written file.
    """
    c = log.columns
    t = c["t"]
    detected = np.flatnonzero(c["contact_detected"])
    touching = np.flatnonzero(c["contact_points"] > 0)
    fig, axes = plt.subplots(3, 2, figsize=(12, 10))
    for row, (axis, label) in enumerate(AXIS_LABELS):
        ax = axes[row, 0]
        ax.plot(t, c[f"F_ext_true_{axis}"], "k--", lw=1.2, label="true F_ext")
        ax.plot(t, c[f"F_ext_hat_{axis}"], "tab:red", lw=1.2, label="F_ext_hat (observer)")
        for sign in (-1, 1):
            ax.axhline(sign * threshold[row], color="0.6", lw=0.8, ls=":")
        if len(detected):
            ax.axvline(t[detected[0]], color="tab:green", lw=0.8, label="detection")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper left")
    axes[0, 0].set_title(f"{log.scenario.name}: external wrench in platform coordinates")
    axes[2, 0].set_xlabel("t (s)")

    ax = axes[0, 1]
    if log.human is not None:
        spec = log.human.spec
        kind = log.scenario.contact.kind
        limit = spec.transient_limit if kind == "collision" else spec.quasi_static_limit
        ax.plot(t, c["contact_force"], "tab:purple", label="largest contact-point force")
        ax.plot(
            t,
            c["contact_force_total"],
            "tab:purple",
            lw=0.8,
            ls="--",
            label="sum over contact points",
        )
        ax.axhline(
            limit,
            color="tab:red",
            ls=":",
            label=f"ISO/TS 15066 {log.human.part}, "
            f"{'transient' if kind == 'collision' else 'quasi-static'}",
        )
        ax.set_title(f"{kind} of the {log.human.part}")
    ax.set_ylabel("contact force (N)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    for i in "123":
        ax.plot(t, np.degrees(c[f"qa_{i}"]), label=f"qa{i}")
        ax.plot(t, np.degrees(c[f"qp_{i}"]), ls="--", label=f"qp{i}")
    ax.set_ylabel("joint angle (deg)")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)

    ax = axes[2, 1]
    k = touching[0] if len(touching) else len(t) // 2
    x = np.array([c["x_true_x"][k], c["x_true_y"][k], c["x_true_phi"][k]])
    draw_robot(model, x, ax)
    if log.human is not None:
        # where the body part was at rest; it may have been pushed away since
        ax.add_patch(
            Circle(
                log.human.position,
                log.human.spec.radius,
                color="tab:red",
                alpha=0.5,
                label=log.human.part,
            )
        )
        if len(touching):
            geom = robot_geoms()[c["contact_geom"][k]]
            ax.plot(
                c["contact_point_x"][k],
                c["contact_point_y"][k],
                "r*",
                ms=12,
                label=f"contact on {geom}",
            )
        ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"at t = {t[k]:.3f} s")
    fig.tight_layout()
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=100))
    finally:
        plt.close(fig)
