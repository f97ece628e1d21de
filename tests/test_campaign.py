"""Campaigns and the dataset: catalogue, events, counterfactuals, parallel and resumable
runs (joblib, Dask), bit-identical data, validated loading."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from prcontact.cli import main
from prcontact.data.schema import TABLES, check_columns
from prcontact.data.store import CampaignStore, load_dataset
from prcontact.errors import ConfigError, DatasetError
from prcontact.robot import RobotModel, load_robot
from prcontact.sim.campaign import (
    CampaignConfig,
    Counterfactuals,
    Ranges,
    catalogue,
    load_campaign,
)
from prcontact.sim.config import BenchConfig
from prcontact.sim.episode import run_event
from prcontact.sim.runner import load_inputs, run_campaign
from prcontact.sim.scenario import planned_motion

from conftest import IMES_TOML, ROOT, tiny_campaign

CONFIGS = ROOT / "configs"


@pytest.fixture(scope="module")
def sets():
    return load_robot(IMES_TOML, "model"), load_robot(IMES_TOML, "plant")


def table_hashes(directory):
    manifest = json.loads((directory / "manifest.json").read_text())
    return {name: entry["sha256"] for name, entry in manifest["tables"].items()}


PAPER = load_campaign(CONFIGS / "paper.toml")


def test_campaign_file_states_the_defaults():
    assert load_campaign(CONFIGS / "campaign.toml") == CampaignConfig()
    assert CampaignConfig().workspace.count >= 24


def test_the_papers_campaign_lists_its_three_configurations():
    assert [c.name for c in PAPER.configurations] == ["centre", "right_ccw", "left_cw"]
    assert PAPER.workspace is None and PAPER.repetitions == 8
    # everything else is the default campaign's, but the speeds of the paper's data
    assert PAPER.ranges.speed == (0.05, 0.45) and CampaignConfig().ranges.speed == (0.05, 1.5)
    listed = dict(configurations=PAPER.configurations, workspace=None)
    ranges = replace(CampaignConfig().ranges, speed=PAPER.ranges.speed)
    assert replace(CampaignConfig(), name="paper", repetitions=8, ranges=ranges, **listed) == PAPER
    with pytest.raises(ConfigError, match=r"configurations are not drawn yet"):
        catalogue(CampaignConfig(), load_robot(IMES_TOML, "plant"), BenchConfig())


def test_bad_campaign_keys_are_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("repetitons = 2\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: unknown key 'repetitons'"):
        load_campaign(bad)
    bad.write_text('collisions = ["leg4_active"]\n')
    with pytest.raises(ConfigError, match=r"unknown robot body 'leg4_active'"):
        load_campaign(bad)
    bad.write_text('[[configurations]]\nname = "a"\nxy = [0.0]\n')
    with pytest.raises(ConfigError, match=r"configurations\[0\]\.xy' must be a list of 2"):
        load_campaign(bad)


def test_catalogue_is_deterministic_and_draws_within_the_ranges(sets):
    _, plant = sets
    config = replace(PAPER, repetitions=2)
    runs = catalogue(config, plant, BenchConfig())
    again = catalogue(config, plant, BenchConfig())
    assert [r.scenario for r in runs] == [r.scenario for r in again]
    assert len(runs) == 3 * 10 * 2
    assert len({r.scenario.name for r in runs}) == len(runs)
    assert len({r.scenario.seed for r in runs}) == len(runs)
    cases = {r.case for r in runs}
    assert len(cases) == 10 and {"clamping_leg1", "collision_platform"} <= cases
    for r in runs:
        s = r.scenario
        assert config.ranges.speed[0] <= s.speed <= config.ranges.speed[1]
        assert config.ranges.stiffness[0] <= s.stiffness[0] <= config.ranges.stiffness[1]
        if s.contact.kind == "collision":
            assert s.contact.body_part in config.ranges.collision_body_parts
        else:
            assert s.contact.body_part == "hand"


@pytest.mark.parametrize(
    ("name", "speeds", "direction", "opening"),
    [
        ("icra2023", (0.4, 0.9), "path", "chain_joints"),
        ("iros2023", (0.05, 0.42), "force", "platform_rotation"),
    ],
)
def test_the_real_robots_protocols_are_campaigns(name, speeds, direction, opening):
    """The published protocols (docs/sources.md): their speeds and stiffnesses, every
    case, and IROS 2023's reactions in its stack."""
    inputs = load_inputs(CONFIGS / f"{name}.toml")
    config = inputs.config
    assert config.ranges.speed == speeds and config.ranges.stiffness == (100.0, 2000.0)
    assert len(config.collisions) == 7 and len(config.clampings) == 3
    reactions = inputs.bench.stack.reactions
    assert (reactions.retraction_direction, reactions.opening_variant) == (direction, opening)
    # the authors' detector
    stack = inputs.bench.stack
    assert stack.observer.kind == "momentum" and stack.observer.gain == (20.0, 20.0, 20.0)
    assert stack.detection.threshold == (10.0, 10.0, 1.0)
    assert stack.detection.inertial_relative == 0.0
    runs = catalogue(config, inputs.plant, inputs.bench)
    assert len(runs) == len(config.configurations) * 10
    assert all(speeds[0] <= r.scenario.speed <= speeds[1] for r in runs)


@pytest.mark.parametrize("speed", [0.45, 1.0, 1.5])
def test_a_run_reaches_its_speed_before_the_contact(sets, speed):
    """Up to SafePR's 1.5 m/s: a run too fast for the stack's 2 m/s^2 accelerates harder,
    so that the platform is at (nearly) its speed where the contact is placed; at the
    default campaign's speeds the stack's limits stay."""
    _, plant = sets
    config = replace(PAPER, repetitions=1, ranges=replace(PAPER.ranges, speed=(speed, speed)))
    bench = BenchConfig()
    runs = catalogue(config, plant, bench)[:10]  # the first configuration's ten cases
    for run in runs:
        s = run.scenario
        path = planned_motion(s, bench)
        reached = np.hypot(path[:, 4], path[:, 5])
        contact = round(s.contact.t_contact * (len(path) - 1))
        # the limit is per axis: along a diagonal the platform is faster still
        assert reached[contact] >= 0.95 * speed, (run.case, reached[contact])
        if speed <= 0.45:
            assert s.acceleration is None
        else:
            assert s.acceleration == pytest.approx(speed**2 / (2 * 0.6 * 0.1))


def test_a_run_gives_a_detected_event_with_labels_and_counterfactuals(sets):
    model, plant = sets
    config = replace(
        PAPER,
        repetitions=1,
        collisions=("platform",),
        clampings=(),
        ranges=Ranges(speed=(0.4, 0.4)),
        counterfactuals=Counterfactuals(step=0.02, horizon=0.04, duration=0.15),
    )
    run = catalogue(config.quick(), plant, BenchConfig())[0]
    result = run_event(run, model, plant, BenchConfig(), config)
    e = result.event
    assert e["detected"] and e["contact_type"] == "collision" and e["target"] == "platform"
    assert 0.0 <= e["detection_delay"] < 0.05
    s = result.samples
    assert len(s) == e["n_samples"]
    assert (s["configuration"] == "centre").all() and (s["chain"] == -1).all()
    assert s["t"].iloc[0] == pytest.approx(e["t_first_contact"] - 0.2, abs=1e-9)
    assert s["after_detection"].sum() > 0
    cf = result.counterfactuals
    # decision instants x (none, retraction, zero-g, 3 openings x 2 variants)
    assert len(cf) == 3 * 9
    assert set(cf.loc[cf.reaction.str.startswith("structure"), "variant"]) == {
        "chain_joints",
        "platform_rotation",
    }
    first = cf[(cf.decision == 0) & (cf.variant == "")].set_index("reaction")
    # a retraction frees the arm; going on keeps pushing it
    assert first.loc["retraction", "release_time"] < 0.15
    assert np.isnan(first.loc["none", "release_time"])
    assert first.loc["none", "peak_force"] >= first.loc["retraction", "peak_force"]
    # the rows have the schema's columns, no more, no fewer, of its types
    check_columns(s, "samples", "the samples")
    check_columns(pd.DataFrame([e]), "events", "the event row")
    check_columns(cf, "counterfactuals", "the counterfactuals")
    with pytest.raises(DatasetError, match=r"columns \['extra'\] are not in the events schema"):
        check_columns(pd.DataFrame([{**e, "extra": 1.0}]), "events", "a row")
    with pytest.raises(DatasetError, match=r"missing columns \['fraction'\]"):
        check_columns(cf.drop(columns="fraction"), "counterfactuals", "a row")


# `prcontact simulate` in a process that SIGKILLs itself while writing its second run: all
# of that run's files are written into the store's temporary directory, and the rename
# that would finish it never happens. A fixed point of the campaign, whatever the time
# the process takes to start or to simulate.
KILLED_WHILE_WRITING = """
import os, signal, sys

finished = []


def or_die(move):
    def move_or_die(src, dst, *args, **kwargs):
        if os.path.basename(os.fspath(src)).startswith(".tmp-"):  # a finished run's move
            if finished:
                os.kill(os.getpid(), signal.SIGKILL)
            finished.append(os.fspath(dst))
        return move(src, dst, *args, **kwargs)

    return move_or_die


os.rename, os.replace = or_die(os.rename), or_die(os.replace)
from prcontact.cli import main

sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_run_the_watchdogs_stopped_is_a_valid_event_row(sets):
    """A failed run (a singular pose, say) keeps the campaign going: its event row has no
    samples but every required field, the body part's ISO/TS 15066 limit included."""
    from prcontact.sim.episode import failed_event

    bench = BenchConfig()
    for run in catalogue(PAPER, sets[1], bench)[:10]:
        result = failed_event(
            run, f"scenario {run.scenario.name}: the plant pose is singular", bench
        )
        check_columns(pd.DataFrame([result.event]), "events", "a failed run")
        part = bench.body_parts.get(run.scenario.contact.body_part)
        collision = run.scenario.contact.kind == "collision"
        assert result.event["iso_limit"] == (
            part.transient_limit if collision else part.quasi_static_limit
        )


def test_campaign_is_resumable_after_a_kill_and_bit_identical(tmp_path):
    campaign = tiny_campaign(tmp_path)
    whole = tmp_path / "whole"
    run_campaign(campaign, whole, n_jobs=1, progress=False)
    # a second campaign, killed while writing its second run, then resumed
    killed = tmp_path / "killed"
    process = subprocess.run(
        [
            sys.executable,
            "-c",
            KILLED_WHILE_WRITING,
            "simulate",
            "--config",
            str(campaign),
            "--out",
            str(killed),
            "--n-jobs",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert process.returncode == -signal.SIGKILL, (
        f"not killed while writing its second run (exit {process.returncode}): "
        f"{process.stderr[-2000:]}"
    )
    assert not (killed / "manifest.json").exists()
    runs = killed / "runs"
    finished = [p for p in runs.iterdir() if not p.name.startswith(".")]
    partial = [p for p in runs.iterdir() if p.name.startswith(".tmp-")]
    # the first run is finished; the second, written whole but not renamed, is not one
    assert len(finished) == 1 and len(partial) == 1
    assert {f.name for f in finished[0].iterdir()} == {
        "samples.parquet",
        "counterfactuals.parquet",
        "event.json",
    }
    assert (whole / "runs" / finished[0].name).is_dir()
    second = [
        r.name for r in (whole / "runs").iterdir() if partial[0].name.startswith(f".tmp-{r.name}-")
    ]
    assert len(second) == 1 and second[0] != finished[0].name
    assert {f.name for f in partial[0].iterdir()} == {
        "samples.parquet",
        "counterfactuals.parquet",
        "event.json",
    }
    manifest = run_campaign(campaign, killed, n_jobs=2, progress=False)
    assert manifest["timing"]["runs_before"] == 1 and manifest["timing"]["runs_now"] == 2
    assert [p.name for p in runs.iterdir() if p.name.startswith(".")] == []  # cleaned up
    assert table_hashes(killed) == table_hashes(whole)
    assert "warnings" not in manifest and len(manifest["code"]) == 1  # the same code
    # and the same seed gives the same data when run from scratch once more
    again = tmp_path / "again"
    run_campaign(campaign, again, n_jobs=1, progress=False)
    assert table_hashes(again) == table_hashes(whole)


@pytest.mark.slow
def test_campaign_runs_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    campaign = tiny_campaign(tmp_path)
    local = tmp_path / "local"
    run_campaign(campaign, local, n_jobs=1, progress=False)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = tmp_path / "dask"
        run_campaign(campaign, remote, scheduler=cluster.scheduler_address, progress=False)
    assert table_hashes(remote) == table_hashes(local)


def test_a_directory_of_another_campaign_is_refused(tmp_path):
    out = tmp_path / "out"
    run_campaign(tiny_campaign(tmp_path), out, progress=False)
    other = tiny_campaign(tmp_path, "other.toml", cases='["platform"]')
    with pytest.raises(DatasetError, match="holds another campaign"):
        run_campaign(other, out, progress=False)


def test_a_changed_stack_file_is_another_campaign_and_a_comment_is_not(tmp_path):
    """The campaign's identity is the loaded bench, the stack's own file included."""
    for name in ("bench.toml", "stack.toml"):
        (tmp_path / name).write_text((ROOT / "configs" / name).read_text())
    campaign = tiny_campaign(tmp_path, cases='["platform"]')
    campaign.write_text(
        campaign.read_text().replace(str(ROOT / "configs" / "bench.toml"), "bench.toml")
    )
    out = tmp_path / "out"
    run_campaign(campaign, out, progress=False)
    bench = tmp_path / "bench.toml"
    bench.write_text("# a comment changes no setting\n" + bench.read_text())
    again = run_campaign(campaign, out, progress=False)  # resumed: nothing to run
    assert again["timing"]["runs_now"] == 0 and again["timing"]["runs_before"] == 2
    stack = tmp_path / "stack.toml"
    stack.write_text(
        stack.read_text().replace("threshold = [10.3, 11.0, 1.34]", "threshold = [8.0, 8.0, 1.0]")
    )
    with pytest.raises(DatasetError, match="holds another campaign"):
        run_campaign(campaign, out, progress=False)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dataset")
    out = tmp / "data"
    run_campaign(tiny_campaign(tmp), out, progress=False)
    return out


def test_loader_reads_a_valid_dataset(dataset_dir):
    data = load_dataset(dataset_dir)
    assert len(data.events) == 3
    assert set(data.samples["event_id"]) == set(data.events["event_id"])
    for name, columns in TABLES.items():
        assert list(getattr(data, name).columns) == [c.name for c in columns]
    assert data.manifest["campaign"]["campaign"]["name"] == "tiny"
    assert data.manifest["packages"]["mujoco"].startswith("4.")
    assert set(data.counterfactuals["reaction"]) == {
        "none",
        "retraction",
        "structure_opening_1",
        "structure_opening_2",
        "structure_opening_3",
        "zero_g",
    }


def _copy(dataset_dir, tmp_path):
    target = tmp_path / "copy"
    target.mkdir()
    for f in dataset_dir.glob("*.*"):
        (target / f.name).write_bytes(f.read_bytes())
    return target


def _rewrite(path, frame):
    frame.to_parquet(path, index=False)


def test_loader_names_what_is_wrong(dataset_dir, tmp_path):
    d = _copy(dataset_dir, tmp_path)
    samples = pd.read_parquet(d / "samples.parquet")
    tampered = samples.copy()
    tampered.loc[0, "qa_1"] += 1e-6
    _rewrite(d / "samples.parquet", tampered)
    with pytest.raises(DatasetError, match="SHA-256 does not match the manifest"):
        load_dataset(d)
    _rewrite(d / "samples.parquet", samples.drop(columns=["F_ext_hat_x", "chain"]))
    with pytest.raises(DatasetError, match=r"missing columns \['F_ext_hat_x', 'chain'\]"):
        load_dataset(d, verify_hashes=False)
    broken = samples.copy()
    broken["qa_1"] = broken["qa_1"].astype(str)
    broken.loc[3, "F_ext_hat_y"] = np.nan
    _rewrite(d / "samples.parquet", broken)
    with pytest.raises(
        DatasetError,
        match=r"wrong types: qa_1 .*NaN in required columns: "
        r"F_ext_hat_y \(1 rows\)",
    ):
        load_dataset(d, verify_hashes=False)
    (d / "samples.parquet").write_text("event_id,qa_1\n0,0.1\n")
    with pytest.raises(DatasetError, match=r"samples\.parquet: not valid Parquet .*simulate"):
        load_dataset(d, verify_hashes=False)
    (d / "manifest.json").write_text("[]")
    with pytest.raises(DatasetError, match=r"not a prcontact\.dataset manifest of version"):
        load_dataset(d)
    (d / "manifest.json").unlink()
    with pytest.raises(DatasetError, match=r"no manifest\.json"):
        load_dataset(d)


def test_an_out_directory_that_is_a_file_or_damaged_is_refused(tmp_path):
    file = tmp_path / "file"
    file.write_text("not a directory")
    with pytest.raises(DatasetError, match="is a file, not a directory; use another --out"):
        CampaignStore(file).prepare({})
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "campaign.json").write_text('{"campaign": ')
    with pytest.raises(DatasetError, match=r"campaign\.json: not valid JSON .*use another --out"):
        CampaignStore(damaged).prepare({})


def test_a_campaign_names_its_missing_robot_file(tmp_path):
    campaign = tmp_path / "campaign.toml"
    campaign.write_text('robot = "lost.toml"\n')
    with pytest.raises(ConfigError, match=r"campaign\.toml: its robot file .*lost\.toml does"):
        load_inputs(campaign)


def test_dataset_summary_and_simulate_commands(dataset_dir, tmp_path, capsys):
    assert (
        main(["dataset", "summary", str(dataset_dir), "--figure", str(tmp_path / "summary.png")])
        == 0
    )
    out = capsys.readouterr().out
    assert "collision_platform" in out and "clamping_leg1" in out and "detected_samples" in out
    assert (tmp_path / "summary.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["simulate", "--n-jobs", "0"]) == 2
    assert "--n-jobs must be" in capsys.readouterr().err
    assert main(["dataset", "summary", str(tmp_path / "nothing")]) == 2


def workspace_campaign(tmp_path, table: str, name: str = "ws.toml"):
    path = tiny_campaign(tmp_path, name)
    text = path.read_text()
    start = text.index("[[configurations]]")
    end = text.index("[ranges]")
    path.write_text(text[:start] + table + "\n" + text[end:])
    return path


def test_a_workspace_campaign_draws_its_configurations(tmp_path):
    """Space-filling poses within the bounds, away from singularities by the plant's own
    measure, each taking every contact; the same on every load; recorded in the
    campaign's definition."""
    table = "[workspace]\ncount = 4\nseed = 3\nradius = 0.1\nphi_deg = [-10.0, 10.0]\n"
    inputs = load_inputs(workspace_campaign(tmp_path, table))
    drawn = inputs.config.configurations
    assert [c.name for c in drawn] == ["w00", "w01", "w02", "w03"]
    poses = np.array([c.pose for c in drawn])
    assert np.all(np.hypot(poses[:, 0], poses[:, 1]) <= 0.1)
    assert np.all(np.abs(np.degrees(poses[:, 2])) <= 10.0)
    assert len({tuple(p) for p in poses.round(4)}) == 4
    measure = RobotModel(inputs.plant).singularity_measure(poses)
    assert np.all(measure.platform >= 0.5) and np.all(measure.legs >= 0.3)
    assert len(catalogue(inputs.config, inputs.plant, inputs.bench)) == 4 * 3  # every case
    assert load_inputs(workspace_campaign(tmp_path, table)).config.configurations == drawn
    recorded = inputs.definition["campaign"]["configurations"]
    assert [c["name"] for c in recorded] == ["w00", "w01", "w02", "w03"]
    other = load_inputs(workspace_campaign(tmp_path, table.replace("seed = 3", "seed = 4")))
    assert other.config.configurations != drawn


def test_a_workspace_that_cannot_be_met_says_which_keys_to_change(tmp_path):
    impossible = "[workspace]\ncount = 2\nmin_platform_measure = 50.0\n"
    with pytest.raises(ConfigError, match=r"only 0 of 2 configurations .* lower count"):
        load_inputs(workspace_campaign(tmp_path, impossible))
    both = tiny_campaign(tmp_path, "both.toml")
    both.write_text(both.read_text() + "\n[workspace]\ncount = 2\n")
    with pytest.raises(ConfigError, match="not both"):
        load_campaign(both)


def test_runs_of_other_code_are_named_on_resume(tmp_path):
    """A kept campaign simulated by other code (a fingerprint of the simulating sources
    is recorded) is reused with a warning, and a resume mixing two versions says so."""
    from prcontact.sim.runner import code_fingerprint

    campaign, out = tiny_campaign(tmp_path, cases='["platform"]'), tmp_path / "c"
    assert "warnings" not in run_campaign(campaign, out, progress=False)
    (out / "code.json").write_text(json.dumps({"fingerprints": ["0" * 16]}))
    manifest = run_campaign(campaign, out, progress=False)
    assert manifest["code"] == ["0" * 16]
    assert "simulated by other code than this" in manifest["warnings"][0]
    shutil.rmtree(next((out / "runs").iterdir()))  # one run to simulate again
    manifest = run_campaign(campaign, out, progress=False)
    assert manifest["code"] == ["0" * 16, code_fingerprint()]
    assert "2 versions of the code" in manifest["warnings"][0]
