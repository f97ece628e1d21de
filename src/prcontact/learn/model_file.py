"""Model files, write side: the weights of a fitted pipeline as JSON, never pickle.

The format and its reader live on the robot side, :mod:`prcontact.monitor.networks`
(numpy only), so the 1 kHz monitor loads the files without scikit-learn; here a fitted
scikit-learn pipeline is written into it, and :func:`model_inputs` computes a loaded
network's inputs from a table of samples offline.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline

from prcontact.io import write_text
from prcontact.learn.features import InputFeatures
from prcontact.monitor.networks import (
    FORMAT,
    KINDS,
    VERSION,
    ExportedModel,
    digest,
)
from prcontact.robot.parameters import RobotParameters


def export_model(
    pipeline: Pipeline,
    kind: str,
    metadata: dict,
    features: tuple[str, ...] | None = None,
    classes: tuple[str, ...] | None = None,
) -> dict:
    """The JSON document of a fitted pipeline from :mod:`prcontact.learn.classifiers`
    (or of the outcome model, :mod:`prcontact.learn.outcome_model`).

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        Fitted ``features -> scaler -> mlp`` (or ``scaler -> mlp`` with ``features``).
    kind : str
        ``contact_type``, ``chain`` or ``outcome``.
    metadata : dict
        JSON-serialisable facts about the model (data hash, configuration, versions).
    features : tuple of str, optional
        The inputs' names, for a pipeline without a ``features`` step.
    classes : tuple of str, optional
        The names of a multi-label network's outputs (its targets).

    Returns
    -------
    dict
        The document (``payload`` and its ``sha256``).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    scaler, mlp = pipeline.named_steps["scaler"], pipeline.named_steps["mlp"]
    if features is None:
        features = pipeline.named_steps["features"].get_feature_names_out()
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "features": list(features),
        "scaler": {"mean": scaler.mean_.tolist(), "scale": scaler.scale_.tolist()},
        "layers": [
            {"weights": W.tolist(), "biases": b.tolist()}
            for W, b in zip(mlp.coefs_, mlp.intercepts_, strict=True)
        ],
        "hidden_activation": mlp.activation,
        "output_activation": mlp.out_activation_,
        "classes": list(classes) if classes is not None else [int(c) for c in mlp.classes_],
        "metadata": metadata,
    }
    return {"payload": payload, "sha256": digest(payload)}


def save_model(
    path: str | Path,
    pipeline: Pipeline,
    kind: str,
    metadata: dict,
    features: tuple[str, ...] | None = None,
    classes: tuple[str, ...] | None = None,
) -> Path:
    """Write a fitted pipeline's model file atomically.

    Parameters
    ----------
    path : str or Path
        Output file (``.json``).
    pipeline : sklearn.pipeline.Pipeline
        Fitted pipeline.
    kind : str
        ``contact_type``, ``chain`` or ``outcome``.
    metadata : dict
        JSON-serialisable facts about the model.
    features, classes : tuple of str, optional
        As for :func:`export_model`.

    Returns
    -------
    Path
        The written file.
    """
    document = export_model(pipeline, kind, metadata, features, classes)
    return write_text(path, json.dumps(document) + "\n")


def model_inputs(
    model: ExportedModel, samples: pd.DataFrame, robot: RobotParameters | None = None
) -> np.ndarray:
    """A loaded network's feature matrix of samples.

    Parameters
    ----------
    model : ExportedModel
        The network (:func:`prcontact.monitor.networks.load_model`).
    samples : pandas.DataFrame
        Samples with ``F_ext_hat_*`` (and the rates of
        :func:`~prcontact.learn.features.add_time_course`, the pose and the joint
        angles, where the network's inputs need them).
    robot : RobotParameters, optional
        Needed for the pose features.

    Returns
    -------
    numpy.ndarray
        (N, n_features).
    """
    return InputFeatures(tuple(model.features), robot).fit(samples.iloc[:1]).transform(samples)
