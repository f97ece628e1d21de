"""``prcontact reproduce``: the main job, every step on the default configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from prcontact.cli.base import (
    CONFIGS,
    DEFAULT_BENCH,
    DEFAULT_CAMPAIGN,
    DEFAULT_MONITOR,
    DEFAULT_ROBOT,
    DEFAULT_SCENARIO,
    BenchOption,
    ConfigOption,
    CvBlocksOption,
    DrawsOption,
    GridOption,
    app,
    output_directory,
    training_config,
)


@app.command()
def reproduce(
    config: ConfigOption = DEFAULT_ROBOT,
    bench: BenchOption = DEFAULT_BENCH,
    scenarios: Annotated[
        Path, typer.Option(help="Directory of scenario files to run on the bench.")
    ] = DEFAULT_SCENARIO.parent,
    campaign: Annotated[Path, typer.Option(help="Campaign file (TOML).")] = DEFAULT_CAMPAIGN,
    test_campaign: Annotated[
        Path,
        typer.Option(
            help="Campaign file of the closed-loop test (configurations the campaign does "
            "not have)."
        ),
    ] = CONFIGS / "test_campaign.toml",
    out: Annotated[Path, typer.Option(callback=output_directory, help="Output directory.")] = Path(
        "results"
    ),
    n_jobs: Annotated[int, typer.Option(help="Worker processes; -1 for all cores.")] = -1,
    quick: Annotated[bool, typer.Option(help="The quick campaign (smoke runs).")] = False,
    grid: GridOption = "small",
    monitor_config: Annotated[
        Path, typer.Option(help="Contact monitor configuration.")
    ] = DEFAULT_MONITOR,
    cv_blocks: CvBlocksOption = 4,
    draws: DrawsOption = 3,
    analyses: Annotated[
        bool,
        typer.Option(
            help="Also the analyses beyond the main job (make analyses): the learning "
            "curve, the feature ablation and every decision-policy family's fronts, tuned "
            "and certified points (with the out-of-fold predictions they are tuned on)."
        ),
    ] = False,
) -> None:
    """Run the main job on the default configuration.

    So far: the robot model at its home pose (x = 0) for the model and the plant
    parameter sets, printed, written to OUT/home_pose.json and drawn to OUT/robot_home.png;
    then the example scenarios of configs/scenarios/ on the simulated bench, each with its
    log, figure and summary in OUT/scenarios/; then the campaign into the contact
    dataset in OUT/campaign/ (resumed if interrupted), with its summary figure and
    realism figures; then the classifiers (OUT/models/), their evaluation on held-out
    blocks of configurations (or configurations, for a campaign of few) with the
    dangerous-reaction analysis (OUT/evaluation/), the monitor's settings tuned on the
    person's outcome (OUT/compare/; with --analyses also the trade-off fronts of every
    decision-policy family, the learning curve and the feature ablation); then the
    closed-loop test: the test campaign with the monitor just made (OUT/models/,
    OUT/compare/monitor.toml) deciding live in every run, and what happened to the people
    (OUT/closed_loop/outcome.csv), again with the networks of each further training draw
    (OUT/closed_loop/draws.csv); then the real robot's published protocols replayed
    (OUT/real_robot/, configs/icra2023.toml and iros2023.toml); then the report
    (OUT/report/report.html); last, the example scenarios again with the contact monitor
    deciding, each replayed from its log (OUT/monitor/).
    """
    from prcontact.pipeline.reproduce import reproduce as run_reproduce

    run_reproduce(
        config,
        bench,
        scenarios,
        campaign,
        test_campaign,
        out,
        training_config(grid, n_jobs, None, cv_blocks, draws),
        monitor_config,
        quick,
        typer.echo,
        analyses,
        (CONFIGS / "icra2023.toml", CONFIGS / "iros2023.toml"),
    )
