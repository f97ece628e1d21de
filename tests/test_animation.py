"""Animations of a contact: frames of a real simulated run, MP4 and GIF, bad input."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from prcontact.errors import ConfigError, DatasetError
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
    # prcontact's own errors: the CLI prints them as one line, no traceback
    with pytest.raises(ConfigError, match=r"\.mp4 or \.gif"):
        animate(log, model, tmp_path / "run.avi")
    decisions = log[["t"]].iloc[:10]
    with pytest.raises(DatasetError, match="decisions file written with this log"):
        animate(log, model, tmp_path / "run.gif", decisions)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_a_log_without_truth_or_contact_columns_animates(run, tmp_path):
    """A real robot's log has the stack's estimates only."""
    log, model, _ = run
    robot_side = log[[c for c in log.columns if c.startswith(("t", "x_hat", "F_ext_hat", "mode"))]]
    path = animate(robot_side, model, tmp_path / "robot.gif", fps=5, slowdown=1.0)
    assert len(_gif_frames(path)) == 5


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A tiny campaign's file and dataset (a platform collision, a passive-link collision
    and a clamping, with short branches)."""
    from prcontact.sim.runner import run_campaign

    from conftest import tiny_campaign

    tmp = tmp_path_factory.mktemp("campaign")
    path = tiny_campaign(tmp)
    run_campaign(path, tmp / "data", progress=False)
    return path, tmp / "data"


def test_logged_branches_are_the_branches_the_dataset_scored(campaign):
    from prcontact.data.store import load_dataset
    from prcontact.sim.campaign import catalogue
    from prcontact.sim.episode import run_event
    from prcontact.sim.runner import load_inputs

    path, data = campaign
    inputs = load_inputs(path)
    stored = load_dataset(data)
    clamping = int(
        stored.events.loc[stored.events["contact_type"] == "clamping", "event_id"].iloc[0]
    )
    run = catalogue(inputs.config, inputs.plant, inputs.bench)[clamping]
    result = run_event(run, inputs.model, inputs.plant, inputs.bench, inputs.config, 1)
    rows = stored.counterfactuals[stored.counterfactuals["event_id"] == clamping]
    # logging the branches changes none of their outcomes, nor the event's samples
    for column in ("peak_force", "final_force", "impulse", "release_time", "fraction"):
        np.testing.assert_array_equal(
            result.counterfactuals[column].to_numpy(), rows[column].to_numpy()
        )
    samples = stored.samples[stored.samples["event_id"] == clamping]
    np.testing.assert_array_equal(result.samples["qa_1"], samples["qa_1"])
    at = rows[rows["decision"] == 1]
    assert len(result.branch_logs) == len(at)
    ticks = round(inputs.config.counterfactuals.duration / 1e-3)
    start = result.event["t_detection"] + at["t_after_detection"].iloc[0] + 1e-3
    for row in at.itertuples():
        log = result.branch_logs[(row.reaction, row.variant)]
        assert len(log) == ticks and log["t"].iloc[0] == pytest.approx(start, abs=1e-9)
        # the outcome is that of the logged forces
        assert log["contact_force"].iloc[-1] == pytest.approx(row.final_force, abs=1e-12)
        assert max(log["contact_force"].max(), row.force_at_decision) == pytest.approx(
            row.peak_force, abs=1e-12
        )
        assert np.isfinite(log["F_ext_true_x"]).all()


def test_an_events_branches_side_by_side(campaign, tmp_path):
    from prcontact.errors import ConfigError
    from prcontact.pipeline.animation import animate_event_branches

    path, data = campaign
    gif = animate_event_branches(data, 2, path, tmp_path / "branches.gif", decision=0)
    frames = _gif_frames(gif)
    assert len(frames) > 10 and frames[0].shape[:2] == (990, 810)  # 3 x 3 panels and forces
    assert np.abs(frames[-1] - frames[0]).mean() > 0.5  # the branches move apart
    with pytest.raises(ConfigError, match="choose --decision below"):
        animate_event_branches(data, 2, path, tmp_path / "b.gif", decision=99)
    other = tmp_path / "other.toml"
    other.write_text(path.read_text().replace("seed = 7", "seed = 8"))
    with pytest.raises(ConfigError, match="was not made by"):
        animate_event_branches(data, 2, other, tmp_path / "b.gif")
    assert not (tmp_path / "b.gif").exists()
