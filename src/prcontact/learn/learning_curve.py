"""The learning curve's networks: the held-out units predicted by networks trained on
fewer of their training configurations (its statistics: :mod:`prcontact.safety.learning_curve`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline

from prcontact.data.predictions import SOURCES
from prcontact.learn.blocks import SpatialBlocks
from prcontact.learn.predictions import PredictionFits, chain_probabilities, prediction_frame
from prcontact.learn.search import Fit
from prcontact.learn.training import network_fit
from prcontact.learn.units import UNIT
from prcontact.robot.parameters import RobotParameters

CURVE_PROBABILITY = SOURCES["time_course"].column
"""The network of the learning curve (the time-course network): its column in the
predictions, as the curve's family reads it (:mod:`prcontact.safety.learning_curve`)."""


@dataclass(frozen=True)
class CurveTask:
    """One prediction of the learning curve: samples, and the networks that predict them.

    Attributes
    ----------
    kind : str
        ``held_out`` (the held-out unit) or ``inner`` (a block of the training
        configurations, to tune decision policies on).
    training_configurations : int
        The configurations the networks saw.
    outer : str
        The held-out unit of the evaluation the task belongs to.
    unit : str
        The unit of the samples predicted: ``outer``, or the inner block.
    samples : pandas.DataFrame
        The samples predicted.
    contact, chain : Fit
        The fits of the time-course network and of the chain network.
    """

    kind: str
    training_configurations: int
    outer: str
    unit: str
    samples: pd.DataFrame
    contact: Fit
    chain: Fit


def learning_curve_tasks(
    data: pd.DataFrame,
    held_out: str,
    train: pd.DataFrame,
    contact: Pipeline,
    chain: Pipeline,
    robot: RobotParameters,
    batch: PredictionFits,
) -> list[CurveTask]:
    """The networks that predict a held-out unit trained on fewer configurations, added
    to ``batch`` (their tables: :func:`curve_predictions`, once it is fitted).

    For each ``n`` of ``config.learning_curve`` from 2 (one to tune on, one to fit) to
    below the number of training configurations, the time-course network (``contact``,
    with the hyper-parameters the evaluation chose for this held-out unit) and the chain
    network are fitted on ``n`` of them: the first ``n`` of one seeded permutation, so
    the sets are nested. They predict the held-out unit; and, to tune decision policies
    on those ``n`` alone, networks fitted on all but one of ``min(3, n)`` spatial blocks
    of the ``n`` (:class:`~prcontact.learn.blocks.SpatialBlocks`) predict that block's
    samples. A training set without both contact types, or without a clamping, is
    skipped.

    Parameters
    ----------
    data : pandas.DataFrame
        Every classified sample (with the time-course features and the unit,
        :data:`~prcontact.learn.units.UNIT`).
    held_out : str
        The held-out unit.
    train : pandas.DataFrame
        The decimated training samples of the evaluation.
    contact, chain : sklearn.pipeline.Pipeline
        The chosen contact-type (time-course) and chain networks (refitted here).
    robot : RobotParameters
        The robot's model (the blocks' coupling radius).
    batch : PredictionFits
        Where the fits go (its ``config``: sizes, seed).

    Returns
    -------
    list of CurveTask
        The tasks that have both contact types to train on.
    """
    config = batch.config
    poses = train["configuration"].astype(str)
    order = np.random.default_rng(config.random_state).permutation(sorted(poses.unique()))
    test = data[(data[UNIT] == held_out).to_numpy()]
    all_poses = data["configuration"].astype(str)
    planned = []  # (kind, n, fit on, predict, their unit's name)
    for n in sorted(k for k in config.learning_curve if 1 < k < len(order)):
        subset = order[:n]
        fit_on = train[poses.isin(subset).to_numpy()]
        planned.append(("held_out", n, fit_on, test, held_out))
        in_subset = data[all_poses.isin(subset).to_numpy()]
        in_subset_poses = in_subset["configuration"].astype(str)
        blocks = SpatialBlocks(min(3, n), robot, config.random_state)
        groups = blocks.blocks(in_subset, in_subset_poses.to_numpy())
        group_of = dict(zip(in_subset_poses, groups, strict=True))
        fit_groups = fit_on["configuration"].astype(str).map(group_of).to_numpy()
        for group in sorted(set(groups)):
            held_in = in_subset[groups == group]
            planned.append(("inner", n, fit_on[fit_groups != group], held_in, group))
    tasks = []
    for kind, n, fit_on, samples, unit in planned:
        if fit_on["contact_type"].nunique() < 2:  # also: no clamping for the chain
            continue
        tasks.append(
            CurveTask(
                kind,
                n,
                held_out,
                unit,
                samples,
                batch.add(network_fit("contact_type_time_course", contact, fit_on)),
                batch.add(network_fit("chain", chain, fit_on)),
            )
        )
    return tasks


def _curve_table(task: CurveTask, batch: PredictionFits) -> pd.DataFrame:
    samples = task.samples
    chain = chain_probabilities(batch.model(task.chain), samples)
    table = prediction_frame(samples, task.unit, chain)
    table["pose_configuration"] = samples["configuration"].astype(str).to_numpy()  # tuning units
    table[CURVE_PROBABILITY] = batch.model(task.contact).predict_proba(samples)[:, 1]
    if task.kind == "inner":
        table = table.assign(outer=task.outer)
    return table.assign(
        training_configurations=task.training_configurations, every_configuration=False
    )


def curve_predictions(
    tasks: list[CurveTask],
    batch: PredictionFits,
    data: pd.DataFrame,
    predictions: pd.DataFrame,
    inner: pd.DataFrame | None,
) -> tuple[pd.DataFrame | None, pd.DataFrame | None]:
    """The learning curve's held-out and inner predictions: the tasks' tables, and its
    last point (``every_configuration``: all the training configurations of each held-out
    unit), the evaluation's own predictions of the same network.

    Parameters
    ----------
    tasks : list of CurveTask
        Of :func:`learning_curve_tasks`, for every held-out unit.
    batch : PredictionFits
        Fitted.
    data : pandas.DataFrame
        Every classified sample, with its unit.
    predictions : pandas.DataFrame
        The evaluation's held-out predictions.
    inner : pandas.DataFrame or None
        Its inner predictions, if made.

    Returns
    -------
    tuple of (pandas.DataFrame or None, pandas.DataFrame or None)
        Held-out and inner tables with :data:`CURVE_PROBABILITY`,
        ``training_configurations`` and ``every_configuration``; both None without
        tasks.
    """
    if not tasks:
        return None, None
    poses = data["configuration"].astype(str)
    units = data[UNIT]
    n_all = poses.nunique()
    training = {u: n_all - poses[units == u].nunique() for u in units.unique()}
    columns = [*prediction_frame(data.iloc[:0], "", np.zeros((0, 3))).columns, CURVE_PROBABILITY]
    if "pose_configuration" in predictions:
        columns.append("pose_configuration")
    frames = {"held_out": [], "inner": []}
    for task in tasks:
        frames[task.kind].append(_curve_table(task, batch))
    full = predictions[columns]
    frames["held_out"].append(
        full.assign(
            training_configurations=full["configuration"].map(training).to_numpy(),
            every_configuration=True,
        )
    )
    if inner is not None:
        full = inner[[*columns, "outer"]]
        frames["inner"].append(
            full.assign(
                training_configurations=full["outer"].map(training).to_numpy(),
                every_configuration=True,
            )
        )
    held_out, inner_curve = (pd.concat(frames[k], ignore_index=True) for k in frames)
    return held_out, inner_curve
