"""Spatial blocks of configurations: cross-validation that holds out nearby poses together.

A campaign over the workspace has many configurations (poses), and neighbouring ones look
alike to a network: holding out one at a time would test each on poses next to its
training ones. :class:`SpatialBlocks` groups the configurations into blocks of nearby
poses instead, and holds out one block at a time.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pandas as pd
from sklearn.cluster import KMeans
from sklearn.model_selection import LeaveOneGroupOut

from prcontact.errors import ConfigError
from prcontact.robot.parameters import RobotParameters


class SpatialBlocks:
    """Leave-one-block-out cross-validation over blocks of nearby configurations.

    In the manner of scikit-learn's ``GroupKFold``: ``groups`` are the configurations of
    the samples and a configuration never spans two folds. Each configuration's pose is
    the median of the robot's own pose estimate over its samples (``x_hat_x``,
    ``x_hat_y`` and ``x_hat_phi``, the rotation scaled by the robot's
    :attr:`~prcontact.robot.parameters.RobotParameters.coupling_radius`); k-means groups
    the poses into ``n_splits`` blocks, so a block's configurations lie near each other
    and away from the other blocks'. Where the caller needs the blocks by name (the
    held-out units of the evaluation), :meth:`blocks` gives them.

    Parameters
    ----------
    n_splits : int
        Blocks, at most the number of configurations.
    robot : RobotParameters
        The robot's model (its coupling radius).
    random_state : int
        Seed of k-means.
    """

    def __init__(self, n_splits: int, robot: RobotParameters, random_state: int = 0) -> None:
        self.n_splits = n_splits
        self.robot = robot
        self.random_state = random_state

    def blocks(self, X: pd.DataFrame, groups: np.ndarray) -> np.ndarray:
        """The block of each sample.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with ``x_hat_x``, ``x_hat_y``, ``x_hat_phi``.
        groups : numpy.ndarray
            The configuration of each sample.

        Returns
        -------
        numpy.ndarray
            ``block_0`` ... ``block_<n_splits - 1>``, per sample.

        Raises
        ------
        ValueError
            With fewer configurations than blocks.
        """
        frame = pd.DataFrame(
            {
                "configuration": np.asarray(groups),
                "x": X["x_hat_x"].to_numpy(),
                "y": X["x_hat_y"].to_numpy(),
                "phi": self.robot.coupling_radius * X["x_hat_phi"].to_numpy(),
            }
        )
        poses = frame.groupby("configuration", sort=True)[["x", "y", "phi"]].median()
        if self.n_splits > len(poses):
            raise ConfigError(
                f"{self.n_splits} spatial blocks of {len(poses)} configurations: at most one "
                "block per configuration; lower --cv-blocks or simulate more configurations"
            )
        kmeans = KMeans(n_clusters=self.n_splits, n_init=10, random_state=self.random_state)
        labels = kmeans.fit_predict(poses)
        block = dict(zip(poses.index, (f"block_{b}" for b in labels), strict=True))
        return frame["configuration"].map(block).to_numpy()

    def split(
        self, X: pd.DataFrame, y: np.ndarray | None = None, groups: np.ndarray | None = None
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Training and test indices of each fold: one fold holds out each block, in the
        order of the blocks' names.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with ``x_hat_x``, ``x_hat_y``, ``x_hat_phi``.
        y : numpy.ndarray, optional
            Ignored.
        groups : numpy.ndarray
            The configuration of each sample.

        Yields
        ------
        train, test : numpy.ndarray
            Row indices of the fold.
        """
        if groups is None:
            raise ValueError("SpatialBlocks needs the configuration of each sample: groups=")
        yield from LeaveOneGroupOut().split(X, y, self.blocks(X, groups))

    def get_n_splits(self, X: object = None, y: object = None, groups: object = None) -> int:
        """The number of folds: ``n_splits``.

        Parameters
        ----------
        X, y, groups : object
            Ignored.

        Returns
        -------
        int
            ``n_splits``.
        """
        return self.n_splits
