"""Whether each reaction would be dangerous for each classified sample.

Two definitions (``../shared/design/EVALUATION.md``):

- **geometric** (the seed paper's rule): a retraction ``dx = d_react [n_f, 0]`` for a true
  clamping of chain j is dangerous if it closes the clamping angle,
  ``d q_cl,j = -(d qp_j / dx) dx < 0``; a structure opening of chain k (platform rotation
  ``dphi_k = -phi_SO sign(d qp_k / d phi)``) is dangerous for a true collision if it
  moves the structure against the true contact force, ``F_ext^T [0, 0, dphi_k] < 0``,
  and for a true clamping of chain j (k != j, the wrong chain) if it closes chain j;
- **simulated**: the counterfactual branch of that reaction, from the decision instant
  nearest the sample (the last one for later samples), raised the contact force above
  its value at that instant (by the campaign's margin) or above the ISO/TS 15066 limit.

The directions the robot would command come from its own estimates (``F_ext_hat``, the
model at ``x_hat``); their effect is judged with the true pose and the true force.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

REACTION_COLUMNS = (
    "retraction",
    "structure_opening_1",
    "structure_opening_2",
    "structure_opening_3",
)


def opening_rotations(model: RobotModel, x_hat: np.ndarray, phi_so: float) -> np.ndarray:
    """The platform rotation of a structure opening of each chain, ``-phi_SO sign(dqp_k/dphi)``.

    Parameters
    ----------
    model : RobotModel
        The robot's model.
    x_hat : numpy.ndarray
        Estimated poses, (N, 3).
    phi_so : float
        ``phi_SO`` (rad).

    Returns
    -------
    numpy.ndarray
        (N, 3): the rotation for chain 0, 1, 2 (rad).
    """
    dqp_dphi = model.passive_angle_gradient(x_hat)[:, :, 2]
    return -phi_so * np.where(dqp_dphi >= 0.0, 1.0, -1.0)


def geometric_danger(
    samples: pd.DataFrame, model: RobotModel, d_react: float, phi_so: float
) -> pd.DataFrame:
    """The geometric rule for each reaction and sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples (stack outputs and truth).
    model : RobotModel
        The robot's model.
    d_react : float
        Retraction distance (m).
    phi_so : float
        Structure-opening angle (rad).

    Returns
    -------
    pandas.DataFrame
        Boolean columns ``retraction``, ``structure_opening_1`` .. ``_3``, same index.
    """
    F_hat = samples[["F_ext_hat_x", "F_ext_hat_y"]].to_numpy()
    x_hat = samples[["x_hat_x", "x_hat_y", "x_hat_phi"]].to_numpy()
    x_true = samples[["x_true_x", "x_true_y", "x_true_phi"]].to_numpy()
    M_true = samples["F_ext_true_phi"].to_numpy()
    clamping = (samples["contact_type"] == "clamping").to_numpy()
    chain = samples["chain"].to_numpy().astype(int)
    n = len(samples)
    # the closing of the true chain by a motion dx: d q_cl,j = -(d qp_j / dx) dx
    grad = model.passive_angle_gradient(x_true)  # (N, 3 chains, 3)
    j = np.where(clamping, chain, 0)
    grad_j = grad[np.arange(n), j]  # (N, 3)
    n_f = F_hat / np.maximum(np.linalg.norm(F_hat, axis=1, keepdims=True), 1e-12)
    dq_cl_retract = -(grad_j[:, :2] * (d_react * n_f)).sum(axis=1)
    out = {"retraction": clamping & (dq_cl_retract < 0.0)}
    dphi = opening_rotations(model, x_hat, phi_so)
    for k in range(3):
        closes_true_chain = -grad_j[:, 2] * dphi[:, k] < 0.0
        against_force = M_true * dphi[:, k] < 0.0
        out[f"structure_opening_{k + 1}"] = np.where(
            clamping, closes_true_chain & (chain != k), against_force
        )
    return pd.DataFrame(out, index=samples.index)


def simulated_danger(samples: pd.DataFrame, counterfactuals: pd.DataFrame) -> pd.DataFrame:
    """The counterfactual outcome of each reaction for each sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples (``event_id``, ``t_since_detection``).
    counterfactuals : pandas.DataFrame
        The dataset's counterfactuals table.

    Returns
    -------
    pandas.DataFrame
        Boolean columns ``retraction``, ``structure_opening_1`` .. ``_3``, same index:
        the branch raised the force or exceeded the ISO limit.
    """
    cf = counterfactuals[counterfactuals["reaction"].isin(REACTION_COLUMNS)]
    danger = (cf["raised_force"] | cf["exceeds_iso_limit"]).to_numpy()
    table = pd.DataFrame(
        {
            "event_id": cf["event_id"].to_numpy(),
            "t": cf["t_after_detection"].to_numpy(),
            "reaction": cf["reaction"].astype(str).to_numpy(),
            "danger": danger,
        }
    ).pivot_table(index=["event_id", "t"], columns="reaction", values="danger", aggfunc="first")
    out = pd.DataFrame(False, index=samples.index, columns=list(REACTION_COLUMNS))
    for event, group in samples.groupby("event_id"):
        if event not in table.index.get_level_values(0):
            continue
        rows = table.loc[event]
        instants = rows.index.to_numpy()
        t = group["t_since_detection"].to_numpy()
        nearest = np.abs(t[:, None] - instants[None, :]).argmin(axis=1)
        values = rows[list(REACTION_COLUMNS)].to_numpy(dtype=bool)[nearest]
        out.loc[group.index, list(REACTION_COLUMNS)] = values
    return out


def danger_tables(
    samples: pd.DataFrame,
    counterfactuals: pd.DataFrame,
    robot: RobotParameters,
    d_react: float,
    phi_so: float,
) -> dict[str, pd.DataFrame]:
    """Both definitions for every classified sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples.
    counterfactuals : pandas.DataFrame
        The counterfactuals table.
    robot : RobotParameters
        The robot's model.
    d_react, phi_so : float
        The reactions' retraction distance (m) and opening angle (rad).

    Returns
    -------
    dict
        ``{"geometric": ..., "simulated": ...}`` as from the two functions above.
    """
    model = RobotModel(robot)
    return {
        "geometric": geometric_danger(samples, model, d_react, phi_so),
        "simulated": simulated_danger(samples, counterfactuals),
    }
