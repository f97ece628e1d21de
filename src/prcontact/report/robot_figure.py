"""Drawing of the 3-RRR at a pose: base joints, links, elbows, platform, clamping angles."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display is needed or assumed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from prcontact.io import write_with
from prcontact.robot.model import RobotModel

CHAIN_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def draw_robot(model: RobotModel, x: np.ndarray, ax: Axes | None = None) -> Axes:
    """Draw the robot at pose ``x`` into ``ax`` (a new figure if ``None``).

    Parameters
    ----------
    model : RobotModel
        The robot.
    x : array_like
        Platform pose ``[x, y, phi]`` (m, m, rad).
    ax : matplotlib.axes.Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into.
    """
    x = np.asarray(x, dtype=float)
    angles = model.inverse_kinematics(x)
    E = model.elbows(angles.qa)
    C = model.coupling_points(x)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6))
    for i, leg in enumerate(model.params.legs):
        B = np.array(leg.base)
        colour = CHAIN_COLOURS[i]
        ax.plot(
            *np.array([B, E[i]]).T,
            color=colour,
            lw=6,
            solid_capstyle="round",
            label=f"C{i + 1}: q_cl = {np.rad2deg(angles.q_cl[i]):.1f} deg",
        )
        ax.plot(*np.array([E[i], C[i]]).T, color=colour, lw=3, solid_capstyle="round")
        ax.plot(*B, "ks", ms=9)
        ax.plot(*E[i], "o", color="white", mec="k", ms=7)
        ax.annotate(f"B{i + 1}", B, textcoords="offset points", xytext=(8, 8))
    ax.fill(*C.T, color="0.6", alpha=0.6, ec="k")
    ax.plot(*C.T, "o", color="white", mec="k", ms=5, ls="none")
    heading = x[:2] + 0.08 * np.array([np.cos(x[2]), np.sin(x[2])])
    ax.annotate("", heading, x[:2], arrowprops={"arrowstyle": "->", "lw": 1.5})
    ax.plot(*x[:2], "k+", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"3-RRR at x = {x[0]:.3f} m, y = {x[1]:.3f} m, phi = {np.rad2deg(x[2]):.1f} deg")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def save_robot_figure(model: RobotModel, x: np.ndarray, path: str | Path) -> Path:
    """Draw the robot at ``x`` and write it atomically to ``path`` (PNG, SVG, PDF by suffix).

    Parameters
    ----------
    model : RobotModel
        The robot.
    x : array_like
        Platform pose.
    path : str or Path
        Output file.

    Returns
    -------
    Path
        The written file.
    """
    fig: Figure = plt.figure(figsize=(6, 6))
    try:
        draw_robot(model, x, fig.add_subplot())
        fig.tight_layout()
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)
