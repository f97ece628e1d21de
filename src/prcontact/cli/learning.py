"""The classifiers and the policies: ``train``, ``evaluate``, ``report``, ``compare``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from prcontact.cli.base import (
    DEFAULT_BENCH,
    DEFAULT_ROBOT,
    CvBlocksOption,
    DataOption,
    DrawsOption,
    FitsOption,
    GridOption,
    ModelRobotOption,
    SchedulerOption,
    app,
    output_directory,
    training_config,
)
from prcontact.errors import ConfigError
from prcontact.robot import load_robot, load_robot_sets


@app.command()
def train(
    data: DataOption = Path("results/campaign"),
    robot: ModelRobotOption = DEFAULT_ROBOT,
    out: Annotated[
        Path, typer.Option(callback=output_directory, help="Directory for the model files.")
    ] = Path("results/models"),
    grid: GridOption = "small",
    n_jobs: FitsOption = -1,
    scheduler: SchedulerOption = None,
    cv_blocks: CvBlocksOption = 4,
    draws: DrawsOption = 1,
) -> None:
    """Fit both classifiers on every configuration; write their model files (JSON)."""
    from prcontact.pipeline.evaluation import train as train_models

    training = training_config(grid, n_jobs, scheduler, cv_blocks, draws)
    result = train_models(data, load_robot(robot, "model"), training, out)
    typer.echo(json.dumps(result, indent=1))


@app.command()
def evaluate(
    data: DataOption = Path("results/campaign"),
    robot: ModelRobotOption = DEFAULT_ROBOT,
    bench: Annotated[Path, typer.Option(help="Bench file (the stack's reactions).")] = (
        DEFAULT_BENCH
    ),
    out: Annotated[
        Path, typer.Option(callback=output_directory, help="Directory for the evaluation.")
    ] = Path("results/evaluation"),
    grid: GridOption = "small",
    n_jobs: FitsOption = -1,
    scheduler: SchedulerOption = None,
    n_boot: Annotated[int, typer.Option(help="Bootstrap resamples of events.")] = 200,
    cv_blocks: CvBlocksOption = 4,
    models: Annotated[
        Path | None,
        typer.Option(
            help="Score these model files (prcontact train --out) instead of leaving one "
            "configuration out: no training."
        ),
    ] = None,
) -> None:
    """Hold out one configuration (or spatial block) at a time, or score trained models on
    --data; label dangerous reactions; sweep p_th."""
    from prcontact.pipeline.evaluation import evaluate as run_evaluation
    from prcontact.pipeline.summaries import accuracy_lines
    from prcontact.sim.config import load_bench

    reactions = load_bench(bench).stack.reactions
    summary = run_evaluation(
        data,
        load_robot(robot, "model"),
        training_config(grid, n_jobs, scheduler, cv_blocks),
        out,
        reactions,
        n_boot,
        models,
        detection=True,
    )
    if summary.get("models", {}).get("trained_on_this_dataset"):
        typer.echo(
            f"note: the models in {models} were trained on this dataset: these figures are "
            "not held out"
        )
    for line in accuracy_lines(summary["accuracy"], "held out" if models is None else "scored"):
        typer.echo(line)
    from prcontact.data.detection import detection_line

    for row in summary["detection"]:
        typer.echo(detection_line(row))
    typer.echo(f"evaluation in {out} ({summary['seconds']['total']:.0f} s)")


@app.command()
def report(
    evaluation: Annotated[Path, typer.Option(help="Evaluation directory.")] = Path(
        "results/evaluation"
    ),
    data: Annotated[
        Path | None,
        typer.Option(help="Campaign directory (for its counts and the event browser)."),
    ] = None,
    compared: Annotated[
        Path | None, typer.Option("--compare", help="Output of prcontact compare.")
    ] = None,
    out: Annotated[
        Path, typer.Option(callback=output_directory, help="Directory for the report.")
    ] = Path("results/report"),
    robot: Annotated[
        Path, typer.Option(help="Robot file of the campaign (its plant set is drawn).")
    ] = DEFAULT_ROBOT,
    closed_loop: Annotated[
        Path | None,
        typer.Option(help="A closed-loop test campaign (simulate --monitor): the first section."),
    ] = None,
) -> None:
    """Figures and the report (Markdown and a self-contained HTML page with the event
    browser)."""
    from prcontact.report.document import write_report

    sets = load_robot_sets(robot)
    files = write_report(
        evaluation, out, data, compared, sets.get("plant", sets.get("model")), closed_loop
    )
    typer.echo(f"report: {out / 'report.html'} ({len(files)} files)")


@app.command()
def compare(
    evaluation: Annotated[Path, typer.Option(help="Evaluation directory.")] = Path(
        "results/evaluation"
    ),
    out: Annotated[
        Path, typer.Option(callback=output_directory, help="Directory for the comparison.")
    ] = Path("results/compare"),
    n_jobs: Annotated[int, typer.Option(help="Worker processes; -1 for all cores.")] = -1,
) -> None:
    """Trade-off fronts of every decision policy, tuned and certified operating points."""
    from prcontact.pipeline.compare import compare as run_compare
    from prcontact.pipeline.summaries import ladder_lines
    from prcontact.safety.budgets import TARGET_EPS

    if n_jobs == 0 or n_jobs < -1:
        raise ConfigError(f"--n-jobs must be >= 1 or -1 (all cores), got {n_jobs}")
    result = run_compare(evaluation, out, n_jobs)
    for definition, group in result.comparison.groupby("definition"):
        typer.echo(f"--- {definition} danger: R_opt (%) at R_danger <= eps, in hindsight ---")
        view = group[group["configuration"].isin(["all", "worst"])].pivot_table(
            index="method", columns=["configuration", "eps"], values="R_opt"
        )
        typer.echo((100 * view).round(1).to_string())
    for frame, title in (
        (result.tuned, "tuned on the training configurations"),
        (result.certified, "certified (Learn-then-Test)"),
    ):
        if frame is None or frame.empty:
            continue
        frame = frame[
            frame["configuration"].isin(["all", "worst"]) & np.isclose(frame["eps"], TARGET_EPS)
        ]
        for definition, group in frame.groupby("definition"):
            typer.echo(f"--- {definition} danger: {title}, R_danger <= {TARGET_EPS:.1%} ---")
            typer.echo(
                group[["method", "configuration", "R_opt", "R_danger", "held"]].to_string(
                    index=False
                )
            )
    for line in ladder_lines(result.ladder):
        typer.echo(line)
    gaps = {d: max(c["max_gap"] for c in v.values()) for d, v in result.self_check.items()}
    typer.echo(f"temperature scaling self-check, largest front gap: {gaps}")
    chosen = result.recommended
    if chosen:
        typer.echo(
            f"monitor: t_low {chosen['t_low']}, t_high {chosen['t_high']}, deadline "
            f"{1e3 * chosen['deadline']:.0f} ms, fallback {chosen['fallback']} "
            f"({chosen['released_130ms']:.1%} of the contacts released within 130 ms, "
            f"{chosen['released_300ms']:.1%} within 300 ms, harmed {chosen['harmed']:.1%}; "
            f"no configuration over 0.5 % beyond a perfect classifier): {out / 'monitor.toml'}"
        )
    else:
        typer.echo("monitor thresholds: no grid point keeps every configuration within 0.5 %")
    typer.echo(f"written to {out}")
