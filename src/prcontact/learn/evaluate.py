"""Held-out evaluation, one unit out at a time.

A held-out unit is a configuration or, with ``cv_blocks``, a spatial block of
configurations (:mod:`prcontact.learn.units`). Hyper-parameters are chosen on the training
units only (grid search with one fold per training unit, scored by balanced accuracy,
:mod:`prcontact.learn.training`); the held-out unit is predicted by the refitted best
model, with the deep ensembles, the unfamiliarity score and temperature scaling
(:mod:`prcontact.learn.uncertainty`), and by the learning curve's networks
(:mod:`prcontact.learn.learning_curve`) and the further training draws'. Samples of one
event are never split: folds are whole configurations.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.pipeline import Pipeline

from prcontact.data.predictions import MONITOR_SOURCE, SOURCES
from prcontact.learn.config import TrainingConfig
from prcontact.learn.learning_curve import CurveTask, curve_predictions, learning_curve_tasks
from prcontact.learn.predictions import (
    PredictionFits,
    SharedInputs,
    TableNetworks,
    prediction_frame,
)
from prcontact.learn.search import Fit, SearchResult
from prcontact.learn.training import network_fit, network_searches, run_searches
from prcontact.learn.uncertainty import ensemble_fits, temperature_scaled, unfamiliarity
from prcontact.learn.units import UNIT, HeldOutUnits, held_out_units, training_samples
from prcontact.robot.parameters import RobotParameters


@dataclass
class Evaluation:
    """Result of the held-out evaluation (:func:`leave_one_unit_out`).

    Attributes
    ----------
    predictions : pandas.DataFrame
        One row per classified sample of every held-out configuration: ``sample``
        (index into the samples table), ``event_id``, ``configuration``,
        ``t_since_detection``, the true ``contact_type`` and ``chain``, ``p_clamping``
        (and ``p_clamping_temperature``, after temperature scaling), the time-course
        network's ``p_clamping_time_course``, the deep ensembles' columns, the
        ``unfamiliarity`` and ``p_chain_0`` .. ``p_chain_2``, from models that did not
        see the configuration.
    searches : pandas.DataFrame
        Grid-search results: held-out configuration, model, parameters, mean fold score,
        whether it was chosen.
    seconds : dict
        Wall time of the grid searches (every held-out unit's, in one pool) and of the
        networks the predictions need (``grid searches``, ``networks``).
    inner_predictions : pandas.DataFrame or None
        For each held-out configuration (``outer``), predictions of each training
        configuration by models fitted on the other training configurations only, with
        the hyper-parameters chosen for ``outer`` (both networks and their ensembles):
        data to tune and certify decision policies on.
    curve_predictions, curve_inner_predictions : pandas.DataFrame or None
        The learning curve's held-out and inner predictions
        (:func:`~prcontact.learn.learning_curve.curve_predictions`), with
        ``training_configurations`` and ``every_configuration`` (the evaluation's own
        predictions, trained on all the training configurations of their held-out unit).
    draw_predictions : pandas.DataFrame or None
        With ``config.draws > 1``: the held-out predictions of the monitor's networks (the
        chain network and the time-course ensemble, the architectures chosen for each
        unit) refitted with each further training draw's seeds and thinning phase
        (:meth:`TrainingConfig.draw`), column ``draw``: the spread of the offline
        figures over training draws (:func:`draw_tables`).
    """

    predictions: pd.DataFrame
    searches: pd.DataFrame
    seconds: dict = field(default_factory=dict)
    inner_predictions: pd.DataFrame | None = None
    curve_predictions: pd.DataFrame | None = None
    curve_inner_predictions: pd.DataFrame | None = None
    draw_predictions: pd.DataFrame | None = None


DRAW_PROBABILITY = MONITOR_SOURCE.column
"""The probability column of the monitor's contact-type networks (the time-course
ensemble) in the predictions of the further training draws."""


@dataclass(frozen=True)
class DrawFits:
    """The monitor's networks of one further training draw for one held-out unit.

    Attributes
    ----------
    draw : int
        The draw, ``k >= 1``.
    chain : Fit
        The chain network.
    members : tuple of Fit
        The time-course ensemble's members.
    """

    draw: int
    chain: Fit
    members: tuple[Fit, ...]


def add_draw_fits(
    data: pd.DataFrame,
    unit: str,
    chosen: dict[str, Pipeline],
    config: TrainingConfig,
    batch: PredictionFits,
) -> list[DrawFits]:
    """The fits of the monitor's networks of each further training draw for one held-out
    unit, added to ``batch``: the chain network and the time-course ensemble, with the
    architectures chosen for the unit, the draw's seeds and its thinning phase (as
    ``prcontact train`` makes the draws of the deployed networks).

    Parameters
    ----------
    data : pandas.DataFrame
        Every classified sample of every unit.
    unit : str
        The unit held out.
    chosen : dict of str to Pipeline
        The networks chosen for the unit (:data:`~prcontact.learn.training.SEARCHED`).
    config : TrainingConfig
        ``draws`` and the draw-0 seeds.
    batch : PredictionFits
        Where the fits go.

    Returns
    -------
    list of DrawFits
        Per draw ``k >= 1``.
    """
    draws = []
    for k in range(1, config.draws):
        drawn, phase = config.draw(k)
        train = training_samples(data.iloc[phase:], unit, config.decimate)
        chain = clone(chosen["chain"]).set_params(mlp__random_state=drawn.random_state)
        members = ensemble_fits(chosen["contact_type_time_course"], train, drawn)
        draws.append(
            DrawFits(
                k,
                batch.add(network_fit("chain", chain, train)),
                tuple(batch.add(m) for m in members),
            )
        )
    return draws


def draw_tables(
    test: pd.DataFrame, unit: str, draws: list[DrawFits], batch: PredictionFits
) -> list[pd.DataFrame]:
    """The held-out predictions of one unit by each further draw's networks
    (:func:`add_draw_fits`, fitted).

    Parameters
    ----------
    test : pandas.DataFrame
        The unit's samples.
    unit : str
        The unit.
    draws : list of DrawFits
        From :func:`add_draw_fits`.
    batch : PredictionFits
        Fitted.

    Returns
    -------
    list of pandas.DataFrame
        Per draw: :func:`~prcontact.learn.predictions.prediction_frame` with
        :data:`DRAW_PROBABILITY` and ``draw``.
    """
    inputs = SharedInputs(test)
    tables = []
    for draw in draws:
        table = prediction_frame(test, unit, inputs.chain_probabilities(batch.model(draw.chain)))
        p = [inputs.predict_proba(batch.model(m))[:, 1] for m in draw.members]
        table[DRAW_PROBABILITY] = np.mean(p, axis=0)
        tables.append(table.assign(draw=draw.draw))
    return tables


@dataclass(frozen=True)
class UnitNetworks:
    """The networks planned for one held-out unit (fitted in one :class:`PredictionFits`).

    Attributes
    ----------
    held_out : TableNetworks
        The chosen networks refitted on every training sample, to predict the unit.
    inner : dict of str to TableNetworks
        Per training unit predicted out of fold: the networks fitted without it.
    curve : list of CurveTask
        The learning curve's.
    draws : list of DrawFits
        The further training draws'.
    """

    held_out: TableNetworks
    inner: dict[str, TableNetworks]
    curve: list[CurveTask]
    draws: list[DrawFits]


def _plan_unit(
    units: HeldOutUnits,
    unit: str,
    train: pd.DataFrame,
    found: dict[str, SearchResult],
    robot: RobotParameters,
    config: TrainingConfig,
    batch: PredictionFits,
) -> UnitNetworks:
    chosen = {name: result.best_estimator() for name, result in found.items()}
    # the held-out unit's networks refitted on every training sample; per fold inside
    # the training units (out-of-fold predictions with the chosen hyper-parameters, for
    # tuning decision policies without the held-out data) the search's own networks
    # of that fold; with the deep ensembles of each
    held_out = batch.add_table(chosen, train)
    inner = {}
    for name in sorted(train[UNIT].unique()) if config.inner_predictions else ():
        fit_on = train[(train[UNIT] != name).to_numpy()]
        if fit_on.empty or fit_on["contact_type"].nunique() < 2:
            continue
        folds = {
            network: result.fold_model(name)
            for network, result in found.items()
            if name in result.plan.fold_names
        }
        inner[name] = batch.add_table({**chosen, **folds}, fit_on, given=set(folds))
    curve = []
    if config.learning_curve:
        curve = learning_curve_tasks(
            units.samples,
            unit,
            train,
            chosen["contact_type_time_course"],
            chosen["chain"],
            robot,
            batch,
        )
    draws = add_draw_fits(units.samples, unit, chosen, config, batch)
    return UnitNetworks(held_out, inner, curve, draws)


def leave_one_unit_out(
    samples: pd.DataFrame,
    robot: RobotParameters,
    config: TrainingConfig,
    on_step: Callable[[str, int], None] | None = None,
) -> Evaluation:
    """Train on all units but one and predict it, for each in turn: the units are the
    configurations or, with ``config.cv_blocks``, spatial blocks of configurations
    (:func:`~prcontact.learn.units.held_out_units`); then the tables' ``configuration``
    names the held-out block and ``pose_configuration`` each sample's configuration.

    Two contact-type networks are evaluated side by side: the paper's (``F_ext_hat``
    only: ``p_clamping``) and one with the contact's time course
    (``p_clamping_time_course``); each with its deep ensemble (``..._ensemble`` and the
    members' standard deviation ``ensemble_std``, ``ensemble_time_course_std``).

    Parameters
    ----------
    samples : pandas.DataFrame
        The dataset's samples table (whole event logs: the time-course features reach
        back before the detection).
    robot : RobotParameters
        The robot's model.
    config : TrainingConfig
        Training settings.
    on_step : callable, optional
        ``on_step(step, steps)`` after the grid searches and after the networks (the
        step's name, how many there are), for progress.

    Returns
    -------
    Evaluation
        Held-out predictions, grid-search tables, timings.
    """
    units = held_out_units(samples, robot, config)
    data = units.samples
    trains = {unit: training_samples(data, unit, config.decimate) for unit in units.names}
    # every grid search of every held-out unit in one pool, then every network the
    # predictions need in another: no core waits at the end of one unit's search
    t0 = time.perf_counter()
    plans = {unit: network_searches(trains[unit], robot, config, UNIT) for unit in units.names}
    results = iter(run_searches([p for unit in plans.values() for p in unit.values()], config))
    searched = {unit: {name: next(results) for name in plans[unit]} for unit in units.names}
    seconds = {"grid searches": time.perf_counter() - t0}
    if on_step is not None:
        on_step("grid searches", 2)
    t0 = time.perf_counter()
    batch = PredictionFits(config)
    planned = {
        unit: _plan_unit(units, unit, trains[unit], searched[unit], robot, config, batch)
        for unit in units.names
    }
    batch.fit()
    seconds["networks"] = time.perf_counter() - t0
    if on_step is not None:
        on_step("networks", 2)
    predictions, searches, inner_predictions = [], [], []
    for unit, networks in planned.items():
        is_test = (data[UNIT] == unit).to_numpy()
        test = data[is_test]
        table = batch.predictions(networks.held_out, test, unit, units.by_blocks)
        # temperature scaling on the training configurations' samples the fit left out
        # (every decimate-th sample trained; the others calibrate)
        calibration = data[~is_test].drop(index=trains[unit].index)
        table[SOURCES["temperature"].column] = temperature_scaled(
            batch.network(networks.held_out, "contact_type"), calibration, test
        )
        table["unfamiliarity"] = unfamiliarity(trains[unit], test, config.random_state)
        predictions.append(table)
        for inner, inner_networks in networks.inner.items():
            table = batch.predictions(inner_networks, units.of(inner), inner, units.by_blocks)
            inner_predictions.append(table.assign(outer=unit))
        searches += [r.table(unit, name) for name, r in searched[unit].items()]
    inner = pd.concat(inner_predictions, ignore_index=True) if inner_predictions else None
    predictions = pd.concat(predictions, ignore_index=True)
    curve = [task for networks in planned.values() for task in networks.curve]
    curve_frames = curve_predictions(curve, batch, data, predictions, inner)
    drawn = [
        table
        for unit, networks in planned.items()
        for table in draw_tables(units.of(unit), unit, networks.draws, batch)
    ]
    return Evaluation(
        predictions,
        pd.concat(searches, ignore_index=True),
        seconds,
        inner,
        *curve_frames,
        pd.concat(drawn, ignore_index=True) if drawn else None,
    )
