"""``prcontact robot`` and ``prcontact dataset``: inspect the robot model and a dataset."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from prcontact.cli.base import (
    DEFAULT_ROBOT,
    ConfigOption,
    SetOption,
    dataset_app,
    robot_app,
)
from prcontact.pipeline.home import format_summary, pose_summary
from prcontact.robot import RobotModel, load_robot


@robot_app.command("pose")
def robot_pose(
    x: Annotated[float, typer.Argument(help="Platform x (m).")] = 0.0,
    y: Annotated[float, typer.Argument(help="Platform y (m).")] = 0.0,
    phi_deg: Annotated[float, typer.Argument(help="Platform angle phi (deg).")] = 0.0,
    config: ConfigOption = DEFAULT_ROBOT,
    set_name: SetOption = "model",
    png: Annotated[
        Path | None, typer.Option(help="Also draw the robot to this image (PNG or SVG).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """Print joint angles, clamping angles, J_x,qa and M_x of the robot at one pose."""
    model = RobotModel(load_robot(config, set_name))
    pose = np.array([x, y, np.deg2rad(phi_deg)])
    summary = pose_summary(model, pose)
    typer.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))
    if png is not None:
        from prcontact.report.robot_figure import save_robot_figure

        save_robot_figure(model, pose, png)
        typer.echo(f"drawn to {png}", err=True)


@robot_app.command("params")
def robot_params(config: ConfigOption = DEFAULT_ROBOT, set_name: SetOption = "model") -> None:
    """Print one parameter set of a robot file, as loaded (SI units, angles in degrees)."""
    params = load_robot(config, set_name)
    p = params.platform
    typer.echo(f"{config} [{set_name}]")
    typer.echo(f"platform  m = {p.mass:.5g} kg, com = {p.com} m, I = {p.inertia:.5g} kg m^2")
    for i, leg in enumerate(params.legs):
        typer.echo(
            f"leg {i + 1}     B = ({leg.base[0]:.5f}, {leg.base[1]:.5f}) m, "
            f"psi = {np.rad2deg(leg.psi):.4f} deg, l1 = {leg.l1:.5f} m, l2 = {leg.l2:.5f} m, "
            f"b = ({leg.coupling[0]:.5f}, {leg.coupling[1]:.5f}) m, mode {leg.working_mode:+d}"
        )
        for name, body in (("active", leg.active), ("passive", leg.passive)):
            typer.echo(
                f"  {name:8s} m = {body.mass:.5g} kg, com = ({body.com[0]:.4f}, "
                f"{body.com[1]:.4f}) m, I = {body.inertia:.5g} kg m^2"
            )
        for name, f in (
            ("active", leg.friction_active),
            ("passive", leg.friction_passive),
            ("coupling", leg.friction_coupling),
        ):
            typer.echo(
                f"  friction {name:8s} viscous {f.viscous:.5g} N m s/rad, coulomb "
                f"{f.coulomb:.5g} N m"
            )


@dataset_app.command("summary")
def dataset_summary(
    directory: Annotated[Path, typer.Argument(help="Campaign output directory.")],
    figure: Annotated[
        Path | None, typer.Option(help="Figure file (default DIRECTORY/summary.png).")
    ] = None,
) -> None:
    """Counts per configuration, case and class, and figures of the force distributions."""
    from prcontact.data.store import load_dataset
    from prcontact.report.dataset_figures import counts, save_summary_figure

    data = load_dataset(directory)
    typer.echo(counts(data).to_string())
    path = save_summary_figure(data, figure or directory / "summary.png")
    typer.echo(f"figure: {path}")
