"""The evaluation report: figures, Markdown and self-contained HTML from a small evaluation."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from prcontact.errors import ConfigError, DatasetError
from prcontact.monitor.networks import TICK_STATE
from prcontact.pipeline.evaluation import accuracies
from prcontact.report import dataset_sections
from prcontact.report.blocks import pct
from prcontact.report.document import write_report
from prcontact.report.evaluation_figures import (
    FIGURES,
    reliability_table,
    risk_coverage,
    save_evaluation_figures,
)
from prcontact.report.paper_sections import sweep_value
from prcontact.safety.sweep import agreement, sweep

CONFIGURATIONS = ("left", "right")
# per configuration: (contact type, chain) of each event
EVENTS = [("collision", -1)] * 3 + [("clamping", 0), ("clamping", 1), ("clamping", 2)]
SAMPLES_PER_EVENT = 15


def _predictions(rng: np.random.Generator) -> pd.DataFrame:
    rows = []
    event_id = 0
    for config in CONFIGURATIONS:
        for contact_type, chain in EVENTS:
            clamp = contact_type == "clamping"
            # a confident tendency per event, some events on the wrong side
            centre = rng.uniform(0.55, 0.95) if clamp else rng.uniform(0.05, 0.45)
            if rng.random() < 0.35:
                centre = 1.0 - centre
            for k in range(SAMPLES_PER_EVENT):
                p = float(np.clip(centre + rng.normal(0.0, 0.08), 0.01, 0.99))
                logits = rng.normal(0.0, 1.0, 3)
                if clamp:
                    logits[chain] += 2.0
                chain_p = np.exp(logits) / np.exp(logits).sum()
                rows.append(
                    {
                        "sample": 1000 + len(rows),
                        "event_id": event_id,
                        "configuration": config,
                        "t_since_detection": 0.001 * k,
                        "contact_type": contact_type,
                        "chain": chain,
                        "p_clamping": p,
                        "p_chain_0": chain_p[0],
                        "p_chain_1": chain_p[1],
                        "p_chain_2": chain_p[2],
                        # the tick state the outcome policy learns from (no law here)
                        **dict.fromkeys(TICK_STATE[1:], 0.01 * k),
                    }
                )
            event_id += 1
    return pd.DataFrame(rows)


def _danger(predictions: pd.DataFrame, rng: np.random.Generator) -> dict[str, pd.DataFrame]:
    columns = ["retraction", "structure_opening_1", "structure_opening_2", "structure_opening_3"]
    index = pd.Index(predictions["sample"].to_numpy(), name="sample")
    return {
        name: pd.DataFrame(rng.random((len(index), 4)) < share, index=index, columns=columns)
        for name, share in (
            ("geometric", 0.6),
            ("simulated", 0.3),
            ("relative", 0.1),
            ("harm", 0.2),
        )
    }


@pytest.fixture(scope="module")
def evaluation_dir(tmp_path_factory):
    rng = np.random.default_rng(3)
    root = tmp_path_factory.mktemp("evaluation")
    predictions = _predictions(rng)
    danger = _danger(predictions, rng)
    tables = {
        "predictions": predictions,
        "sweep": sweep(predictions, danger, n_boot=20, seed=1),
        "agreement": agreement(predictions, danger),
        "searches": pd.DataFrame(
            [
                {
                    "held_out": held_out,
                    "model": model,
                    "alpha": alpha,
                    "hidden": hidden,
                    "mean_score": 0.7 + 0.01 * i,
                    "chosen": i == 3,
                }
                for held_out in CONFIGURATIONS
                for model in ("contact_type", "chain")
                for i, (alpha, hidden) in enumerate(
                    (a, h) for a in (1e-4, 1.0) for h in ("(10,)", "(17, 17)")
                )
            ]
        ),
    }
    for name, frame in tables.items():
        frame.to_parquet(root / f"{name}.parquet", index=False)
    summary = {
        "dataset": "synthetic",
        "dataset_sha256": {"samples": "ab" * 32, "events": "cd" * 32},
        "training": {"grid": "small", "decimate": 1, "random_state": 0, "ensemble_members": 5},
        "reactions": {"retraction_distance": 0.05, "opening_angle_rad": 0.1745},
        "accuracy": accuracies(predictions),
        "seconds": {
            "training": {"grid searches": 1.0, "networks": 1.0},
            "train_total": 2.0,
            "total": 2.5,
        },
        "packages": {"prcontact": "0.1.0"},
    }
    (root / "evaluation.json").write_text(json.dumps(summary))
    return root


@pytest.fixture(scope="module")
def report(evaluation_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    events = pd.DataFrame(
        {
            "configuration": ["left", "left", "right"],
            "case": ["clamping_leg1", "collision_platform", "clamping_leg1"],
            "contact_type": ["clamping", "collision", "clamping"],
            "detected": [True, False, True],
            "n_detected_samples": [15, 0, 15],
            "event_id": [0, 1, 2],
        }
    )
    # event 0's branches at detection: the opening frees the hand, zero-g does not
    branch = {"event_id": 0, "decision": 0, "force_at_decision": 40.0, "impulse": 1.0}
    branch.update(raised_force=False, exceeds_iso_limit=False, hard_limit=False, failure="")
    counterfactuals = pd.DataFrame(
        [
            {
                **branch,
                "reaction": "zero_g",
                "variant": "",
                "peak_force": 40.0,
                "final_force": 20.0,
                "release_time": np.nan,
                "fraction": np.nan,
            },
            {
                **branch,
                "reaction": "structure_opening_1",
                "variant": "chain_joints",
                "peak_force": 40.0,
                "final_force": 0.0,
                "release_time": 0.12,
                "fraction": 1.0,
            },
        ]
    )
    manifest = {"campaign": {"campaign": {"counterfactuals": {"margin": 2.0}}}}
    # event 0: 3 N too much on x before its touch at 0.1 s, 4 N on y 150 ms into it
    events["t_first_contact"] = [0.1, np.nan, np.nan]
    t = np.arange(300) * 1e-3
    touching = t >= 0.1
    samples = pd.DataFrame(
        {
            "event_id": 0,
            "t": t,
            "contact_type": "clamping",
            "contact_points": touching.astype(int),
            "F_ext_hat_x": np.where(touching, 0.0, 3.0),
            "F_ext_hat_y": np.where(touching, 24.0, 0.0),
            "F_ext_hat_phi": 0.0,
            "F_ext_true_x": 0.0,
            "F_ext_true_y": np.where(touching, 20.0, 0.0),
            "F_ext_true_phi": 0.0,
        }
    )
    data = SimpleNamespace(
        events=events, samples=samples, counterfactuals=counterfactuals, manifest=manifest
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dataset_sections, "load_dataset", lambda root: data)
        written = write_report(evaluation_dir, out, dataset_dir="synthetic-dataset")
    return out, written


def test_every_figure_is_written_as_png_and_svg(report):
    out, written = report
    stems = [n for n in FIGURES if n not in ("fig4_fca", "fig5_fcb", "fig6_correct")]
    for definition in ("geometric", "simulated"):
        stems += [f"{n}_{definition}" for n in ("fig4_fca", "fig5_fcb", "fig6_correct")]
    for stem in stems:
        for suffix in ("png", "svg"):
            path = out / "figures" / f"{stem}.{suffix}"
            assert path.is_file() and path.stat().st_size > 1000, path
            assert written[f"figures/{stem}.{suffix}"] == path
    assert (out / "figures" / "rates.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_html_is_self_contained(report):
    out, written = report
    text = written["report.html"].read_text()
    assert written["report.html"] == out / "report.html"
    assert text.count("data:image/png;base64,") >= 8
    assert 'src="http' not in text and "<link" not in text and "<script" not in text
    sources = re.findall(r'src="([^"]*)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)


def test_the_observer_error_is_reported_before_and_in_contact(report):
    out, _ = report
    rows = {
        line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
        for line in (out / "report.md").read_text().splitlines()
        if line.startswith(("| free motion", "| clampings, 140"))
    }
    free, clamping = (
        rows["free motion (before the first touch)"],
        rows["clampings, 140-160 ms after the first touch"],
    )
    assert free[1:4] == ["3.00", "3.00", "0.00"]  # RMS |F|, x, y
    assert free[-1] == "100"  # the 100 samples before the touch
    assert clamping[1:4] == ["4.00", "0.00", "4.00"]
    assert 19 <= int(clamping[-1]) <= 21  # the samples of the 20 ms window


def test_markdown_has_the_paper_and_the_run(report, evaluation_dir):
    out, _ = report
    text = (out / "report.md").read_text()
    table = pd.read_parquet(evaluation_dir / "sweep.parquet")
    run = sweep_value(table, "geometric", "FCA_DFCR", 0.50)
    assert np.isfinite(run)
    # the row of the geometric table: paper 15.0 % at 50 %, this run's value with interval
    row = next(
        line
        for line in text.splitlines()
        if line.startswith("| clamping called collision (FCA): dangerous")
    )
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "15.0 %"
    assert cells[3].startswith(pct(run) + " (")
    assert cells[4] == "13.0 %"
    assert cells[6] == "3.0 %"
    assert "| FCA: less dangerous reaction (LDFCR) |" in text and "| - |" in text
    for heading in (
        "## What went in",
        "## Events in the dataset",
        "## How often the classifiers are right",
        "## What the grid search chose",
        "## Clampings recognised but the wrong chain opened",
        "## How often each outcome happens overall",
        "## Do the geometric rule and the simulation agree?",
    ):
        assert heading in text
    assert "80.1 %" in text and "91.8 %" in text  # the predecessor paper
    assert "![" in text and "(figures/fig4_fca_geometric.png)" in text


def test_unknown_figure_or_definition_is_refused(evaluation_dir, tmp_path):
    with pytest.raises(ConfigError, match="unknown figures"):
        save_evaluation_figures(evaluation_dir, tmp_path, figures=["fig7"])
    with pytest.raises(DatasetError, match="no sweep"):
        save_evaluation_figures(evaluation_dir, tmp_path, definition="imagined")


def test_risk_coverage_and_reliability_by_hand():
    coverage, risk, aurc = risk_coverage(
        np.array([0.9, 0.8, 0.8, 0.6]), np.array([True, False, True, False])
    )
    np.testing.assert_allclose(coverage, [0.25, 0.75, 1.0])
    np.testing.assert_allclose(risk, [0.0, 1 / 3, 0.5])
    assert aurc == pytest.approx((1 * 0.0 + 2 * (1 / 3) + 1 * 0.5) / 4)
    t = reliability_table(np.array([0.05, 0.07, 0.95, 0.5]), np.array([0, 1, 1, 1]), bins=2)
    assert t["samples"].tolist() == [2, 2]
    np.testing.assert_allclose(t["observed"], [0.5, 1.0])


def test_the_report_compares_the_policies(evaluation_dir, tmp_path):
    """With a comparison, the report has the fronts, the ladder, the tuned, certified and
    sequential points and the paper's ratios of the best family."""
    import shutil

    from prcontact.pipeline.compare import compare

    rng = np.random.default_rng(5)
    root = tmp_path / "evaluation"
    shutil.copytree(evaluation_dir, root)
    predictions = pd.read_parquet(root / "predictions.parquet")
    for name, frame in _danger(predictions, rng).items():
        frame.reset_index(names="sample").to_parquet(root / f"danger_{name}.parquet")
    inner = pd.concat(
        [
            predictions[predictions.configuration == "right"].assign(
                configuration="right", outer="left"
            ),
            predictions[predictions.configuration == "left"].assign(
                configuration="left", outer="right"
            ),
        ],
        ignore_index=True,
    )
    inner.to_parquet(root / "inner_predictions.parquet")
    columns = [*_danger(predictions, rng)["harm"].columns, "zero_g"]
    releases = pd.DataFrame(
        rng.uniform(0.0, 0.4, size=(len(predictions), len(columns))),
        index=predictions["sample"].to_numpy(),
        columns=columns,
    ).assign(instant=0.0)
    releases.reset_index(names="sample").to_parquet(root / "release.parquet")
    compare(root, tmp_path / "compare")
    out = tmp_path / "report"
    write_report(root, out, compare_dir=tmp_path / "compare")
    text = (out / "report.md").read_text()
    for needle in (
        # the first screen: the policies by the person's outcome, beside the real robot
        "What happened to the people",
        "offline, held-out blocks: a perfect classifier at detection",
        "the real robot (IROS 2023; SafePR, T-RO 2026)",
        "Beyond the paper: other decision policies",
        "One ingredient at a time",
        "Learn-then-Test (MAPIE) points certified",
        "as one decision per contact",
        "The paper's ratios, pooled over the held-out configurations",
    ):
        assert needle in text, needle
    assert (out / "figures" / "fronts.png").is_file()


@pytest.mark.slow
def test_the_event_browser_draws_a_rigid_robot_and_keeps_each_peak(quick_results):
    from prcontact.data.store import load_dataset
    from prcontact.report.event_browser import browser_data
    from prcontact.robot import load_robot

    from conftest import IMES_TOML

    robot = load_robot(IMES_TOML, "plant")
    found = browser_data(
        quick_results / "campaign", robot, quick_results / "evaluation", quick_results / "compare"
    )
    data = load_dataset(quick_results / "campaign")
    events = data.events.set_index("event_id")
    decisions = pd.read_parquet(quick_results / "compare" / "decisions.parquet")
    assert found.table["id"].tolist() == sorted(events.index)
    B = np.array([leg.base for leg in robot.legs])
    b = np.array([leg.coupling for leg in robot.legs])
    peaks = data.samples.groupby("event_id")["contact_force"].max()
    for event_id, detail in found.payload["details"].items():
        # the peak of the recorded contact force survives the thinning to 10 ms ticks,
        # each tick showing the peak since the one before: none before the first contact
        assert max(detail["force"]) == pytest.approx(peaks[int(event_id)], abs=0.051)
        t = np.array(detail["t"])
        assert not np.any(np.array(detail["force"])[t < 0])
        frames = np.array([f[:12] for f in detail["frames"]], dtype=float) / 1000.0
        E, C = frames[:, :6].reshape(-1, 3, 2), frames[:, 6:].reshape(-1, 3, 2)
        # links keep their lengths and the platform its shape, to the mm of the drawing
        for i, leg in enumerate(robot.legs):
            np.testing.assert_allclose(np.linalg.norm(E[:, i] - B[i], axis=1), leg.l1, atol=2e-3)
            np.testing.assert_allclose(
                np.linalg.norm(C[:, i] - E[:, i], axis=1), leg.l2, atol=2e-3
            )
        for i, j in ((0, 1), (1, 2), (0, 2)):
            np.testing.assert_allclose(
                np.linalg.norm(C[:, i] - C[:, j], axis=1), np.linalg.norm(b[i] - b[j]), atol=2e-3
            )
        assert len(detail["t"]) == len(detail["frames"]) == len(detail["F_hat"])
    # each decided contact shows the decision of decisions.parquet
    table = found.table.set_index("id")
    for row in decisions.itertuples():
        expected = row.reaction or "zero-g fallback"
        assert table.loc[row.event_id, "decision"] == expected
        assert table.loc[row.event_id, "outcome"] == row.outcome_harm


def test_the_real_robot_table_measures_each_gap_against_the_published_figure(tmp_path):
    """Hand-worked gaps: a range beyond the published one by its relative excess, a value
    by its relative difference; a gap above 20 % gets its known cause or says it has none."""
    import json

    from prcontact.report.real_robot_section import comparison_rows, real_robot_blocks
    from prcontact.sim.realism import PUBLISHED

    figures = {
        "published": PUBLISHED,
        "icra2023": {
            "runs": 120,
            "detection_ms": {
                "min": 8.0,
                "median": 40.0,
                "p95": 60.0,
                "max": 69.6,
                "not_detected": 2,
                "touched": 118,
            },
            "estimation_error_rms_N": {"collision": 4.5, "clamping": 9.0},
        },
        "iros2023": {
            "runs": 120,
            "termination": {
                "collision": {
                    "terminated_130ms": 0.95,
                    "release_median_ms": 20.0,
                    "release_max_ms": 200.0,
                    "never": 0,
                    "contacts": 60,
                },
                "clamping": {
                    "terminated_130ms": 0.5,
                    "release_median_ms": 130.0,
                    "release_max_ms": 400.0,
                    "never": 3,
                    "contacts": 50,
                },
            },
            "peak_force_N": {"median": 60.0, "max": 91.0, "contacts": 12},
            "clamped_chain": [1.0, 1.0, 0.99],
        },
    }
    rows = {key: (bench, gap) for key, _, _, bench, gap in comparison_rows(figures)}
    assert rows["detection"][1] == pytest.approx((69.6 - 58) / 58)
    assert rows["estimation collision"][1] == pytest.approx(0.1)
    assert rows["estimation clamping"][1] == pytest.approx(0.8)
    assert rows["terminated clamping"][1] == pytest.approx(0.5)
    assert rows["peak"][1] == pytest.approx(0.3)  # the largest against the published peak
    assert rows["clamped chain"][1] == pytest.approx((1.0 - 0.918) / 0.918)
    assert rows["classes"] == ("not scored", pytest.approx(float("nan"), nan_ok=True))
    (tmp_path / "real_robot.json").write_text(json.dumps(figures))
    heading, _, table = real_robot_blocks(tmp_path)
    assert heading.text == "The real robot against the bench"
    why = {row[0]: row[-1] for row in table.rows}
    assert why["force estimation error, collisions (ICRA 2023)"] == ""
    assert "lags a ramp" in why["force estimation error, clampings (ICRA 2023)"]
    assert why["peak force of the fastest collisions (IROS 2023)"] == "not yet explained"
    assert "platform's rotation" in why["clampings terminated within 130 ms (IROS 2023)"]
    assert real_robot_blocks(tmp_path / "absent") == []


def test_the_iros_protocols_figures_take_the_true_class_branch_at_detection():
    """Three detected contacts, each with branches at detection: the true class's
    reaction's release time, and the peak force before the detection where it is higher."""
    from types import SimpleNamespace

    from prcontact.pipeline.real_robot import true_class_reaction
    from prcontact.sim.realism import termination_figures

    events = pd.DataFrame(
        {
            "event_id": [0, 1, 2, 3],
            "detected": [True, True, True, False],
            "contact_type": ["collision", "collision", "clamping", "clamping"],
            "speed": [0.35, 0.2, 0.3, 0.3],
            "chain": [-1, -1, 0, 0],  # 0-based: the first chain
        }
    )
    cf = pd.DataFrame(
        {
            "event_id": [0, 0, 1, 2, 2],
            "decision": [0, 0, 0, 0, 0],
            "failure": ["", "", "", "", ""],
            "reaction": [
                "retraction",
                "zero_g",
                "retraction",
                "structure_opening_1",
                "structure_opening_2",
            ],
            "release_time": [0.02, 0.5, 0.2, np.nan, 0.05],
            "peak_force": [40.0, 60.0, 30.0, 90.0, 50.0],
        }
    )
    samples = pd.DataFrame(
        {
            "event_id": [0, 0, 2],
            "after_detection": [False, True, False],
            "contact_force": [55.0, 99.0, 20.0],
        }
    )
    data = SimpleNamespace(events=events, counterfactuals=cf, samples=samples)
    figures = termination_figures(data, true_class_reaction)
    collision, clamping = figures["termination"]["collision"], figures["termination"]["clamping"]
    assert collision["contacts"] == 2 and collision["terminated_130ms"] == 0.5
    assert collision["release_median_ms"] == pytest.approx(110.0)
    assert clamping == {
        "terminated_130ms": 0.0,
        "release_median_ms": pytest.approx(float("nan"), nan_ok=True),
        "release_max_ms": pytest.approx(float("nan"), nan_ok=True),
        "never": 1,
        "contacts": 1,
    }
    # the one collision at 0.33-0.42 m/s: 55 N before its detection, 40 N in its branch
    assert figures["peak_force_N"] == {"median": 55.0, "max": 55.0, "contacts": 1}
