"""Features of a contact that the robot can compute: ``F_ext_hat`` and its line of action.

Both transformers take a table (pandas DataFrame) of samples with the stack's outputs
(``F_ext_hat_x``, ``F_ext_hat_y``, ``F_ext_hat_phi``, ``x_hat_x``, ``x_hat_y``,
``x_hat_phi``) and return a float array, so they sit at the front of a scikit-learn
pipeline and clone, grid-search and cross-validate like any other step.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin

from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

F_EXT_HAT = ("F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi")
X_HAT = ("x_hat_x", "x_hat_y", "x_hat_phi")


def line_of_action_distances(
    model: RobotModel, F_ext_hat: np.ndarray, x_hat: np.ndarray
) -> np.ndarray:
    """Distances of the force's line of action from the three coupling points.

    ROBOT.md: ``u = f / |f|``, the closest point of the line to the platform origin
    ``r0 = [x, y] + M_z [F_y, -F_x] / (F_x^2 + F_y^2)``, ``d_i = |(C_i - r0) x u|``.

    Parameters
    ----------
    model : RobotModel
        The robot's model (for the coupling points at the pose).
    F_ext_hat : numpy.ndarray
        Estimated wrench ``[F_x, F_y, M_z]``, (N, 3).
    x_hat : numpy.ndarray
        Estimated pose, (N, 3).

    Returns
    -------
    numpy.ndarray
        (N, 3) distances (m).
    """
    f = F_ext_hat[:, :2]
    f2 = np.maximum(np.sum(f * f, axis=1), 1e-12)
    u = f / np.sqrt(f2)[:, None]
    r0 = x_hat[:, :2] + F_ext_hat[:, 2:3] * np.column_stack([f[:, 1], -f[:, 0]]) / f2[:, None]
    C = model.coupling_points(x_hat)  # (N, 3, 2)
    d = C - r0[:, None, :]
    return np.abs(d[..., 0] * u[:, None, 1] - d[..., 1] * u[:, None, 0])


class ContactTypeFeatures(TransformerMixin, BaseEstimator):
    """The paper's collision-vs-clamping input: the three components of ``F_ext_hat``."""

    def fit(self, X: pd.DataFrame, y: object = None) -> ContactTypeFeatures:
        """Nothing to learn.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        ContactTypeFeatures
            self.
        """
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """``[F_x, F_y, M_z]`` of ``F_ext_hat``.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.

        Returns
        -------
        numpy.ndarray
            (N, 3).
        """
        return X[list(F_EXT_HAT)].to_numpy(dtype=float)

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            The three names.
        """
        return np.array(F_EXT_HAT, dtype=object)


class ChainFeatures(TransformerMixin, BaseEstimator):
    """The clamped-chain input: ``F_ext_hat`` and the line of action's distances from the
    three coupling points (ROBOT.md), at the pose of the forward kinematics.

    Parameters
    ----------
    robot : RobotParameters
        The model the robot uses (the ``model`` set).
    """

    def __init__(self, robot: RobotParameters | None = None) -> None:
        self.robot = robot

    def fit(self, X: pd.DataFrame, y: object = None) -> ChainFeatures:
        """Check the robot is given.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        ChainFeatures
            self.
        """
        if self.robot is None:
            raise ValueError("ChainFeatures needs the robot's parameters: ChainFeatures(robot)")
        self.model_ = RobotModel(self.robot)
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """``[F_x, F_y, M_z, d_1, d_2, d_3]``.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.

        Returns
        -------
        numpy.ndarray
            (N, 6).
        """
        F = X[list(F_EXT_HAT)].to_numpy(dtype=float)
        x = X[list(X_HAT)].to_numpy(dtype=float)
        return np.column_stack([F, line_of_action_distances(self.model_, F, x)])

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            The six names.
        """
        return np.array([*F_EXT_HAT, "d_1", "d_2", "d_3"], dtype=object)
