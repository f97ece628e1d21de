"""Animations of a contact: frames of a real simulated run, MP4 and GIF, bad input."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from prcontact.report.animation import BodyPart, animate, frame_ticks
from prcontact.robot import RobotModel, load_robot
from prcontact.sim.bench import run_scenario
from prcontact.sim.config import BenchConfig
from prcontact.sim.scenario import ContactSpec, Scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    """A collision with the platform: the robot moves, touches the arm and goes on."""
    robot = ROOT / "configs" / "imes_3rrr.toml"
    model, plant = load_robot(robot, "model"), load_robot(robot, "plant")
    scenario = Scenario(
        "collision",
        (0.0, 0.0, 0.0),
        (-0.3, 0.0, 0.0),
        speed=0.4,
        duration=1.0,
        contact=ContactSpec("collision", "lower_arm", "platform", t_contact=0.4),
    )
    log = run_scenario(scenario, model, plant, BenchConfig())
    human = log.human
    body = BodyPart(human.part, tuple(human.position), human.spec.radius)
    return log.frame(), RobotModel(plant), body


def _gif_frames(path: Path) -> list[np.ndarray]:
    image = Image.open(path)
    frames = []
    for k in range(image.n_frames):
        image.seek(k)
        frames.append(np.asarray(image.convert("RGB"), dtype=float))
    return frames


def test_frames_follow_the_playback_speed():
    t = np.arange(2000) * 1e-3
    ticks = frame_ticks(t, fps=20, slowdown=2.0, most=1000)
    assert len(ticks) == 80 and ticks[0] == 0 and np.all(np.diff(ticks) == 25)
    assert len(frame_ticks(t, fps=20, slowdown=2.0, most=30)) == 30  # a long log plays faster
    with pytest.raises(ValueError, match="no ticks"):
        frame_ticks(t[:0], 20, 2.0, 10)
    with pytest.raises(ValueError, match="must be positive"):
        frame_ticks(t, 0.0, 2.0, 10)


def test_gif_shows_the_robot_moving(run, tmp_path):
    log, model, body = run
    path = animate(log, model, tmp_path / "run.gif", body=body, fps=10, slowdown=1.0)
    frames = _gif_frames(path)
    assert len(frames) == len(frame_ticks(log["t"].to_numpy(), 10, 1.0, 150)) == 10
    height, width, _ = frames[0].shape
    assert (width, height) == (810, 414)
    assert all(f.std() > 10.0 for f in frames)  # not blank
    # the robot moved 0.3 m: the scene differs between the first and the last frame,
    # while the time series beside it stay (only their cursor moves)
    scene = (slice(None), slice(0, width // 2))
    assert np.abs(frames[0][scene] - frames[-1][scene]).mean() > 1.0


def test_mp4_has_every_frame(run, tmp_path):
    log, model, body = run
    path = animate(log, model, tmp_path / "run.mp4", body=body, fps=10, slowdown=1.0)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = list(reader)
    assert meta["fps"] == 10 and meta["size"] == (810, 414) and len(frames) == 10


def test_bad_input_is_refused_with_the_fix(run, tmp_path):
    log, model, _ = run
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        animate(log, model, tmp_path / "run.avi")
    decisions = log[["t"]].iloc[:10]
    with pytest.raises(ValueError, match="decisions file written with this log"):
        animate(log, model, tmp_path / "run.gif", decisions)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_a_log_without_truth_or_contact_columns_animates(run, tmp_path):
    """A real robot's log has the stack's estimates only."""
    log, model, _ = run
    robot_side = log[[c for c in log.columns if c.startswith(("t", "x_hat", "F_ext_hat", "mode"))]]
    path = animate(robot_side, model, tmp_path / "robot.gif", fps=5, slowdown=1.0)
    assert len(_gif_frames(path)) == 5
