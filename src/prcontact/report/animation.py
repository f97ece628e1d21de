"""An animation of one contact: the robot moving, the forces on it, the contact force
against its ISO/TS 15066 limit and, where a contact monitor decided, ``p(clamping)``, the
evidence and its decision, tick by tick.

The input is a 1 kHz log in the columns of :func:`prcontact.data.schema.log_columns` (a
simulated run, a campaign event's samples) and, optionally, the monitor's decisions
(:class:`prcontact.monitor.replay.DecisionLog`). The robot is drawn at its true pose
where the log has it (a simulation) and at the stack's estimate otherwise. MP4 goes
through the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships; GIF through Pillow.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Circle

from prcontact.errors import ConfigError, DatasetError
from prcontact.io import write_with
from prcontact.report.robot_figure import CHAIN_COLOURS
from prcontact.robot.model import RobotModel

FORMATS = (".mp4", ".gif")
# arrows of the external wrench's force: metres drawn per newton
ARROW_SCALE = 0.004


@dataclass(frozen=True)
class BodyPart:
    """A body part drawn at rest where the log does not say where it is.

    Attributes
    ----------
    name : str
        What it is (``hand``, ``lower_arm``, ...).
    position : tuple of float
        Its rest position ``(x, y)`` (m).
    radius : float
        Its radius (m).
    """

    name: str
    position: tuple[float, float]
    radius: float


def _pose(log: pd.DataFrame, prefix: str) -> np.ndarray:
    return log[[f"{prefix}_x", f"{prefix}_y", f"{prefix}_phi"]].to_numpy(dtype=float)


def frame_ticks(t: np.ndarray, fps: float, slowdown: float, most: int) -> np.ndarray:
    """The ticks an animation shows: one per frame at ``fps`` frames per second of video
    and ``slowdown`` seconds of video per second of motion, at most ``most`` of them
    (then spread evenly over the log).

    Parameters
    ----------
    t : numpy.ndarray
        The log's time stamps (s), ascending.
    fps : float
        Frames per second of video.
    slowdown : float
        Seconds of video per second of the log (2: half speed).
    most : int
        Largest number of frames.

    Returns
    -------
    numpy.ndarray
        Indices into ``t``, ascending and unique.
    """
    if len(t) == 0:
        raise DatasetError("the log has no ticks to animate")
    if not (fps > 0 and slowdown > 0 and most > 0):
        raise ConfigError(
            f"fps ({fps}), slowdown ({slowdown}) and the most frames ({most}) must be positive"
        )
    wanted = np.arange(t[0], t[-1] + 1e-12, 1.0 / (fps * slowdown))
    if len(wanted) > most:
        wanted = np.linspace(t[0], t[-1], most)
    # the tick nearest each frame's time
    right = np.clip(np.searchsorted(t, wanted), 1, len(t) - 1) if len(t) > 1 else np.zeros(1, int)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(t[left] - wanted) <= np.abs(t[right] - wanted), left, right)
    return np.unique(nearest)


def animate(
    log: pd.DataFrame,
    model: RobotModel,
    path: str | Path,
    decisions: pd.DataFrame | None = None,
    body: BodyPart | None = None,
    title: str = "",
    fps: float = 20.0,
    slowdown: float = 2.0,
    most_frames: int = 150,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Animate a contact and write it atomically (MP4 or GIF, by the suffix of ``path``).

    Parameters
    ----------
    log : pandas.DataFrame
        The 1 kHz log (columns of :func:`prcontact.data.schema.log_columns`).
    model : RobotModel
        The robot's geometry, for the drawing.
    path : str or Path
        Output file, ``.mp4`` or ``.gif``.
    decisions : pandas.DataFrame, optional
        The monitor's decisions, one row per tick of ``log`` (``t``, ``p_clamping``,
        ``evidence``, ``action_name``, ``reason_name``).
    body : BodyPart, optional
        The body part at rest (otherwise only its contact point is drawn, while touching).
    title : str
        Above the animation.
    fps : float
        Frames per second of video.
    slowdown : float
        Seconds of video per second of motion.
    most_frames : int
        Largest number of frames (a long log plays faster).
    progress : callable, optional
        ``progress(frames_done, frames)`` after each frame is drawn.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        For another suffix, an empty log, or decisions of other ticks than the log's.
    """
    path = _animation_path(path)
    t = log["t"].to_numpy(dtype=float)
    if decisions is not None and not np.array_equal(decisions["t"].to_numpy(float), t):
        raise DatasetError(
            "the decisions are not of the log's ticks: give the decisions file written "
            "with this log (<name>_decisions.parquet)"
        )
    ticks = frame_ticks(t, fps, slowdown, most_frames)
    truth = "x_true_x" in log and np.isfinite(log["x_true_x"].to_numpy(float)).all()
    x = _pose(log, "x_true" if truth else "x_hat")
    F_hat = _pose(log, "F_ext_hat")
    F_true = _pose(log, "F_ext_true") if "F_ext_true_x" in log else None
    force = log["contact_force"].to_numpy(float) if "contact_force" in log else None
    ratio = log["iso_ratio"].to_numpy(float) if "iso_ratio" in log else None
    touching = None
    if {"contact_points", "contact_point_x", "contact_point_y"} <= set(log.columns):
        touching = log["contact_points"].to_numpy() > 0
    detected = log["contact_detected"].to_numpy(float) if "contact_detected" in log else None
    limit = np.nan
    if force is not None and ratio is not None and (ratio > 0).any():
        limit = float(np.median(force[ratio > 0] / ratio[ratio > 0]))

    fig = plt.figure(figsize=(9, 4.6), dpi=90)
    scene = fig.add_axes((0.03, 0.08, 0.45, 0.84))
    top = fig.add_axes((0.56, 0.56, 0.41, 0.36))
    bottom = fig.add_axes((0.56, 0.1, 0.41, 0.36), sharex=top)
    if title:
        top.set_title(title, fontsize=9)
    if force is not None:
        top.plot(t, force, color="tab:purple", lw=1.2, label="contact force")
    if np.isfinite(limit):
        top.axhline(limit, color="tab:red", ls=":", label="ISO/TS 15066 limit")
    top.plot(t, np.linalg.norm(F_hat[:, :2], axis=1), color="tab:blue", lw=1, label="|F_hat|")
    top.set_ylabel("force (N)")
    top.legend(fontsize=7, loc="upper left")
    top.grid(alpha=0.3)
    if decisions is not None:
        bottom.plot(t, decisions["p_clamping"], color="tab:orange", lw=1, label="p(clamping)")
        bottom.plot(t, decisions["evidence"], color="tab:green", lw=1, label="evidence")
        acted = np.flatnonzero(decisions["action_name"].astype(str).to_numpy() != "NONE")
        if len(acted):
            k = acted[0]
            bottom.axvline(t[k], color="k", lw=0.8)
            bottom.annotate(
                f"{decisions['action_name'].iloc[k]} ({decisions['reason_name'].iloc[k]})",
                (t[k], 0.05),
                fontsize=7,
            )
        bottom.set_ylim(-0.05, 1.05)
        bottom.legend(fontsize=7, loc="upper left")
    else:  # no monitor: when the body part touched and when the stack detected it
        if touching is not None:
            bottom.step(t, touching.astype(float), color="tab:purple", lw=1, label="touching")
        if detected is not None:
            bottom.step(t, 0.5 * detected, color="tab:blue", label="detected")
        bottom.set_ylim(-0.05, 1.05)
        bottom.set_yticks([])
        if bottom.get_lines():  # a robot's own log may have neither
            bottom.legend(fontsize=7, loc="upper left")
    bottom.set_xlabel("t (s)")
    bottom.grid(alpha=0.3)
    cursors = [ax.axvline(t[0], color="0.2", lw=0.8) for ax in (top, bottom)]
    angles = model.inverse_kinematics(x[ticks])  # every frame's, in one batch
    draw, scene_artists = _scene(scene, model, x[ticks], angles.qa, body)
    q_cl = np.degrees(angles.q_cl)
    arrows = scene.quiver(
        *np.zeros((4, 2 if F_true is not None else 1)),
        color=["k", "tab:blue"][: 2 if F_true is not None else 1],
        angles="xy",
        scale_units="xy",
        scale=1.0 / ARROW_SCALE,
        width=0.006,
    )
    (star,) = scene.plot([], [], "r*", ms=14)
    status = scene.text(0.02, 0.98, "", transform=scene.transAxes, va="top", fontsize=8)
    reason = (
        decisions["action_name"].astype(str) + " (" + decisions["reason_name"].astype(str) + ")"
        if decisions is not None
        else None
    )

    def update(frame: int) -> None:
        k = ticks[frame]
        draw(frame)
        forces = [F_hat[k, :2]] if F_true is None else [F_true[k, :2], F_hat[k, :2]]
        arrows.set_offsets(np.repeat(x[k : k + 1, :2], len(forces), axis=0))
        arrows.set_UVC(*np.array(forces).T)
        if touching is not None and touching[k]:
            star.set_data([log["contact_point_x"].iloc[k]], [log["contact_point_y"].iloc[k]])
        else:
            star.set_data([], [])
        text = f"t = {t[k]:.3f} s, q_cl = " + ", ".join(f"{a:.1f}" for a in q_cl[frame]) + " deg"
        if reason is not None:
            text += f"\n{reason.iloc[k]}"
        elif detected is not None and detected[k]:
            text += "\ncontact detected"
        status.set_text(text)
        for cursor in cursors:
            cursor.set_xdata([t[k], t[k]])

    moving = [*cursors, arrows, star, status, *scene_artists]
    return _write(fig, moving, update, len(ticks), progress, path, fps)


def animate_branches(
    before: pd.DataFrame,
    branches: dict[str, pd.DataFrame],
    model: RobotModel,
    path: str | Path,
    title: str = "",
    fps: float = 20.0,
    slowdown: float = 2.0,
    most_frames: int = 150,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Animate the counterfactual branches of one decision instant side by side: the
    contact up to the instant, then each reaction in its own panel, and the contact
    force of every branch below (MP4 or GIF, by the suffix of ``path``).

    Parameters
    ----------
    before : pandas.DataFrame
        The 1 kHz log up to and including the decision instant (columns of
        :func:`prcontact.data.schema.log_columns`, true pose included).
    branches : dict of str to pandas.DataFrame
        Each branch's log from the tick after the instant, by its panel's title; a
        branch the watchdogs stopped early holds its last tick.
    model : RobotModel
        The robot's geometry.
    path : str or Path
        Output file, ``.mp4`` or ``.gif``.
    title : str
        Above the animation.
    fps, slowdown, most_frames, progress
        As for :func:`animate`.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        For another suffix, no branch, or an empty log.
    """
    path = _animation_path(path)
    if not branches or before.empty:
        raise DatasetError("an animation of branches needs the log before them and a branch")
    longest = max(len(b) for b in branches.values())
    logs = {}
    for name, branch in branches.items():
        # a branch that stopped early keeps its last tick (the robot stood there), one
        # that failed at once the decision instant's
        branch = branch if len(branch) else before.iloc[-1:]
        held = branch.iloc[np.minimum(np.arange(longest), len(branch) - 1)]
        logs[name] = pd.concat([before, held], ignore_index=True)
    t = next(iter(logs.values()))["t"].to_numpy(float)
    t = t[0] + np.arange(len(t)) * (t[1] - t[0] if len(t) > 1 else 0.0)
    ticks = frame_ticks(t, fps, slowdown, most_frames)
    fork = float(before["t"].iloc[-1])
    cols = min(3, len(logs))
    rows = -(-len(logs) // cols)
    fig = plt.figure(figsize=(3.0 * cols, 2.9 * rows + 2.3), dpi=90)
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=[2.9] * rows + [2.3])
    forces = fig.add_subplot(grid[rows, :])
    if title:
        fig.suptitle(title, fontsize=9)
    moving, draws = [], []
    for n, (name, log) in enumerate(logs.items()):
        ax = fig.add_subplot(grid[n // cols, n % cols])
        ax.set_title(name, fontsize=7)
        x = _pose(log, "x_true")[ticks]
        draw, artists = _scene(ax, model, x, model.inverse_kinematics(x).qa, None, labels=False)
        (star,) = ax.plot([], [], "r*", ms=10)
        touching = log["contact_points"].to_numpy()[ticks] > 0
        point = log[["contact_point_x", "contact_point_y"]].to_numpy(float)[ticks]
        draws.append((draw, star, touching, point))
        moving += [*artists, star]
        force = log["contact_force"].to_numpy(float)
        (line,) = forces.plot(
            t[len(before) - 1 :], force[len(before) - 1 :], lw=1, label=name.split("\n")[0]
        )
        ax.title.set_color(line.get_color())  # the panel's title in its line's colour
    force = before["contact_force"].to_numpy(float)
    forces.plot(before["t"], force, color="k", lw=1.2)
    ratio = before["iso_ratio"].to_numpy(float)
    if (ratio > 0).any():
        limit = float(np.median(force[ratio > 0] / ratio[ratio > 0]))
        forces.axhline(limit, color="tab:red", ls=":", label="ISO/TS 15066 limit")
    forces.axvline(fork, color="0.3", lw=0.8, ls="--")
    forces.set_xlabel("t (s)")
    forces.set_ylabel("contact force (N)")
    forces.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    forces.grid(alpha=0.3)
    cursor = forces.axvline(t[0], color="0.2", lw=0.8)
    status = fig.text(0.01, 0.01, "", fontsize=8)
    moving += [cursor, status]
    fig.tight_layout()

    def update(frame: int) -> None:
        for draw, star, touching, point in draws:
            draw(frame)
            star.set_data(
                *([[point[frame, 0]], [point[frame, 1]]] if touching[frame] else [[], []])
            )
        k = ticks[frame]
        cursor.set_xdata([t[k], t[k]])
        when = "before" if t[k] <= fork else "after"
        status.set_text(f"t = {t[k]:.3f} s, {1000 * abs(t[k] - fork):.0f} ms {when} the decision")

    return _write(fig, moving, update, len(ticks), progress, path, fps)


def _scene(
    ax,
    model: RobotModel,
    poses: np.ndarray,
    qa: np.ndarray,
    body: BodyPart | None,
    labels: bool = True,
):
    """The robot's artists, drawn once, and ``draw(frame)`` that moves them to pose
    ``poses[frame]`` (with its active joint angles ``qa[frame]``); ``labels``: the bases'
    names and the chains' legend."""
    E = model.elbows(qa)
    C = model.coupling_points(poses)
    B = np.array([leg.base for leg in model.params.legs])
    reach = 1.3 * float(np.hypot(B[:, 0], B[:, 1]).max())
    if body is not None:
        ax.add_patch(Circle(body.position, body.radius, color="tab:red", alpha=0.4))
    active, passive = [], []
    for i, colour in enumerate(CHAIN_COLOURS):
        active += ax.plot([], [], color=colour, lw=6, solid_capstyle="round", label=f"C{i + 1}")
        passive += ax.plot([], [], color=colour, lw=3, solid_capstyle="round")
        ax.plot(*B[i], "ks", ms=9 if labels else 5)
        if labels:
            ax.annotate(f"B{i + 1}", B[i], textcoords="offset points", xytext=(8, 8))
    (elbows,) = ax.plot([], [], "o", color="white", mec="k", ms=7, ls="none")
    platform = ax.fill([0.0], [0.0], color="0.6", alpha=0.6, ec="k")[0]
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if labels:
        ax.legend(loc="lower right", fontsize=7)

    def draw(frame: int) -> None:
        for i in range(3):
            active[i].set_data(*np.array([B[i], E[frame, i]]).T)
            passive[i].set_data(*np.array([E[frame, i], C[frame, i]]).T)
        elbows.set_data(*E[frame].T)
        platform.set_xy(C[frame])

    return draw, [*active, *passive, elbows, platform]


def _animation_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix not in FORMATS:
        raise ConfigError(f"{path}: an animation is written as {' or '.join(FORMATS)}")
    return path


def _write(fig, moving: list, update, n: int, progress, path: Path, fps: float) -> Path:
    """Render the ``n`` frames, close the figure, and write them atomically to ``path``."""
    try:
        frames = _render(fig, moving, update, n, progress)
    finally:
        plt.close(fig)
    write = _write_gif if path.suffix == ".gif" else _write_mp4
    return write_with(path, lambda tmp: write(tmp, frames, fps))


def _render(fig, moving: list, update, n: int, progress=None) -> list[np.ndarray]:
    """The frames as RGB arrays: the still parts drawn once, then per frame only the
    moving artists over a copy of them (a full redraw costs its text: ~0.3 s a frame)."""
    for artist in moving:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for frame in range(n):
        update(frame)
        canvas.restore_region(background)
        for artist in moving:
            (artist.axes or fig).draw_artist(artist)
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        if progress is not None:
            progress(frame + 1, n)
    return frames


def _write_gif(path: Path, frames: list[np.ndarray], fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(f).quantize(colors=128) for f in frames]
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000.0 / fps),
        loop=0,
    )


def _write_mp4(path: Path, frames: list[np.ndarray], fps: float) -> None:
    try:
        import imageio_ffmpeg
    except ImportError:  # pragma: no cover - depends on the installation
        raise ConfigError(
            "MP4 needs the ffmpeg of imageio-ffmpeg: pip install 'prcontact[report]', or "
            "write a .gif"
        ) from None
    height, width = frames[0].shape[:2]
    # H.264 in yuv420p (even sizes) plays in every browser and player
    even = [f[: height - height % 2, : width - width % 2] for f in frames]
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (even[0].shape[1], even[0].shape[0]),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        output_params=["-f", "mp4"],
        macro_block_size=1,
    )
    writer.send(None)
    for frame in even:
        writer.send(np.ascontiguousarray(frame))
    writer.close()
