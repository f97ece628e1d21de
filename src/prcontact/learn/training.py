"""The networks every evaluation and training searches, and how they are fitted.

Three networks (:data:`SEARCHED`): the paper's contact-type network, the time-course one
and the chain network. Each is chosen by a grid search folded by configuration, or by
spatial block of configurations (:func:`search_plan`); the searches and then the fits
share pools (:func:`run_searches`, :func:`fit_all`), local or on a Dask cluster.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import joblib
import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.pipeline import Pipeline

from prcontact.learn import search
from prcontact.learn.blocks import SpatialBlocks
from prcontact.learn.classifiers import chain_classifier, contact_type_classifier
from prcontact.learn.config import GRIDS, TrainingConfig
from prcontact.learn.search import Fit, SearchPlan, SearchResult
from prcontact.robot.parameters import RobotParameters

SEARCHED = {"contact_type": "", "contact_type_time_course": "_time_course", "chain": None}
"""The networks every evaluation searches, by name: the suffix of their prediction
columns (``p_clamping<suffix>``), None for the chain network."""


@contextlib.contextmanager
def parallel_backend(scheduler: str | None) -> Iterator[None]:
    """The joblib backend of the pools inside: the local processes, or a Dask cluster.

    Parameters
    ----------
    scheduler : str or None
        Address of a Dask scheduler; None for the local pool.
    """
    if scheduler is None:
        yield
        return
    from distributed import Client

    with Client(scheduler), joblib.parallel_backend("dask"):
        yield


def clamping_labels(samples: pd.DataFrame) -> np.ndarray:
    """The contact-type networks' labels: 1 for a clamping, 0 for a collision.

    Parameters
    ----------
    samples : pandas.DataFrame
        Samples with ``contact_type``.

    Returns
    -------
    numpy.ndarray
        (N,) of int.
    """
    return (samples["contact_type"] == "clamping").to_numpy().astype(int)


def search_plan(
    pipeline: Pipeline,
    X: pd.DataFrame,
    y: np.ndarray,
    groups: np.ndarray,
    robot: RobotParameters,
    config: TrainingConfig,
) -> SearchPlan:
    """The configured grid over ``pipeline``, one fold per group, or per spatial block
    of the groups (:class:`~prcontact.learn.blocks.SpatialBlocks`, ``config.cv_blocks``)
    once there are more groups.

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        Unfitted pipeline from :mod:`prcontact.learn.classifiers`.
    X : pandas.DataFrame
        Training samples.
    y : numpy.ndarray
        Labels.
    groups : numpy.ndarray
        The configuration (or held-out unit) of each sample.
    robot : RobotParameters
        The robot's model (the blocks' coupling radius).
    config : TrainingConfig
        Grid, ``cv_blocks``.

    Returns
    -------
    SearchPlan
        To run with :func:`run_searches`.
    """
    if 0 < config.cv_blocks < len(np.unique(groups)):
        groups = SpatialBlocks(config.cv_blocks, robot, config.random_state).blocks(X, groups)
    return SearchPlan(clone(pipeline), GRIDS[config.grid](), X, y, groups)


def run_searches(plans: list[SearchPlan], config: TrainingConfig) -> list[SearchResult]:
    """The fits of all ``plans`` in one pool (``n_jobs``, or the Dask ``scheduler``).

    Parameters
    ----------
    plans : list of SearchPlan
        The searches.
    config : TrainingConfig
        ``n_jobs``, ``scheduler``.

    Returns
    -------
    list of SearchResult
        In the order of ``plans``.
    """
    with parallel_backend(config.scheduler):
        return search.run_searches(plans, config.n_jobs)


def network_fit(network: str, model: Pipeline, train: pd.DataFrame) -> Fit:
    """How a network of :data:`SEARCHED` is fitted on training samples: the contact-type
    networks on all of them, the chain network on their clampings.

    Parameters
    ----------
    network : str
        A name of :data:`SEARCHED`.
    model : sklearn.pipeline.Pipeline
        The network (cloned here).
    train : pandas.DataFrame
        Training samples.

    Returns
    -------
    Fit
        For :func:`fit_all`.
    """
    if SEARCHED[network] is None:
        clamped = train[train["contact_type"] == "clamping"]
        return Fit(clone(model), clamped, clamped["chain"].to_numpy().astype(int))
    return Fit(clone(model), train, clamping_labels(train))


def network_searches(
    train: pd.DataFrame, robot: RobotParameters, config: TrainingConfig, groups: str
) -> dict[str, SearchPlan]:
    """The grid searches of the three networks on training samples: the paper's
    contact-type network, the time-course one, and the chain network on the clampings.

    Parameters
    ----------
    train : pandas.DataFrame
        Classified samples of the training configurations (already decimated, with the
        time course).
    robot : RobotParameters
        The robot's model.
    config : TrainingConfig
        Training settings.
    groups : str
        The column of ``train`` whose values the folds hold out (:func:`search_plan`):
        ``configuration``, or the evaluation's held-out units.

    Returns
    -------
    dict of str to SearchPlan
        Keyed as :data:`SEARCHED`.
    """
    plans = {}
    for name, suffix in SEARCHED.items():
        if suffix is None:
            network = chain_classifier(robot, random_state=config.random_state)
        else:
            network = contact_type_classifier(
                random_state=config.random_state, time_course=bool(suffix), robot=robot
            )
        fit = network_fit(name, network, train)
        units = fit.X[groups].astype(str).to_numpy()
        plans[name] = search_plan(fit.estimator, fit.X, fit.y, units, robot, config)
    return plans


def fit_all(fits: list[Fit], config: TrainingConfig) -> list[Pipeline]:
    """Fit unfitted estimators on their data in one pool (``n_jobs``, or the Dask
    ``scheduler``), so that a list of small fits keeps every core busy; each distinct fit
    once (:func:`prcontact.learn.search.fit_unique`).

    Parameters
    ----------
    fits : list of Fit
        The fits.
    config : TrainingConfig
        ``n_jobs``, ``scheduler``.

    Returns
    -------
    list of sklearn.pipeline.Pipeline
        The fitted estimators, in the order of ``fits``.
    """
    with parallel_backend(config.scheduler):
        return search.fit_unique(fits, config.n_jobs)
