"""The outcome model of :class:`~prcontact.monitor.policy.OutcomePolicy`: what each reaction
started at a classified tick would do to the person, learned from counterfactual branches.

Each classified sample of the training contacts has, per reaction, the release time of
the branch of that reaction (:func:`prcontact.safety.outcome.release_table`) and, per class
reaction, whether a danger table marks it (:mod:`prcontact.safety.labels`; compare gives
the table that marks a reaction dangerous by any admitting definition). The model learns, from the
sample's true class (a collision, a clamping of chain k) and its tick state (the time
since detection, ``F_ext_hat`` and the pose: :data:`~prcontact.monitor.networks.
OUTCOME_INPUTS`), the probability of each of
:data:`~prcontact.monitor.policy.OUTCOME_TARGETS`: one multi-label network (a logistic
output per target), written as a model file of kind ``outcome`` that the monitor reads
without scikit-learn. The policy does not know the class: it weighs each class's
prediction by the classifiers' probabilities
(:func:`~prcontact.monitor.policy.expected_outcomes`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from prcontact.control.reactions import CLASS_REACTIONS
from prcontact.data.outcome import RELEASE_WITHIN
from prcontact.learn.model_file import save_model
from prcontact.monitor.networks import OUTCOME_INPUTS
from prcontact.monitor.policy import (
    LATE,
    OUTCOME_REACTIONS,
    OUTCOME_TARGETS,
    P_CHAIN,
    class_inputs,
    class_probabilities,
    expected_outcomes,
    running_evidence,
    tick_states,
)

# the network: one tanh layer of 16 for eleven inputs; its inputs (the class, the time,
# F_ext_hat and the pose) and its L2 penalty were chosen on the held-out blocks against
# fewer inputs and a stronger penalty (the issue notes have the figures)
HIDDEN = (16,)
ALPHA = 1e-3
MAX_ITER = 200  # epochs of adam
# the samples it learns from: the ones the monitor can still decide at, within the
# longest deadline scored offline (prcontact.safety.per_contact.DEADLINE), one every
# THIN (neighbouring ticks read the same branch and say nearly the same; a fifth of the
# samples fit five times faster)
WINDOW = 0.1
THIN = 0.005


def outcome_targets(
    predictions: pd.DataFrame, danger: pd.DataFrame, releases: pd.DataFrame
) -> np.ndarray:
    """What each reaction started at each sample did, as the model's targets.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Classified samples (``sample``).
    danger : pandas.DataFrame
        A danger table, indexed by sample.
    releases : pandas.DataFrame
        :func:`prcontact.safety.outcome.release_table`, indexed by sample.

    Returns
    -------
    numpy.ndarray
        ``(N, len(OUTCOME_TARGETS))`` of 0 and 1 in the order of ``predictions``, NaN for a
        sample of an event without branches (``instant`` NaN). A branch that did not
        release the contact is late by every deadline.
    """
    ids = predictions["sample"].to_numpy()
    release = releases.loc[ids, list(OUTCOME_REACTIONS)].to_numpy(dtype=float)
    late = [
        ~(release <= deadline)  # NaN: never released within the branch
        for deadline in RELEASE_WITHIN
    ]
    dangerous = danger.loc[ids, list(CLASS_REACTIONS)].to_numpy(dtype=bool)
    targets = np.hstack([*late, dangerous]).astype(float)
    targets[np.isnan(releases.loc[ids, "instant"].to_numpy(dtype=float))] = np.nan
    return targets


def training_rows(
    predictions: pd.DataFrame, targets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The inputs, targets and weights the model learns from.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Classified samples with their true ``contact_type`` and ``chain`` and the tick
        state (:data:`~prcontact.monitor.networks.TICK_STATE`).
    targets : numpy.ndarray
        From :func:`outcome_targets`.

    Returns
    -------
    tuple of numpy.ndarray
        ``X`` (:data:`~prcontact.monitor.networks.OUTCOME_INPUTS`: the true class and the
        state), ``Y`` and the sample weights of the samples within :data:`WINDOW` of the
        detection, one every :data:`THIN`: each contact weighs as much as any other,
        however many samples it has.
    """
    clamping = (predictions["contact_type"].astype(str) == "clamping").to_numpy()
    true_class = np.where(clamping, 1 + predictions["chain"].to_numpy(), 0)
    X = class_inputs(true_class, tick_states(predictions))
    event = predictions["event_id"].to_numpy()
    t = predictions["t_since_detection"].to_numpy(dtype=float)
    keep = (t <= WINDOW + 1e-9) & (np.abs(t / THIN - np.round(t / THIN)) < 1e-6)
    keep &= np.isfinite(targets).all(axis=1) & np.isfinite(X).all(axis=1)
    _, inverse, counts = np.unique(event[keep], return_inverse=True, return_counts=True)
    weight = 1.0 / counts[inverse]
    return X[keep], targets[keep].astype(int), weight * len(weight) / weight.sum()


def evidence_of(predictions: pd.DataFrame, probability: str) -> np.ndarray:
    """The evidence since detection of every sample (what the monitor's policy weighs the
    classes by).

    Parameters
    ----------
    predictions : pandas.DataFrame
        Samples with ``event_id``, ``t_since_detection`` and the probability column.
    probability : str
        The column holding ``p(clamping)``.

    Returns
    -------
    numpy.ndarray
        :func:`~prcontact.monitor.policy.running_evidence` of the column.
    """
    return running_evidence(
        predictions[probability].to_numpy(dtype=float),
        predictions["event_id"].to_numpy(),
        predictions["t_since_detection"].to_numpy(dtype=float),
    )


def fit_outcome_model(
    X: np.ndarray, Y: np.ndarray, weight: np.ndarray, random_state: int
) -> Pipeline:
    """The multi-label network of the outcome model.

    Parameters
    ----------
    X, Y, weight : numpy.ndarray
        From :func:`training_rows`.
    random_state : int
        Seed of the network's initial weights.

    Returns
    -------
    sklearn.pipeline.Pipeline
        Fitted ``scaler -> mlp``; ``predict_proba`` gives one probability per target.
    """
    pipeline = Pipeline(
        [
            ("scaler", StandardScaler()),
            (
                "mlp",
                MLPClassifier(
                    hidden_layer_sizes=HIDDEN,
                    activation="tanh",
                    alpha=ALPHA,
                    # no early stopping: its validation score would be the share of
                    # samples with all targets right, which hardly moves
                    max_iter=MAX_ITER,
                    random_state=random_state,
                ),
            ),
        ]
    )
    with warnings.catch_warnings():
        # a fixed budget of epochs, not convergence, ends the fit (MAX_ITER)
        warnings.simplefilter("ignore", ConvergenceWarning)
        return pipeline.fit(X, Y, mlp__sample_weight=weight)


def held_out_outcomes(
    predictions: pd.DataFrame,
    targets: np.ndarray,
    probability: str,
    unit: str,
    random_state: int,
) -> np.ndarray:
    """The outcome probabilities of one held-out unit's samples, from a model fitted on
    the samples of every other unit, each class's weighed by the probabilities of the
    held-out predictions (what :class:`~prcontact.monitor.policy.OutcomePolicy` decides
    on).

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions (as :func:`training_rows`), ``configuration`` naming each
        sample's held-out unit (the spatial block it was held out in).
    targets : numpy.ndarray
        From :func:`outcome_targets`.
    probability : str
        The column holding ``p(clamping)``, whose evidence since detection weighs the
        classes.
    unit : str
        The unit held out.
    random_state : int
        Seed of the network.

    Returns
    -------
    numpy.ndarray
        ``(n, len(OUTCOME_TARGETS))`` for the unit's samples, in their order.
    """
    held_out = predictions["configuration"].astype(str).to_numpy() == unit
    model = fit_outcome_model(
        *training_rows(predictions[~held_out], targets[~held_out]), random_state
    )
    rows = predictions[held_out]
    p_chain = rows[list(P_CHAIN)].to_numpy(dtype=float)
    P = class_probabilities(evidence_of(rows, probability), p_chain)
    return expected_outcomes(P, model.predict_proba, tick_states(rows))


def cross_fitted_outcomes(
    predictions: pd.DataFrame, targets: np.ndarray, probability: str, random_state: int
) -> pd.DataFrame:
    """Every sample's outcome probabilities from a model that never saw its unit
    (:func:`held_out_outcomes` for each).

    Parameters
    ----------
    predictions, targets, probability, random_state
        As for :func:`held_out_outcomes`.

    Returns
    -------
    pandas.DataFrame
        Indexed like ``predictions``, columns :data:`OUTCOME_TARGETS`.
    """
    units = predictions["configuration"].astype(str)
    parts = [
        pd.DataFrame(
            held_out_outcomes(predictions, targets, probability, unit, random_state),
            index=predictions.index[units == unit],
            columns=list(OUTCOME_TARGETS),
        )
        for unit in sorted(units.unique())
    ]
    return pd.concat(parts).loc[predictions.index]


def save_outcome_model(path: str | Path, pipeline: Pipeline, metadata: dict) -> Path:
    """Write the outcome model's file (kind ``outcome``) atomically.

    Parameters
    ----------
    path : str or Path
        Output file (``.json``).
    pipeline : sklearn.pipeline.Pipeline
        From :func:`fit_outcome_model`.
    metadata : dict
        JSON-serialisable facts about the model.

    Returns
    -------
    Path
        The written file.
    """
    return save_model(
        path,
        pipeline,
        "outcome",
        {**metadata, "late_within_s": list(RELEASE_WITHIN), "late": list(LATE)},
        features=OUTCOME_INPUTS,
        classes=OUTCOME_TARGETS,
    )
