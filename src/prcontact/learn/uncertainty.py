"""How sure a contact-type network is, beyond its own probability: a deep ensemble of it,
how unfamiliar a sample is to the training data, and its probability after temperature
scaling."""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.frozen import FrozenEstimator
from sklearn.mixture import GaussianMixture
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from prcontact.learn.config import TrainingConfig
from prcontact.learn.features import InputFeatures
from prcontact.learn.search import Fit
from prcontact.learn.training import clamping_labels
from prcontact.monitor.networks import F_EXT_HAT


def ensemble_fits(model: Pipeline, train: pd.DataFrame, config: TrainingConfig) -> list[Fit]:
    """The fits of a deep ensemble of the chosen architecture, for
    :func:`~prcontact.learn.training.fit_all`.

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
    list of Fit
        One per member, on the rows of ``train`` its bootstrap sample drew.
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
            y = clamping_labels(train.iloc[rows])
        member = clone(model).set_params(mlp__random_state=config.random_state + 1 + m)
        fits.append(Fit(member, train, y, rows))
    return fits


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
    y = clamping_labels(calibration)
    if len(np.unique(y)) < 2:  # nothing to calibrate against: keep the raw probabilities
        return model.predict_proba(samples)[:, 1]
    calibrated = CalibratedClassifierCV(FrozenEstimator(model), method="temperature")
    return calibrated.fit(calibration, y).predict_proba(samples)[:, 1]
