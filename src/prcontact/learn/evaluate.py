"""Training with grouped grid search, and held-out evaluation, one unit out at a time.

A held-out unit is a configuration or, with ``cv_blocks``, a spatial block of
configurations (:func:`spatial_blocks`). Hyper-parameters are chosen on the training
units only (grid search with one fold per training configuration, scored by balanced
accuracy); the held-out unit is predicted by the refitted best model. Samples of one
event are never split: folds are whole configurations.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import joblib
import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.frozen import FrozenEstimator
from sklearn.mixture import GaussianMixture
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from prcontact.data.schema import DatasetError
from prcontact.errors import ConfigError
from prcontact.learn import search
from prcontact.learn.classifiers import (
    chain_classifier,
    contact_type_classifier,
    paper_grid,
    small_grid,
)
from prcontact.learn.features import (
    InputFeatures,
    add_time_course,
    check_time_course_history,
)
from prcontact.learn.search import SearchPlan, SearchResult
from prcontact.monitor.networks import F_EXT_HAT, P_CHAIN, TICK_STATE
from prcontact.robot.parameters import RobotParameters

GRIDS = {"small": small_grid, "paper": paper_grid}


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
        searches): ``K`` spatial blocks of configurations (:func:`spatial_blocks`) once
        there are more configurations than ``K``, so that a campaign over the workspace
        is not cross-validated in one fold per pose and its test poses lie away from the
        training ones; else, and for 0, one configuration each (the paper's).
    learning_curve : tuple of int
        Numbers of training configurations of the learning curve
        (:func:`learning_curve_tasks`), each below the number the held-out unit
        leaves for training; the curve's last point is the evaluation itself (all of
        them). Empty for none.
    feature_ablation : bool
        Also score which input features carry across poses
        (:func:`prcontact.learn.ablation.feature_ablation`).
    inner_predictions : bool
        Also predict each training unit of every held-out unit out of fold, with the
        chosen hyper-parameters and the deep ensembles (``inner_predictions``): what
        ``prcontact compare`` tunes and certifies the policy families on without the
        held-out data. The monitor's own settings are tuned without them.
    draws : int
        Training draws of the monitor's networks (:func:`draw`): the first is the trained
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


def classified_samples(samples: pd.DataFrame) -> pd.DataFrame:
    """The samples that enter classification: those the robot detects as contact
    (``|F_ext_hat,i| > eps_i``), as the 1 kHz monitor classifies them.

    The robot's own detection decides, not the truth: a detected tick where the body part
    has let go already (no contact point) is classified by the monitor, so it is scored
    too, with its own outcome (its labels judge a reaction from that state).

    Parameters
    ----------
    samples : pandas.DataFrame
        The dataset's samples table.

    Returns
    -------
    pandas.DataFrame
        Those rows (index kept).
    """
    return samples[samples["contact_detected"]]


@contextlib.contextmanager
def _backend(scheduler: str | None):
    if scheduler is None:
        yield
        return
    from distributed import Client

    with Client(scheduler), joblib.parallel_backend("dask"):
        yield


def search_plan(
    pipeline: Pipeline,
    X: pd.DataFrame,
    y: np.ndarray,
    groups: np.ndarray,
    config: TrainingConfig,
) -> SearchPlan:
    """The configured grid over ``pipeline``, one fold per group (configuration), or per
    spatial block of them (``config.cv_blocks``) once there are more configurations.

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        Unfitted pipeline from :mod:`prcontact.learn.classifiers`.
    X : pandas.DataFrame
        Training samples.
    y : numpy.ndarray
        Labels.
    groups : numpy.ndarray
        Configuration of each sample.
    config : TrainingConfig
        Grid, ``cv_blocks``.

    Returns
    -------
    SearchPlan
        To run with :func:`run_searches`.
    """
    if 0 < config.cv_blocks < len(np.unique(groups)):
        groups = spatial_blocks(X, groups, config.cv_blocks, config.random_state)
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
    with _backend(config.scheduler):
        return search.run_searches(plans, config.n_jobs)


# a platform rotation counts with the coupling radius (m/rad), as the retraction's path
_ROTATION_RADIUS = 0.107


def spatial_blocks(
    samples: pd.DataFrame, configuration: np.ndarray, k: int, random_state: int = 0
) -> np.ndarray:
    """Group configurations into ``k`` blocks of nearby poses.

    Each configuration's pose is the median of the robot's own pose estimate over its
    samples (``x_hat_*``, the rotation scaled by the coupling radius, 0.107 m); k-means
    (scikit-learn) groups the poses, so a block's configurations lie near each other and
    away from the other blocks'.

    Parameters
    ----------
    samples : pandas.DataFrame
        Samples with ``x_hat_x``, ``x_hat_y``, ``x_hat_phi``.
    configuration : numpy.ndarray
        The configuration of each sample.
    k : int
        Blocks (at most the number of configurations).
    random_state : int
        Seed of k-means.

    Returns
    -------
    numpy.ndarray
        The block (``block_0`` ...) of each sample.
    """
    from sklearn.cluster import KMeans

    frame = pd.DataFrame(
        {
            "configuration": np.asarray(configuration),
            "x": samples["x_hat_x"].to_numpy(),
            "y": samples["x_hat_y"].to_numpy(),
            "phi": _ROTATION_RADIUS * samples["x_hat_phi"].to_numpy(),
        }
    )
    poses = frame.groupby("configuration", sort=True)[["x", "y", "phi"]].median()
    labels = KMeans(n_clusters=k, n_init=10, random_state=random_state).fit_predict(poses)
    block = dict(zip(poses.index, (f"block_{b}" for b in labels), strict=True))
    return frame["configuration"].map(block).to_numpy()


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
        (:func:`learning_curve_tasks`), with ``training_configurations`` and
        ``every_configuration`` (the evaluation's own predictions, trained on all the
        training configurations of their held-out unit).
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


# the networks every evaluation searches, by name: their prediction-column suffix
SEARCHED = {"contact_type": "", "contact_type_time_course": "_time_course", "chain": None}


def network_searches(
    train: pd.DataFrame, robot: RobotParameters, config: TrainingConfig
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
        network, X, y = network_fit(name, network, train)
        configurations = X["configuration"].astype(str).to_numpy()
        plans[name] = search_plan(network, X, y, configurations, config)
    return plans


def _is_clamping(samples: pd.DataFrame) -> np.ndarray:
    return (samples["contact_type"] == "clamping").to_numpy().astype(int)


def network_fit(network: str, model: Pipeline, train: pd.DataFrame) -> tuple:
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
    tuple
        ``(estimator, X, y)`` for :func:`fit_all`.
    """
    if SEARCHED[network] is None:
        clamped = train[train["contact_type"] == "clamping"]
        return clone(model), clamped, clamped["chain"].to_numpy().astype(int)
    return clone(model), train, _is_clamping(train)


def chain_probabilities(model: Pipeline, samples: pd.DataFrame) -> np.ndarray:
    """Probabilities of chains 0, 1, 2 (zero for a chain absent from the training data).

    Parameters
    ----------
    model : sklearn.pipeline.Pipeline
        A fitted chain classifier.
    samples : pandas.DataFrame
        Samples.

    Returns
    -------
    numpy.ndarray
        (N, 3).
    """
    return _by_chain(model, model.predict_proba(samples))


def _by_chain(model: Pipeline, proba: np.ndarray) -> np.ndarray:
    p = np.zeros((len(proba), 3))
    p[:, model.classes_.astype(int)] = proba
    return p


def ensemble_fits(model: Pipeline, train: pd.DataFrame, config: TrainingConfig) -> list[tuple]:
    """The fits of a deep ensemble of the chosen architecture, for :func:`fit_all`.

    Member ``m`` has its own initial weights (seed ``random_state + 1 + m``) and is fitted
    on a bootstrap sample of the training events (whole events, never single samples).

    Parameters
    ----------
    model : sklearn.pipeline.Pipeline
        The chosen contact-type classifier.
    train : pandas.DataFrame
        Training samples.
    config : TrainingConfig
        ``ensemble_members`` and ``random_state``.

    Returns
    -------
    list of tuple
        ``(member, training samples, labels, the rows drawn)``, member ``m`` seeded
        ``random_state + 1 + m``.
    """
    rng = np.random.default_rng(config.random_state)
    events = train["event_id"].to_numpy()
    unique = np.unique(events)
    fits = []
    for m in range(config.ensemble_members):
        y = np.zeros(1)
        while len(np.unique(y)) < 2:  # a bootstrap sample needs both classes
            drawn = rng.choice(unique, size=len(unique), replace=True)
            counts = pd.Series(drawn).value_counts()
            rows = np.concatenate(
                [np.flatnonzero(events == e).repeat(c) for e, c in counts.items()]
            )
            y = _is_clamping(train.iloc[rows])
        member = clone(model).set_params(mlp__random_state=config.random_state + 1 + m)
        fits.append((member, train, y, rows))
    return fits


def fit_all(fits: list[tuple], config: TrainingConfig) -> list[Pipeline]:
    """Fit unfitted estimators on their data in one pool (``n_jobs``, or the Dask
    ``scheduler``), so that a list of small fits keeps every core busy; each distinct fit
    once (:func:`prcontact.learn.search.fit_unique`).

    Parameters
    ----------
    fits : list of tuple
        ``(estimator, X, y)``, or ``(estimator, X, y, rows)`` to fit on ``X.iloc[rows]``.
    config : TrainingConfig
        ``n_jobs``, ``scheduler``.

    Returns
    -------
    list of sklearn.pipeline.Pipeline
        The fitted estimators, in the order of ``fits``.
    """
    with _backend(config.scheduler):
        return search.fit_unique(fits, config.n_jobs)


def unfamiliarity(train: pd.DataFrame, samples: pd.DataFrame, random_state: int = 0) -> np.ndarray:
    """How unlike the training data each sample's ``F_ext_hat`` is, in [0, 1].

    A Gaussian mixture (8 full-covariance components) on the standardised features of
    the training samples gives a density; a sample's unfamiliarity is the share of
    training samples with a higher density (1: less typical than any of them).

    Parameters
    ----------
    train : pandas.DataFrame
        Training samples.
    samples : pandas.DataFrame
        Samples to score.
    random_state : int
        Seed of the mixture's initialisation.

    Returns
    -------
    numpy.ndarray
        (N,).
    """
    features = InputFeatures(F_EXT_HAT).fit(train)
    scaler = StandardScaler().fit(features.transform(train))
    X_train = scaler.transform(features.transform(train))
    mixture = GaussianMixture(8, covariance_type="full", random_state=random_state)
    mixture.fit(X_train)
    reference = np.sort(mixture.score_samples(X_train))
    scores = mixture.score_samples(scaler.transform(features.transform(samples)))
    return 1.0 - np.searchsorted(reference, scores, side="right") / len(reference)


def temperature_scaled(
    model: Pipeline, calibration: pd.DataFrame, samples: pd.DataFrame
) -> np.ndarray:
    """``p(clamping)`` of a fitted contact-type model after temperature scaling.

    scikit-learn's ``CalibratedClassifierCV(method="temperature")`` on the frozen model,
    fitted on ``calibration``.

    Parameters
    ----------
    model : sklearn.pipeline.Pipeline
        A fitted contact-type classifier.
    calibration : pandas.DataFrame
        Samples to fit the temperature on (not the model's training samples).
    samples : pandas.DataFrame
        Samples to predict.

    Returns
    -------
    numpy.ndarray
        Calibrated probabilities of clamping, (N,).
    """
    y = (calibration["contact_type"] == "clamping").to_numpy().astype(int)
    if len(np.unique(y)) < 2:  # nothing to calibrate against: keep the raw probabilities
        return model.predict_proba(samples)[:, 1]
    calibrated = CalibratedClassifierCV(FrozenEstimator(model), method="temperature")
    return calibrated.fit(calibration, y).predict_proba(samples)[:, 1]


def held_out_units(samples: pd.DataFrame, config: TrainingConfig) -> tuple[pd.DataFrame, list]:
    """The classified samples with their time course, and the units held out in turn.

    With ``config.cv_blocks`` below the number of configurations, the units are spatial
    blocks of configurations (:func:`spatial_blocks`): then ``configuration`` names a
    sample's block and ``pose_configuration`` its configuration.

    Parameters
    ----------
    samples : pandas.DataFrame
        Whole event logs.
    config : TrainingConfig
        ``cv_blocks``.

    Returns
    -------
    pandas.DataFrame, list of str
        The samples, and the units' names.

    Raises
    ------
    DatasetError
        With fewer than two units.
    """
    data = classified_samples(add_time_course(samples))
    check_time_course_history(samples, data.index)
    if 0 < config.cv_blocks < data["configuration"].nunique():
        # held-out blocks of nearby configurations: the block is the unit held out,
        # tuned on and reported ("configuration"); each sample keeps its own
        blocks = spatial_blocks(data, data["configuration"].to_numpy(), config.cv_blocks)
        data = data.assign(pose_configuration=data["configuration"], configuration=blocks)
    configurations = sorted(data["configuration"].astype(str).unique())
    if len(configurations) < 2:
        raise DatasetError(
            "the held-out evaluation needs at least two configurations in the data, got "
            f"{configurations}; run a campaign with more configurations (not --quick)"
        )
    return data, configurations


def training_samples(data: pd.DataFrame, held_out: str, decimate: int) -> pd.DataFrame:
    """The training samples when unit ``held_out`` is held out: every ``decimate``-th
    classified sample of the data, outside that unit.

    The samples are thinned before a unit is left out, so a sample is trained on in every
    split that trains on its unit, and two splits that train on the same units (an inner
    fold of one held-out unit and of another) train on the same samples: their fits are
    one (:func:`prcontact.learn.search.fit_unique`).

    Parameters
    ----------
    data : pandas.DataFrame
        The classified samples (:func:`held_out_units`).
    held_out : str
        The unit left out (``data["configuration"]``).
    decimate : int
        Keep every ``decimate``-th sample.

    Returns
    -------
    pandas.DataFrame
        Those rows (index kept).
    """
    decimated = data.iloc[::decimate]
    return decimated[(decimated["configuration"] != held_out).to_numpy()]


def leave_one_unit_out(
    samples: pd.DataFrame,
    robot: RobotParameters,
    config: TrainingConfig,
    on_step: Callable[[str, int], None] | None = None,
) -> Evaluation:
    """Train on all units but one and predict it, for each in turn: the units are the
    configurations or, with ``config.cv_blocks``, spatial blocks of configurations
    (:func:`spatial_blocks`); then ``configuration`` names the held-out block and
    ``pose_configuration`` each sample's configuration.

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
    data, configurations = held_out_units(samples, config)
    trains = {unit: training_samples(data, unit, config.decimate) for unit in configurations}
    # every grid search of every held-out unit in one pool, then every network the
    # predictions need in another: no core waits at the end of one unit's search
    t0 = time.perf_counter()
    plans = {unit: network_searches(trains[unit], robot, config) for unit in configurations}
    results = iter(run_searches([p for unit in plans.values() for p in unit.values()], config))
    searched = {unit: {name: next(results) for name in plans[unit]} for unit in configurations}
    seconds = {"grid searches": time.perf_counter() - t0}
    if on_step is not None:
        on_step("grid searches", 2)
    t0 = time.perf_counter()
    batch, curve_tasks, inner_units, draw_fits = _PredictionFits(config), {}, {}, {}
    for unit in configurations:
        train, found = trains[unit], searched[unit]
        chosen = {name: result.best_estimator() for name, result in found.items()}
        # the held-out unit's networks refitted on every training sample; per fold inside
        # the training units (out-of-fold predictions with the chosen hyper-parameters, for
        # tuning decision policies without the held-out data) the search's own networks
        # of that fold; with the deep ensembles of each
        batch.add((unit, "held_out"), chosen, train)
        inner_units[unit] = []
        training_units = sorted(train["configuration"].astype(str).unique())
        for inner in training_units if config.inner_predictions else ():
            fit_on = train[(train["configuration"] != inner).to_numpy()]
            if fit_on.empty or fit_on["contact_type"].nunique() < 2:
                continue
            inner_units[unit].append(inner)
            folds = {
                name: result.fold_model(inner)
                for name, result in found.items()
                if inner in result.plan.fold_names
            }
            batch.add((unit, inner), {**chosen, **folds}, fit_on, fitted=set(folds))
        if config.learning_curve:
            curve_tasks[unit] = learning_curve_tasks(
                data, unit, train, chosen["contact_type_time_course"], chosen["chain"], batch
            )
        draw_fits[unit] = add_draw_fits(data, unit, chosen, config, batch)
    batch.fit()
    seconds["networks"] = time.perf_counter() - t0
    if on_step is not None:
        on_step("networks", 2)
    predictions, searches, inner_predictions, curve = [], [], [], []
    for unit in configurations:
        is_test = (data["configuration"] == unit).to_numpy()
        test = data[is_test]
        table = batch.table((unit, "held_out"), test, unit)
        # temperature scaling on the training configurations' samples the fit left out
        # (every decimate-th sample trained; the others calibrate)
        calibration = data[~is_test].drop(index=trains[unit].index)
        table["p_clamping_temperature"] = temperature_scaled(
            batch.network((unit, "held_out"), "contact_type"), calibration, test
        )
        table["unfamiliarity"] = unfamiliarity(trains[unit], test, config.random_state)
        predictions.append(table)
        for inner in inner_units[unit]:
            held_in = data[(data["configuration"] == inner).to_numpy()]
            table = batch.table((unit, inner), held_in, inner)
            inner_predictions.append(table.assign(outer=unit))
        searches += [r.table(unit, name) for name, r in searched[unit].items()]
        curve += [
            (kind, n, table if kind == "held_out" else table.assign(outer=unit))
            for kind, n, table in curve_tables(curve_tasks.get(unit, []), batch)
        ]
    inner = pd.concat(inner_predictions, ignore_index=True) if inner_predictions else None
    predictions = pd.concat(predictions, ignore_index=True)
    curve_frames = _with_the_full_curve_point(curve, predictions, inner, data)
    drawn = [
        table
        for unit in configurations
        for table in draw_tables(
            data[(data["configuration"] == unit).to_numpy()], unit, draw_fits[unit], batch
        )
    ]
    return Evaluation(
        predictions,
        pd.concat(searches, ignore_index=True),
        seconds,
        inner,
        *curve_frames,
        pd.concat(drawn, ignore_index=True) if drawn else None,
    )


# the probability column of the monitor's contact-type networks (the time-course ensemble)
# in the predictions of the further training draws
DRAW_PROBABILITY = "p_clamping_time_course_ensemble"


def add_draw_fits(
    data: pd.DataFrame,
    unit: str,
    chosen: dict[str, Pipeline],
    config: TrainingConfig,
    batch: _PredictionFits,
) -> dict[int, list[int]]:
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
        The networks chosen for the unit (:data:`SEARCHED`).
    config : TrainingConfig
        ``draws`` and the draw-0 seeds.
    batch : _PredictionFits
        Where the fits go.

    Returns
    -------
    dict of int to list of int
        Per draw ``k >= 1``, the indices of its fits in ``batch``: the chain network,
        then the ensemble's members.
    """
    out = {}
    for k in range(1, config.draws):
        drawn, phase = config.draw(k)
        train = training_samples(data.iloc[phase:], unit, config.decimate)
        chain = clone(chosen["chain"]).set_params(mlp__random_state=drawn.random_state)
        fits = [network_fit("chain", chain, train)]
        fits += ensemble_fits(chosen["contact_type_time_course"], train, drawn)
        out[k] = list(range(len(batch.fits), len(batch.fits) + len(fits)))
        batch.fits.extend(fits)
    return out


def draw_tables(
    test: pd.DataFrame, unit: str, fits: dict[int, list[int]], batch: _PredictionFits
) -> list[pd.DataFrame]:
    """The held-out predictions of one unit by each further draw's networks
    (:func:`add_draw_fits`, fitted).

    Parameters
    ----------
    test : pandas.DataFrame
        The unit's samples.
    unit : str
        The unit.
    fits : dict of int to list of int
        From :func:`add_draw_fits`.
    batch : _PredictionFits
        Fitted.

    Returns
    -------
    list of pandas.DataFrame
        Per draw: :func:`prediction_frame` with :data:`DRAW_PROBABILITY` and ``draw``.
    """
    inputs = _SharedInputs(test)
    tables = []
    for k, (chain, *members) in fits.items():
        chain = batch.fitted[chain]
        table = prediction_frame(test, unit, _by_chain(chain, inputs.predict_proba(chain)))
        p = [inputs.predict_proba(batch.fitted[m])[:, 1] for m in members]
        table[DRAW_PROBABILITY] = np.mean(p, axis=0)
        tables.append(table.assign(draw=k))
    return tables


# the network of the learning curve: its column in the predictions
CURVE_PROBABILITY = "p_clamping_time_course"


def _pose_configuration(samples: pd.DataFrame) -> pd.Series:
    column = "pose_configuration" if "pose_configuration" in samples else "configuration"
    return samples[column].astype(str)


def learning_curve_tasks(
    data: pd.DataFrame,
    held_out: str,
    train: pd.DataFrame,
    contact: Pipeline,
    chain: Pipeline,
    batch: _PredictionFits,
) -> list[tuple]:
    """The networks that predict a held-out unit trained on fewer configurations, added
    to ``batch`` (their tables: :func:`curve_tables`, once it is fitted).

    For each ``n`` of ``config.learning_curve`` from 2 (one to tune on, one to fit) to
    below the number of training configurations, the time-course network (``contact``,
    with the hyper-parameters the evaluation chose for this held-out unit) and the chain
    network are fitted on ``n`` of them: the first ``n`` of one seeded permutation, so
    the sets are nested. They predict the held-out unit; and, to tune decision policies
    on those ``n`` alone, networks fitted on all but one of ``min(3, n)`` spatial blocks
    of the ``n`` (:func:`spatial_blocks`) predict that block's samples. A training set
    without both contact types, or without a clamping, is skipped.

    Parameters
    ----------
    data : pandas.DataFrame
        Every classified sample (with the time-course features).
    held_out : str
        The held-out configuration or block (``data["configuration"]``).
    train : pandas.DataFrame
        The decimated training samples of the evaluation.
    contact, chain : sklearn.pipeline.Pipeline
        The chosen contact-type (time-course) and chain networks (refitted here).
    batch : _PredictionFits
        Where the fits go (its ``config``: sizes, seed).

    Returns
    -------
    list of tuple
        ``(kind, n, samples, unit, contact fit, chain fit)``: ``kind`` ``held_out`` or
        ``inner``, the samples to predict and their unit's name, the fits' indices in
        ``batch``.
    """
    config = batch.config
    poses = _pose_configuration(train)
    order = np.random.default_rng(config.random_state).permutation(sorted(poses.unique()))
    test = data[(data["configuration"] == held_out).to_numpy()]
    all_poses = _pose_configuration(data)
    tasks = []  # (kind, n, fit on, predict, their unit's name)
    for n in sorted(k for k in config.learning_curve if 1 < k < len(order)):
        subset = order[:n]
        fit_on = train[poses.isin(subset).to_numpy()]
        tasks.append(("held_out", n, fit_on, test, held_out))
        in_subset = data[all_poses.isin(subset).to_numpy()]
        groups = spatial_blocks(
            in_subset, _pose_configuration(in_subset).to_numpy(), min(3, n), config.random_state
        )
        group_of = dict(zip(_pose_configuration(in_subset), groups, strict=True))
        fit_groups = _pose_configuration(fit_on).map(group_of).to_numpy()
        for group in sorted(set(groups)):
            held_in = in_subset[groups == group]
            tasks.append(("inner", n, fit_on[fit_groups != group], held_in, group))
    planned = []
    for kind, n, fit_on, samples, name in tasks:
        if fit_on["contact_type"].nunique() < 2:  # also: no clamping for the chain
            continue
        fits = (
            batch.add_fit(*network_fit("contact_type_time_course", contact, fit_on)),
            batch.add_fit(*network_fit("chain", chain, fit_on)),
        )
        planned.append((kind, n, samples, name, *fits))
    return planned


def curve_tables(tasks: list[tuple], batch: _PredictionFits) -> list[tuple]:
    """The learning curve's prediction tables of :func:`learning_curve_tasks`.

    Parameters
    ----------
    tasks : list of tuple
        From :func:`learning_curve_tasks`.
    batch : _PredictionFits
        Fitted.

    Returns
    -------
    list of (str, int, pandas.DataFrame)
        ``(kind, n, predictions)``, tables with :data:`CURVE_PROBABILITY`.
    """
    return [
        (kind, n, _curve_table(samples, name, batch.fitted[contact], batch.fitted[chain]))
        for kind, n, samples, name, contact, chain in tasks
    ]


def _curve_table(samples, configuration, contact, chain) -> pd.DataFrame:
    table = prediction_frame(samples, configuration, chain_probabilities(chain, samples))
    table["pose_configuration"] = _pose_configuration(samples).to_numpy()  # tuning units
    table[CURVE_PROBABILITY] = contact.predict_proba(samples)[:, 1]
    return table


def _with_the_full_curve_point(curve, predictions, inner, data):
    """The learning curve's tables, its last point (``every_configuration``: all the
    training configurations of each held-out unit) being the evaluation's own predictions
    of the same network."""
    if not curve:
        return None, None
    poses = _pose_configuration(data)
    units = data["configuration"].astype(str)
    n_all = poses.nunique()
    training = {u: n_all - poses[units == u].nunique() for u in units.unique()}
    columns = [*prediction_frame(data.iloc[:0], "", np.zeros((0, 3))).columns, CURVE_PROBABILITY]
    if "pose_configuration" in predictions:
        columns.append("pose_configuration")
    frames = {"held_out": [], "inner": []}
    for kind, n, table in curve:
        frames[kind].append(table.assign(training_configurations=n, every_configuration=False))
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
    return tuple(pd.concat(frames[k], ignore_index=True) for k in ("held_out", "inner"))


def prediction_frame(
    samples: pd.DataFrame, configuration: str | np.ndarray, p_chain: np.ndarray
) -> pd.DataFrame:
    """The columns every table of predictions starts with: each sample's identity, truth,
    chain probabilities and the tick's state that a policy may use (the contact-type
    probabilities are added to it).

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples.
    configuration : str or numpy.ndarray
        The held-out configuration (or block), or each sample's.
    p_chain : numpy.ndarray
        Probabilities of chains 0, 1, 2, (N, 3).

    Returns
    -------
    pandas.DataFrame
        ``sample``, ``event_id``, ``configuration``, ``t_since_detection``,
        ``contact_type``, ``chain``, ``p_chain_0`` .. ``p_chain_2``, ``F_ext_hat_*`` and
        ``x_hat_*`` (:data:`~prcontact.monitor.networks.TICK_STATE`).
    """
    return pd.DataFrame(
        {
            "sample": samples.index.to_numpy(),
            "event_id": samples["event_id"].to_numpy(),
            "configuration": configuration,
            "t_since_detection": samples["t_since_detection"].to_numpy(),
            "contact_type": samples["contact_type"].astype(str).to_numpy(),
            "chain": samples["chain"].to_numpy(),
            **{name: p_chain[:, j] for j, name in enumerate(P_CHAIN)},
            **{c: samples[c].to_numpy(dtype=float) for c in TICK_STATE[1:]},
        }
    )


class _SharedInputs:
    """One table's input features, computed once per feature set: a network and its
    ensemble's members read the same features (the pose features cost several times the
    networks' forward pass)."""

    def __init__(self, samples: pd.DataFrame) -> None:
        self.samples = samples
        self.features: dict[str, np.ndarray] = {}

    def predict_proba(self, model: Pipeline) -> np.ndarray:
        """``model.predict_proba(samples)``, its first step's output shared."""
        step = model.steps[0][1]
        key = joblib.hash((type(step), step.get_params()))  # the features it computes
        if key not in self.features:
            self.features[key] = step.transform(self.samples)
        return model[1:].predict_proba(self.features[key])


class _PredictionFits:
    """The networks behind prediction tables, fitted together in one pool
    (:func:`fit_all`): per table the networks of :data:`SEARCHED` (fitted on the table's
    training samples, or given fitted) and a deep ensemble of each contact-type network
    (:func:`ensemble_fits`); and any other fit (:meth:`add_fit`)."""

    def __init__(self, config: TrainingConfig) -> None:
        self.config = config
        self.fits: list[tuple] = []
        self.slots: dict = {}

    def add_fit(self, estimator: Pipeline, X: pd.DataFrame, y: np.ndarray) -> int:
        """A clone of ``estimator`` to fit on ``X``, ``y``; its index in ``fitted``."""
        self.fits.append((clone(estimator), X, y))
        return len(self.fits) - 1

    def add(
        self,
        name,
        networks: dict[str, Pipeline],
        train: pd.DataFrame,
        fitted: frozenset[str] | set[str] = frozenset(),
    ) -> None:
        """The networks of table ``name`` (keyed as :data:`SEARCHED`), fitted on
        ``train`` (the chain network on its clampings) except those named in ``fitted``,
        used as given; the ensembles always on ``train``."""
        slot = {"networks": {}, "ensembles": {}}
        for network, model in networks.items():
            if network in fitted:
                slot["networks"][network] = model
            else:
                slot["networks"][network] = self.add_fit(*network_fit(network, model, train))
            if SEARCHED[network] is not None and self.config.ensemble_members:
                members = ensemble_fits(model, train, self.config)
                slot["ensembles"][network] = [len(self.fits) + i for i in range(len(members))]
                self.fits.extend(members)
        self.slots[name] = slot

    def fit(self) -> None:
        """Fit every network added."""
        self.fitted = fit_all(self.fits, self.config)

    def network(self, name, network: str) -> Pipeline:
        """Table ``name``'s fitted ``network`` (a name of :data:`SEARCHED`)."""
        model = self.slots[name]["networks"][network]
        return self.fitted[model] if isinstance(model, int) else model

    def table(self, name, samples: pd.DataFrame, configuration: str) -> pd.DataFrame:
        """The predictions of ``samples`` by table ``name``'s networks."""
        slot = self.slots[name]
        inputs = _SharedInputs(samples)
        chain = self.network(name, "chain")
        p_chain = _by_chain(chain, inputs.predict_proba(chain))
        table = prediction_frame(samples, configuration, p_chain)
        if "pose_configuration" in samples:  # held out by blocks: each sample's own
            table["pose_configuration"] = samples["pose_configuration"].astype(str).to_numpy()
        for network, suffix in SEARCHED.items():
            if suffix is None:
                continue
            table[f"p_clamping{suffix}"] = inputs.predict_proba(self.network(name, network))[:, 1]
            if network in slot["ensembles"]:
                members = np.column_stack(
                    [
                        inputs.predict_proba(self.fitted[i])[:, 1]
                        for i in slot["ensembles"][network]
                    ]
                )
                table[f"p_clamping{suffix}_ensemble"] = members.mean(axis=1)
                table[f"ensemble{suffix}_std"] = members.std(axis=1)
        return table
