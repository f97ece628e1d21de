"""How the classifiers are trained: the grids by name and the training settings."""

from __future__ import annotations

from dataclasses import dataclass, replace

from prcontact.errors import ConfigError
from prcontact.learn.classifiers import paper_grid, small_grid

GRIDS = {"small": small_grid, "paper": paper_grid}
"""The hyper-parameter grids by the name :attr:`TrainingConfig.grid` gives them."""


@dataclass(frozen=True)
class TrainingConfig:
    """How the classifiers are trained.

    Parameters
    ----------
    grid : str
        ``small`` (12 points, the default run) or ``paper`` (the seed's 200 points).
    decimate : int
        Train on every ``decimate``-th detected sample: 1 kHz samples of one contact are
        nearly the same, so this loses little and saves the time of a factor ``decimate``.
        Evaluation uses every sample.
    random_state : int
        Seed of the networks.
    n_jobs : int
        Parallel fits (joblib), -1 for all cores.
    scheduler : str or None
        Address of a Dask scheduler to run the grid searches on.
    ensemble_members : int
        Members of the deep ensemble of contact-type networks (the chosen architecture,
        each with its own seed and a bootstrap sample of the training events); 0 for none.
    cv_blocks : int
        The units held out (by the evaluation) and cross-validated over (by the grid
        searches): ``K`` spatial blocks of configurations
        (:class:`~prcontact.learn.blocks.SpatialBlocks`) once there are more
        configurations than ``K``, so that a campaign over the workspace is not
        cross-validated in one fold per pose and its test poses lie away from the
        training ones; else, and for 0, one configuration each (the paper's).
    learning_curve : tuple of int
        Numbers of training configurations of the learning curve
        (:func:`prcontact.learn.learning_curve.learning_curve_tasks`), each below the
        number the held-out unit leaves for training; the curve's last point is the
        evaluation itself (all of them). Empty for none.
    feature_ablation : bool
        Also score which input features carry across poses
        (:func:`prcontact.learn.ablation.feature_ablation`).
    inner_predictions : bool
        Also predict each training unit of every held-out unit out of fold, with the
        chosen hyper-parameters and the deep ensembles (``inner_predictions``): what
        ``prcontact compare`` tunes and certifies the policy families on without the
        held-out data. The monitor's own settings are tuned without them.
    draws : int
        Training draws of the monitor's networks (:meth:`draw`): the first is the trained
        models; each further one refits the chosen architectures with its own seeds and
        thinning phase, so that the closed-loop figures come with the spread the
        training draw gives them.
    """

    grid: str = "small"
    decimate: int = 20
    random_state: int = 0
    n_jobs: int = -1
    scheduler: str | None = None
    ensemble_members: int = 5
    cv_blocks: int = 4
    learning_curve: tuple[int, ...] = (3, 6, 12)
    feature_ablation: bool = True
    inner_predictions: bool = True
    draws: int = 1

    def __post_init__(self) -> None:
        if self.draws < 1:
            raise ConfigError(f"draws = {self.draws}: at least 1 (the trained models)")

    def draw(self, k: int) -> tuple[TrainingConfig, int]:
        """The settings of training draw ``k`` and its thinning phase: draw 0 is this
        configuration, with phase 0; draw ``k`` seeds its networks from
        ``random_state + 1000 k`` and trains on every ``decimate``-th sample from the
        ``k``-th on.

        Parameters
        ----------
        k : int
            The draw, ``0 <= k < draws``.

        Returns
        -------
        tuple of (TrainingConfig, int)
            The draw's settings and the first training sample.
        """
        if not 0 <= k < self.draws:
            raise ValueError(f"draw {k} is not one of the {self.draws} draws")
        return replace(self, random_state=self.random_state + 1000 * k), k % self.decimate
