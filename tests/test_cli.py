"""The command line: help everywhere, one-line errors with exit code 2, the main job."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from prcontact.cli import main
from prcontact.data.store import load_dataset
from prcontact.errors import DatasetError
from prcontact.learn.features import add_time_course
from prcontact.learn.model_file import model_inputs
from prcontact.learn.units import classified_samples
from prcontact.monitor.config import MonitorConfig
from prcontact.monitor.kernels import PackedEnsemble
from prcontact.monitor.networks import load_model
from prcontact.monitor.replay import MCAP_MAGIC
from prcontact.robot import load_robot

from conftest import IMES_TOML, ROOT

COMMANDS = [
    [],
    ["robot"],
    ["robot", "pose"],
    ["robot", "params"],
    ["reproduce"],
    ["monitor"],
    ["monitor", "replay"],
]


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "prcontact")
def test_every_command_has_help(command, capsys):
    assert main([*command, "--help"]) == 0
    assert "Usage" in capsys.readouterr().out


def test_a_command_without_its_extra_names_the_extra(monkeypatch, capsys):
    # as on a robot PC with the core install alone: no DDS binding
    loaded = [m for m in sys.modules if m == "cyclonedds" or m.startswith("cyclonedds.")]
    for module in {"cyclonedds", *loaded}:  # a module already imported is found directly
        monkeypatch.setitem(sys.modules, module, None)
    for module in ("prcontact.monitor.live", "prcontact.monitor.ros2"):
        monkeypatch.delitem(sys.modules, module, raising=False)
    assert main(["monitor", "live"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "prcontact: error: this command needs cyclonedds, which is not installed; "
        "pip install 'prcontact[live]'\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["robot", "pose", "--bogus"], "No such option: --bogus"),
        (["robot", "pose", "abc"], "Invalid value for 'x'"),
        (["robot", "pose", "--config", "missing.toml"], "missing.toml: no such file"),
        (["robot", "pose", "2.0", "0", "0"], "out of reach of leg 1"),
        (["robot", "params", "--set", "real"], "has no parameter set 'real'"),
        (["nonsense"], "No such command"),
        (["animate", "--decision", "2"], "--decision and --campaign go with --branches"),
        (["animate", "--branches"], "--branches animates a campaign event: give --event ID"),
        # the log is checked before the models: the first error is the one the user made
        (["monitor", "replay", "missing.parquet", "--models", "none"], "no such file"),
        (["monitor", "replay", "{toml}"], "replay reads .parquet logs and .mcap bags"),
        (["monitor", "replay", "{broken}.parquet", "--models", "none"], "not valid Parquet"),
        (["monitor", "replay", "{broken}.mcap", "--models", "none"], "not an MCAP file"),
        (["monitor", "replay", "{damaged}", "--models", "none"], "a damaged MCAP file"),
        (["simulate-one", "--chain", "4"], "Invalid value for '--chain'"),
    ],
)
def test_bad_input_gives_one_line_and_exit_code_2(args, message, capsys, tmp_path):
    broken = tmp_path / "broken"
    for suffix in (".parquet", ".mcap"):
        broken.with_suffix(suffix).write_text("t,qa_1\n0.0,1.0\n")
    damaged = tmp_path / "damaged.mcap"  # starts as an MCAP file, then garbage
    damaged.write_bytes(MCAP_MAGIC + bytes(range(256)))
    toml = str(ROOT / "configs" / "monitor.toml")
    args = [a.format(broken=broken, damaged=damaged, toml=toml) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("prcontact: error: ")
    assert message in err
    assert err.count("\n") == 1
    assert "Traceback" not in err


# every command's option (or argument) that names an input, and what it names: a TOML,
# Parquet or JSON file, or a directory of a kind (a campaign's dataset, the model files, an
# evaluation, scenario files); "{log}" is a valid 1 kHz log, "{models}" any directory
INPUTS = [
    (["robot", "pose", "--config"], "toml"),
    (["robot", "params", "--config"], "toml"),
    (["simulate-one"], "toml"),
    (["simulate-one", "--robot"], "toml"),
    (["simulate-one", "--bench"], "toml"),
    (["simulate-one", "--monitor"], "models"),
    (["simulate-one", "--monitor", "{models}", "--monitor-config"], "toml"),
    (["animate"], "parquet"),
    (["animate", "{log}", "--decisions"], "parquet"),
    (["animate", "--robot"], "toml"),
    (["animate", "--event", "0", "--data"], "dataset"),
    (["animate", "--branches", "--event", "0", "--data"], "campaign"),
    (["simulate", "--config"], "toml"),
    (["simulate", "--monitor"], "models"),
    (["simulate", "--monitor", "{models}", "--monitor-config"], "toml"),
    (["train", "--data"], "dataset"),
    (["train", "--robot"], "toml"),
    (["evaluate", "--data"], "dataset"),
    (["evaluate", "--robot"], "toml"),
    (["evaluate", "--bench"], "toml"),
    (["report", "--evaluation"], "evaluation"),
    (["report", "--robot"], "toml"),
    (["compare", "--evaluation"], "evaluation"),
    (["monitor", "replay"], "parquet"),
    (["monitor", "replay", "{log}", "--stack"], "toml"),
    (["monitor", "replay", "{log}", "--stack", "{no_imu}", "--config"], "toml"),
    (["monitor", "replay", "{log}", "--stack", "{no_imu}", "--models"], "models"),
    (["dataset", "summary"], "dataset"),
    (["reproduce", "--config"], "toml"),
    (["reproduce", "--bench"], "toml"),
    (["reproduce", "--scenarios"], "scenarios"),
    (["reproduce", "--campaign"], "toml"),
    (["reproduce", "--test-campaign"], "toml"),
    (["reproduce", "--monitor-config"], "toml"),
]
NOT_UTF8 = bytes(range(256)) * 4  # neither TOML, JSON nor Parquet

# what a directory of each kind holds where it is corrupt
CORRUPT_IN = {
    "dataset": ["manifest.json"],
    "campaign": ["campaign.json"],
    "models": list(MonitorConfig().model_files()),
    "evaluation": ["predictions.parquet", "evaluation.json"],
    "scenarios": ["scenario.toml"],
}


def _bad_input(kind: str, case: str, tmp_path: Path) -> Path:
    path = tmp_path / ("input" if kind in CORRUPT_IN else f"input.{kind}")
    if case == "empty":
        path.mkdir() if kind in CORRUPT_IN else path.write_bytes(b"")
    elif case == "corrupt" and kind in CORRUPT_IN:
        path.mkdir()
        for name in CORRUPT_IN[kind]:
            (path / name).write_bytes(NOT_UTF8)
    elif case == "corrupt":
        path.write_bytes(NOT_UTF8)
    return path


@pytest.mark.parametrize("case", ["missing", "empty", "corrupt"])
@pytest.mark.parametrize(
    ("command", "kind"), INPUTS, ids=[" ".join(c) + f" {k}" for c, k in INPUTS]
)
def test_a_bad_input_file_is_named_before_any_work(
    command, kind, case, tmp_path, capsys, monkeypatch
):
    log = tmp_path / "log.parquet"
    columns = ["t", *(f"{v}_{i}" for v in ("qa", "qp", "tau_meas") for i in (1, 2, 3))]
    pd.DataFrame({c: [0.0, 0.001] for c in columns}).to_parquet(log)
    fill = {"log": log, "models": tmp_path, "no_imu": ROOT / "configs" / "stack_without_imu.toml"}
    bad = _bad_input(kind, case, tmp_path)
    work = tmp_path / "work"  # where the commands write their results by default
    work.mkdir()
    monkeypatch.chdir(work)
    assert main([*(a.format(**fill) for a in command), str(bad)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("prcontact: error: ") and err.count("\n") == 1
    assert str(bad) in err
    assert "Traceback" not in out + err
    assert not list(work.iterdir())  # it failed on the input, before any work


# every command that writes a directory of results
WRITERS = [
    ["simulate-one"],
    ["simulate"],
    ["train"],
    ["evaluate"],
    ["report"],
    ["compare"],
    ["monitor", "replay", "{log}"],
    ["reproduce"],
]


@pytest.mark.parametrize("where", ["file", "under a file"])
@pytest.mark.parametrize("command", WRITERS, ids=lambda c: " ".join(c))
def test_an_output_directory_that_cannot_be_one_is_refused_before_any_work(
    command, where, tmp_path, capsys, monkeypatch
):
    blocker = tmp_path / "results.txt"
    blocker.write_text("a user's notes, kept")
    out = blocker if where == "file" else blocker / "sub"
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    args = [a.format(log=tmp_path / "log.parquet") for a in command]
    assert main([*args, "--out", str(out)]) == 2
    _, err = capsys.readouterr()
    assert err.startswith("prcontact: error: ") and err.count("\n") == 1
    assert f"{out} {'is a file' if where == 'file' else f'lies under the file {blocker}'}" in err
    assert "give a directory" in err
    assert blocker.read_text() == "a user's notes, kept"
    assert not list(work.iterdir())


def test_an_output_directory_this_user_may_not_reach_is_refused(tmp_path, capsys, monkeypatch):
    closed = tmp_path / "closed"
    exists = Path.exists

    def no_entry(path):
        if path == closed / "out":
            raise PermissionError(13, "Permission denied")
        return exists(path)

    monkeypatch.setattr(Path, "exists", no_entry)
    assert main(["train", "--out", str(closed / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("prcontact: error: ") and err.count("\n") == 1
    assert "Permission denied" in err and str(closed) in err


def test_bad_config_file_names_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(IMES_TOML.read_text().replace("l2 = 0.62002", "l2 = 'long'"))
    assert main(["robot", "pose", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'model.legs[0].l2' must be a number" in err


def test_pose_prints_the_check_values_as_json(capsys):
    assert main(["robot", "pose", "--config", str(IMES_TOML), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [round(q, 4) for q in summary["qa_deg"]] == [25.5184, 25.9632, 24.3787]
    assert summary["M_x"][0][0] == pytest.approx(3.916, rel=0.005)


@pytest.mark.slow
def test_reproduce_quick_runs_the_whole_pipeline(quick_results, capsys):
    # what CI runs end to end: bench scenarios, quick campaign (2 configurations), training,
    # held-out evaluation, dangerous-reaction sweep, report
    tmp_path = quick_results
    for name in ("platform_collision", "clamping_chain1"):
        summary = json.loads((tmp_path / "scenarios" / f"{name}.json").read_text())
        assert summary["peak_contact_force_N"] > 10.0
    results = json.loads((tmp_path / "home_pose.json").read_text())
    assert set(results["sets"]) == {"model", "plant"}
    assert 0.0 < results["model_error_M_x_relative"] < 0.2
    png = (tmp_path / "robot_home.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert json.loads((tmp_path / "campaign" / "realism.json").read_text())["peak_force"]
    for kind in ("contact_type", "chain"):
        assert json.loads((tmp_path / "models" / f"{kind}.json").read_text())["sha256"]
    evaluation = json.loads((tmp_path / "evaluation" / "evaluation.json").read_text())
    # the evaluation says how soon the contacts were detected, as the campaign's table does
    by_type = pd.read_csv(tmp_path / "campaign" / "detection_summary.csv")
    by_type = by_type[by_type["grouping"] == "contact_type"].set_index("contact_type")
    for row in evaluation["detection"]:
        assert row["detected"] == by_type.loc[row["contact_type"], "detected"]
    assert set(evaluation["accuracy"]) == {"w00", "w01", "all"}  # too few for blocks
    assert (tmp_path / "compare" / "fronts.png").exists()
    assert (tmp_path / "compare" / "comparison.parquet").exists()
    # tuning on training configurations needs two of them per held-out one: not in --quick
    assert not (tmp_path / "compare" / "tuned.parquet").exists()
    html = (tmp_path / "report" / "report.html").read_text()
    assert "data:image/png;base64" in html
    assert "Beyond the paper: other decision policies" in html
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left
    events = pd.read_csv(tmp_path / "report" / "events.csv")
    assert len(events) == len(load_dataset(tmp_path / "campaign").events)
    assert 'id="event-browser"' in html
    # how soon the contacts were detected, per event and summarised, and in the report
    detection = pd.read_csv(tmp_path / "campaign" / "detection.csv")
    assert len(detection) == len(events)
    summary = pd.read_csv(tmp_path / "campaign" / "detection_summary.csv")
    assert set(summary["grouping"]) == {"contact_type", "contact_type x body_part", "speed"}
    assert "How soon contacts are detected" in html
    assert (tmp_path / "closed_loop" / "detection_summary.csv").exists()
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert list(timing["seconds"]) == [
        "robot at home and example scenarios",
        "campaign",
        "final models",
        "evaluation",
        "comparison",
        "closed-loop test",
        "report",
        "monitor runs",
    ]
    # the closed-loop test: the quick test campaign with the monitor just made deciding
    outcome = pd.read_csv(tmp_path / "closed_loop" / "outcome.csv")
    assert list(outcome["contact_type"])[-1] == "all"
    tested = load_dataset(tmp_path / "closed_loop").events
    assert outcome["contacts"].iloc[-1] == len(tested)
    decided = tested[tested["decision"] != ""]
    assert len(decided) and (decided["t_decision"] >= decided["t_detection"]).all()
    # ... and with the networks of the two further training draws: other seeds, other
    # thinning phase, other weights, the same architecture
    draws = pd.read_csv(tmp_path / "closed_loop" / "draws.csv")
    assert sorted(draws["draw"].unique()) == [0, 1, 2]
    first = json.loads((tmp_path / "models" / "chain.json").read_text())["payload"]
    for k in (1, 2):
        drawn = json.loads((tmp_path / "models" / f"draw_{k}" / "chain.json").read_text())
        drawn = drawn["payload"]
        assert drawn["metadata"]["draw"] == k and drawn["metadata"]["phase"] == k
        assert [np.shape(w["weights"]) for w in drawn["layers"]] == [
            np.shape(w["weights"]) for w in first["layers"]
        ]
        assert drawn["layers"][0]["weights"] != first["layers"][0]["weights"]
    # ... and held out offline: the draws' networks refitted per unit, and the recommended
    # monitor's outcome on each draw's predictions
    drawn = pd.read_parquet(tmp_path / "evaluation" / "draw_predictions.parquet")
    assert sorted(drawn["draw"].unique()) == [1, 2]
    if (tmp_path / "compare" / "decisions.parquet").exists():
        per_draw = pd.read_parquet(tmp_path / "compare" / "draws.parquet")
        assert list(per_draw["draw"]) == [0, 1, 2]
        assert "over 3 training draws)" in html
    # the outcome policy: its model learned from the branches, its closed-loop test where
    # compare recommended a price
    assert load_model(tmp_path / "compare" / "outcome_model.json").kind == "outcome"
    if (tmp_path / "compare" / "monitor_outcome.toml").exists():
        live = pd.read_csv(tmp_path / "closed_loop" / "outcome_policy.csv")
        assert live["contacts"].iloc[-1] == len(tested)
    assert sum(timing["seconds"].values()) == pytest.approx(timing["total_seconds"], rel=1e-6)
    # trained models scored on a dataset (here their own: the summary and the CLI say so)
    capsys.readouterr()
    scored = tmp_path / "scored"
    models, campaign = str(tmp_path / "models"), str(tmp_path / "campaign")
    assert main(["evaluate", "--models", models, "--data", campaign, "--out", str(scored)]) == 0
    printed = capsys.readouterr().out
    assert "not held out" in printed
    # how soon the contacts were detected, per contact type, as the campaign stage said
    assert "detection, clamping: " in printed and "detection, all: " in printed
    summary = json.loads((scored / "evaluation.json").read_text())
    assert summary["models"]["trained_on_this_dataset"] is True
    assert summary["training"]["ensemble_members"] == 5
    # the ensemble's column is what the monitor's compiled ensemble computes
    members = [load_model(p) for p in sorted(Path(models).glob("*_member_*.json"))]
    samples = classified_samples(add_time_course(load_dataset(campaign).samples)).iloc[::500]
    predictions = pd.read_parquet(scored / "predictions.parquet").set_index("sample")
    ensemble = PackedEnsemble(members)
    np.testing.assert_allclose(
        [ensemble(x) for x in model_inputs(members[0], samples, load_robot(IMES_TOML, "model"))],
        predictions.loc[samples.index, "p_clamping_time_course_ensemble"],
        rtol=0,
        atol=1e-12,
    )
    assert main(["compare", "--evaluation", str(scored), "--out", str(tmp_path / "c2")]) == 0
    assert (tmp_path / "c2" / "comparison.parquet").exists()


def test_main_job_tunes_the_monitor_without_the_family_analyses(quick_results, tmp_path):
    # make reproduce without --analyses: the monitor's settings as with them, and no
    # family table left over from an earlier run with them to be read as this run's
    import shutil

    from prcontact.pipeline.compare import FAMILY_RESULTS, compare
    from prcontact.report.document import write_report

    out = tmp_path / "compare"
    shutil.copytree(quick_results / "compare", out)
    assert (out / "comparison.parquet").exists() and (out / "fronts.png").exists()
    result = compare(quick_results / "evaluation", out, 1, progress=False, families=False)
    assert result.ladder is None and result.best == {} and result.figures == ()
    left = [name for name in FAMILY_RESULTS if list(out.glob(f"{name}.*"))]
    assert left == [] and not list(out.glob("fronts.*"))
    for name in ("monitor", "monitor_expected_harm", "monitor_outcome"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(out / f"{name}.parquet"),
            pd.read_parquet(quick_results / "compare" / f"{name}.parquet"),
        )
    # the report shows the monitor's settings, and no family it did not analyse
    write_report(quick_results / "evaluation", tmp_path / "report", compare_dir=out)
    html = (tmp_path / "report" / "report.html").read_text()
    assert "settings, tuned on the person" in html
    assert "Beyond the paper: other decision policies" not in html


def test_scoring_model_files_names_a_missing_one(tmp_path):
    from prcontact.pipeline.evaluation import apply_models

    with pytest.raises(DatasetError, match=r"contact_type.json is missing; prcontact train"):
        apply_models(pd.DataFrame(), load_robot(IMES_TOML, "model"), tmp_path)


def test_installed_entry_point_runs_as_a_program():
    done = subprocess.run(
        [sys.executable, "-m", "prcontact", "robot", "pose", "--bogus"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 2
    assert done.stderr.startswith("prcontact: error: No such option")
