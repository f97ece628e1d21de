"""The robot at its home pose: joint angles, conditioning, ``J_x,qa`` and ``M_x`` of each
parameter set, the model error between them, and a drawing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from prcontact.io import write_json
from prcontact.robot import RobotModel
from prcontact.robot.parameters import RobotParameters


def pose_summary(model: RobotModel, x: np.ndarray) -> dict:
    """Joint angles, clamping angles, conditioning, ``J_x,qa`` and ``M_x`` at one pose.

    Parameters
    ----------
    model : RobotModel
        The robot.
    x : array_like
        Platform pose ``[x, y, phi]`` (m, m, rad).

    Returns
    -------
    dict
        JSON-serialisable; angles in degrees (keys end in ``_deg``).
    """
    x = np.asarray(x, dtype=float)
    angles = model.inverse_kinematics(x)
    measure = model.singularity_measure(x)
    return {
        "x": [float(x[0]), float(x[1])],
        "phi_deg": float(np.rad2deg(x[2])),
        "qa_deg": np.rad2deg(angles.qa).tolist(),
        "qp_deg": np.rad2deg(angles.qp).tolist(),
        "qc_deg": np.rad2deg(angles.qc).tolist(),
        "q_cl_deg": np.rad2deg(angles.q_cl).tolist(),
        "singularity_measure": {
            "platform": float(measure.platform),
            "legs": float(measure.legs),
        },
        "J_x_qa": model.jacobian_x_qa(x).tolist(),
        "M_x": model.mass_matrix(x).tolist(),
    }


def format_summary(summary: dict) -> str:
    """Human-readable text of :func:`pose_summary`.

    Parameters
    ----------
    summary : dict
        Output of :func:`pose_summary`.

    Returns
    -------
    str
        Several lines of text.
    """

    def row(values: list[float], fmt: str = "10.4f") -> str:
        return " ".join(f"{v:{fmt}}" for v in values)

    s = summary
    lines = [
        f"pose        x = {s['x'][0]:.4f} m, y = {s['x'][1]:.4f} m, phi = {s['phi_deg']:.3f} deg",
        f"qa  (deg) {row(s['qa_deg'])}",
        f"qp  (deg) {row(s['qp_deg'])}",
        f"qc  (deg) {row(s['qc_deg'])}",
        f"q_cl(deg) {row(s['q_cl_deg'])}",
        f"singularity measure: platform {s['singularity_measure']['platform']:.3f}, "
        f"legs {s['singularity_measure']['legs']:.3f} (0 = singular)",
        "J_x,qa (m/rad, rad/rad):",
        *(f"          {row(r, '10.5f')}" for r in s["J_x_qa"]),
        "M_x (kg, kg m, kg m^2):",
        *(f"          {row(r, '10.5f')}" for r in s["M_x"]),
    ]
    return "\n".join(lines)


def home_pose(sets: dict[str, RobotParameters], config: Path, out: Path, echo=print) -> dict:
    """Every parameter set at ``x = 0``: printed, written to ``OUT/home_pose.json`` and
    drawn to ``OUT/robot_home.png`` (the ``model`` set, else the first).

    Parameters
    ----------
    sets : dict of str to RobotParameters
        The robot file's parameter sets.
    config : Path
        That file (recorded in the JSON).
    out : Path
        Output directory.
    echo : callable
        Where the text goes.

    Returns
    -------
    dict
        What ``home_pose.json`` holds.
    """
    from prcontact.report.robot_figure import save_robot_figure

    home = np.zeros(3)
    results = {"config": str(config), "sets": {}}
    for name, params in sets.items():
        summary = pose_summary(RobotModel(params), home)
        results["sets"][name] = summary
        echo(f"--- {name} ---\n{format_summary(summary)}")
    if "model" in sets and "plant" in sets:
        M_model = np.array(results["sets"]["model"]["M_x"])
        M_plant = np.array(results["sets"]["plant"]["M_x"])
        error = float(np.abs(M_plant - M_model).max() / np.abs(M_model).max())
        results["model_error_M_x_relative"] = error
        echo(f"model error at home: max |M_x,plant - M_x,model| / max |M_x| = {error:.2%}")
    write_json(out / "home_pose.json", results)
    model_set = sets["model"] if "model" in sets else next(iter(sets.values()))
    save_robot_figure(RobotModel(model_set), home, out / "robot_home.png")
    echo(f"wrote {out / 'home_pose.json'} and {out / 'robot_home.png'}")
    return results
