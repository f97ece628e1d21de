"""The main job on the default configuration, step by step: the robot at home, the
example scenarios, the campaign, the classifiers, their evaluation, the policy
comparison, the report, and the example scenarios with the contact monitor deciding."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from prcontact.errors import ConfigError
from prcontact.io import write_json
from prcontact.learn.config import TrainingConfig
from prcontact.pipeline.home import home_pose
from prcontact.pipeline.scenarios import monitor_runs, simulate_and_write
from prcontact.pipeline.summaries import accuracy_lines, ladder_lines
from prcontact.robot import load_robot_sets


def reproduce(
    config: Path,
    bench: Path,
    scenarios: Path,
    campaign: Path,
    test_campaign: Path,
    out: Path,
    training: TrainingConfig,
    monitor_config: Path,
    quick: bool = False,
    echo=print,
    analyses: bool = False,
    protocols: tuple[Path, Path] | None = None,
) -> None:
    """Run every step into ``out``; an interrupted run resumes the campaign.

    The wall time of each step goes to ``out/timing.json`` and is printed at the end.

    Parameters
    ----------
    config : Path
        Robot file (``model`` and ``plant`` sets).
    bench : Path
        Bench file (it includes the stack's).
    scenarios : Path
        Directory of scenario files.
    campaign : Path
        Campaign file.
    test_campaign : Path
        Campaign file of the closed-loop test.
    out : Path
        Output directory: ``home_pose.json``, ``robot_home.png``, ``scenarios/``,
        ``campaign/``, ``models/``, ``evaluation/``, ``compare/``, ``closed_loop/``,
        ``report/``, ``monitor/``.
    training : TrainingConfig
        Grid and workers of the training (its ``n_jobs`` runs the campaign too).
    monitor_config : Path
        The monitor's configuration.
    quick : bool
        The quick campaign (smoke runs).
    echo : callable
        Where the progress text goes.
    analyses : bool
        Also the analyses beyond the main job: the learning curve and the feature
        ablation of ``training`` (else off), the out-of-fold predictions and every
        decision-policy family's analysis in ``compare/``.
    protocols : tuple of Path, optional
        The campaign files of the real robot's ICRA 2023 and IROS 2023 protocols: replayed
        into ``real_robot/`` (not with ``quick``), their figures in the report.
    """
    if not analyses:
        training = replace(
            training, learning_curve=(), feature_ablation=False, inner_predictions=False
        )
    from prcontact.monitor.config import load_monitor_config
    from prcontact.sim.campaign import load_campaign
    from prcontact.sim.config import load_bench
    from prcontact.sim.scenario import load_scenario

    seconds: dict[str, float] = {}
    started = last = time.perf_counter()

    def stage(name: str) -> None:  # the step that just ended
        nonlocal last
        now = time.perf_counter()
        seconds[name], last = now - last, now

    # every file given is checked before the first step: a bad one fails at once, not
    # after the steps before the one that reads it
    sets = load_robot_sets(config)
    bench_config = load_bench(bench)
    if not scenarios.is_dir():
        raise ConfigError(f"{scenarios}: no such directory; give a directory of scenario files")
    paths = sorted(scenarios.glob("*.toml"))
    if not paths:
        raise ConfigError(f"{scenarios}: holds no scenario files (*.toml)")
    examples = [load_scenario(path) for path in paths]
    load_campaign(campaign)
    load_campaign(test_campaign)
    load_monitor_config(monitor_config)
    home_pose(sets, config, out, echo)

    if not {"model", "plant"} <= set(sets):
        echo("no model and plant sets: the bench scenarios are skipped")
        return
    target = out / "scenarios"
    for scenario, reaction in examples:
        summary = simulate_and_write(scenario, reaction, sets, bench_config, target)
        echo(
            f"{scenario.name}: peak contact force {summary['peak_contact_force_N']:.1f} N "
            f"({summary['peak_iso_ratio']:.0%} of the ISO/TS 15066 limit), detected "
            f"{(summary['detection_s'] - summary['first_contact_s']) * 1e3:.0f} ms after the "
            f"first contact; written to {target}"
        )
    stage("robot at home and example scenarios")

    from prcontact.data.detection import detection_line
    from prcontact.data.store import load_dataset
    from prcontact.report.dataset_figures import counts, save_summary_figure
    from prcontact.sim.realism import realism
    from prcontact.sim.runner import run_campaign

    manifest = run_campaign(campaign, out / "campaign", n_jobs=training.n_jobs, quick=quick)
    data = load_dataset(out / "campaign")
    echo(counts(data).to_string())
    save_summary_figure(data, out / "campaign" / "summary.png")
    figures = realism(data.events, data.samples)
    write_json(out / "campaign" / "realism.json", figures)
    detection = write_detection(data, out / "campaign")
    for _, row in detection.iterrows():
        echo(detection_line(row))
    echo(
        f"campaign: {manifest['tables']['events']['rows']} events, "
        f"{int(data.events['n_detected_samples'].sum())} detected samples in contact, "
        f"{manifest['timing']['seconds']:.0f} s; summary.png and realism.json in "
        f"{out / 'campaign'}"
    )
    for warning in manifest.get("warnings", []):
        echo(f"warning: {warning}")
    stage("campaign")

    from prcontact.pipeline.evaluation import evaluate as run_evaluation
    from prcontact.pipeline.evaluation import train as train_models
    from prcontact.report.document import write_report

    trained = train_models(out / "campaign", sets["model"], training, out / "models")
    echo(f"models: {len(trained['files'])} files in {out / 'models'} ({trained['seconds']:.0f} s)")
    stage("final models")
    reactions = bench_config.stack.reactions
    summary = run_evaluation(
        out / "campaign",
        sets["model"],
        training,
        out / "evaluation",
        reactions,
        detection=True,
    )
    for line in accuracy_lines(summary["accuracy"]):
        echo(line)
    stage("evaluation")
    from prcontact.pipeline.compare import compare as run_compare

    compared = run_compare(out / "evaluation", out / "compare", training.n_jobs, families=analyses)
    for line in ladder_lines(compared.ladder):
        echo(line)
    echo(f"trade-off fronts: {out / 'compare' / 'fronts.png'}")
    for line in check_shipped(out / "compare", monitor_config):
        echo(f"warning: {line}")
    stage("comparison")
    closed_loop_test(
        test_campaign, out, monitor_config, training.n_jobs, quick, training.draws, echo
    )
    tested = write_detection(load_dataset(out / "closed_loop"), out / "closed_loop")
    everything = tested.iloc[-1]
    echo(
        f"closed-loop test, detection: {everything['detected']} of {everything['contacts']} "
        f"detected, {everything['missed']} missed of {everything['crossed']} crossed; from "
        f"the crossing median {1e3 * everything['from_crossing_p50']:.0f} ms; "
        f"{out / 'closed_loop' / 'detection_summary.csv'}"
    )
    stage("closed-loop test")
    if protocols is not None and not quick:
        from prcontact.pipeline.real_robot import real_robot

        real_robot(*protocols, out / "real_robot", sets["model"], out / "models", training.n_jobs)
        echo(f"the real robot's protocols replayed: {out / 'real_robot'}")
        stage("real robot's protocols")
    files = write_report(
        out / "evaluation",
        out / "report",
        out / "campaign",
        out / "compare",
        sets["plant"],
        out / "closed_loop",
        out / "real_robot",
    )
    echo(f"report: {out / 'report' / 'report.html'} ({len(files)} files)")
    stage("report")
    monitor_runs(paths, sets, bench_config, out / "models", monitor_config, out / "monitor", echo)
    stage("monitor runs")
    total = last - started  # the end of the last step, on the same clock reading
    write_json(out / "timing.json", {"seconds": seconds, "total_seconds": total})
    minutes, rest = divmod(round(total), 60)
    echo(
        f"reproduce: {minutes} min {rest} s ("
        + ", ".join(f"{name} {value:.0f} s" for name, value in seconds.items())
        + f"); {out / 'timing.json'}"
    )


def write_detection(data, directory: Path):
    """How soon the campaign's contacts were detected (:mod:`prcontact.data.detection`):
    per event to ``directory/detection.csv``, per contact type, body part and speed to
    ``directory/detection_summary.csv``.

    Parameters
    ----------
    data : Dataset
        The campaign's tables.
    directory : Path
        The campaign's directory.

    Returns
    -------
    pandas.DataFrame
        The summary per contact type (and ``all``).
    """
    import pandas as pd

    from prcontact.data.detection import detection_summary, detection_table
    from prcontact.io import write_with

    table = detection_table(data.events, data.samples)
    write_with(directory / "detection.csv", lambda tmp: table.to_csv(tmp))
    parts = [
        detection_summary(table, by).assign(
            grouping=" x ".join([by] if isinstance(by, str) else by)
        )
        for by in ("contact_type", ["contact_type", "body_part"], "speed")
    ]
    summary = pd.concat(parts, ignore_index=True)
    write_with(directory / "detection_summary.csv", lambda tmp: summary.to_csv(tmp, index=False))
    return parts[0]


def check_shipped(compare_dir: Path, shipped: Path) -> list[str]:
    """Whether the shipped monitor file is the recommendation of this reproduction; the
    answer goes to ``compare_dir/shipped.json`` (the report shows it).

    Parameters
    ----------
    compare_dir : Path
        The comparison's directory (its ``monitor.toml``).
    shipped : Path
        The monitor file the reproduction was given (by default the package's
        ``configs/monitor.toml``).

    Returns
    -------
    list of str
        Nothing if they decide alike, else what differs and how to update the file.
    """
    from prcontact.monitor.config import decision_differences, load_monitor_config

    recommended = compare_dir / "monitor.toml"
    if recommended.is_file():
        differences = decision_differences(
            load_monitor_config(shipped), load_monitor_config(recommended)
        )
    else:
        differences = ["compare recommended no monitor settings (no admissible point)"]
    write_json(
        compare_dir / "shipped.json",
        {"shipped": str(shipped), "recommended": str(recommended), "differences": differences},
    )
    if not differences:
        return []
    return [
        f"{shipped} is not this reproduction's recommendation {recommended} "
        f"(shipped != recommended): {'; '.join(differences)}; copy the recommended "
        "[decision] table and contact_models into it if these data are the default ones"
    ]


def closed_loop_test(
    campaign: Path,
    out: Path,
    monitor_config: Path,
    n_jobs: int,
    quick: bool,
    draws: int = 1,
    echo=print,
) -> Path:
    """The test campaign with the monitor of ``out`` deciding live: its models and the
    recommended monitor file (``out/compare/monitor.toml``, else ``monitor_config``);
    then again with the networks of each further training draw.

    Parameters
    ----------
    campaign : Path
        The test campaign's file.
    out : Path
        The reproduction's directory (``models/``, ``compare/``); the campaign goes to
        ``closed_loop/`` (each further draw's to ``closed_loop/draw_<k>/``), its outcome
        table to ``closed_loop/outcome.csv`` and every draw's to
        ``closed_loop/draws.csv`` (column ``draw``); with the outcome policy of
        ``compare/monitor_outcome.toml`` (the first draw's networks) to
        ``closed_loop/outcome_policy/`` and ``closed_loop/outcome_policy.csv``.
    monitor_config : Path
        The monitor file when compare recommended none.
    n_jobs : int
        Worker processes.
    quick : bool
        The quick campaign.
    draws : int
        Training draws of the monitor's networks (``models/draw_<k>/`` beyond the first).
    echo : callable
        Where the progress text goes.

    Returns
    -------
    Path
        The outcome table.
    """
    import pandas as pd

    from prcontact.data.store import load_dataset
    from prcontact.io import write_with
    from prcontact.pipeline.evaluation import DRAW
    from prcontact.safety.outcome import OUTCOME_POLICY, outcome_table
    from prcontact.sim.runner import load_monitor, run_campaign

    recommended = out / "compare" / "monitor.toml"
    settings = recommended if recommended.is_file() else monitor_config
    target = out / "closed_loop"
    tables = []
    for k in range(draws):
        models = out / "models" if k == 0 else out / "models" / DRAW.format(k)
        where = target if k == 0 else target / DRAW.format(k)
        monitor = load_monitor(models, settings)
        manifest = run_campaign(campaign, where, n_jobs=n_jobs, quick=quick, monitor=monitor)
        tables.append(outcome_table(load_dataset(where).events).assign(draw=k))
    path = write_with(target / "outcome.csv", lambda tmp: tables[0].to_csv(tmp, index=False))
    every = pd.concat(tables, ignore_index=True)
    write_with(target / "draws.csv", lambda tmp: every.to_csv(tmp, index=False))
    echo(
        f"closed-loop test ({manifest['tables']['events']['rows']} contacts, the monitor "
        f"deciding; {draws} training draws): {path}"
    )
    echo(tables[0].drop(columns="draw").to_string(index=False))
    if draws > 1:
        spread = every[every["contact_type"] == "all"].set_index("draw")
        echo(spread[["released_130ms", "released_300ms", "never_released", "over_iso_limit"]])
    # the outcome policy, with the first draw's networks and compare's outcome model
    outcome_settings = out / "compare" / "monitor_outcome.toml"
    if outcome_settings.is_file():
        where = target / OUTCOME_POLICY
        monitor = load_monitor(out / "models", outcome_settings)
        run_campaign(campaign, where, n_jobs=n_jobs, quick=quick, monitor=monitor)
        table = outcome_table(load_dataset(where).events)
        write_with(target / f"{OUTCOME_POLICY}.csv", lambda tmp: table.to_csv(tmp, index=False))
        echo(f"closed-loop test, the outcome policy deciding: {target / OUTCOME_POLICY}.csv")
        echo(table.to_string(index=False))
    return path
