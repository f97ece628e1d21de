"""Model files: the weights of a fitted pipeline as JSON, never pickle.

A file holds the feature kind, the scaler, every layer's weights and biases, the output
unit, the classes and metadata (data hash, configuration, package versions), plus the
SHA-256 of that payload. Loading checks the format, the version, the schema and the
hash, so a foreign, damaged or edited file is refused with a clear error; JSON cannot
carry code. :class:`ExportedModel` evaluates the network with numpy (and is what the
1 kHz monitor will run), equal to scikit-learn's ``predict_proba`` to rounding.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline

from prcontact.errors import PrcontactError
from prcontact.io import write_text
from prcontact.learn.features import ChainFeatures, ContactTypeFeatures, TimeCourseFeatures
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

FORMAT = "prcontact.model"
VERSION = 1
KINDS = ("contact_type", "chain")
# the inputs a contact-type model may have: the paper's, or with the time course
_CONTACT_FEATURES = {
    "paper": list(ContactTypeFeatures().get_feature_names_out()),
    "time_course": list(TimeCourseFeatures().get_feature_names_out()),
}


class ModelFileError(PrcontactError, ValueError):
    """A model file is not a valid prcontact model (foreign, damaged or edited)."""


def _digest(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def export_model(pipeline: Pipeline, kind: str, metadata: dict) -> dict:
    """The JSON document of a fitted pipeline from :mod:`prcontact.learn.classifiers`.

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        Fitted ``features -> scaler -> mlp``.
    kind : str
        ``contact_type`` or ``chain``.
    metadata : dict
        JSON-serialisable facts about the model (data hash, configuration, versions).

    Returns
    -------
    dict
        The document (``payload`` and its ``sha256``).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    scaler, mlp = pipeline.named_steps["scaler"], pipeline.named_steps["mlp"]
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "features": list(pipeline.named_steps["features"].get_feature_names_out()),
        "scaler": {"mean": scaler.mean_.tolist(), "scale": scaler.scale_.tolist()},
        "layers": [
            {"weights": W.tolist(), "biases": b.tolist()}
            for W, b in zip(mlp.coefs_, mlp.intercepts_, strict=True)
        ],
        "hidden_activation": mlp.activation,
        "output_activation": mlp.out_activation_,
        "classes": [int(c) for c in mlp.classes_],
        "metadata": metadata,
    }
    return {"payload": payload, "sha256": _digest(payload)}


def save_model(path: str | Path, pipeline: Pipeline, kind: str, metadata: dict) -> Path:
    """Write a fitted pipeline's model file atomically.

    Parameters
    ----------
    path : str or Path
        Output file (``.json``).
    pipeline : sklearn.pipeline.Pipeline
        Fitted pipeline.
    kind : str
        ``contact_type`` or ``chain``.
    metadata : dict
        JSON-serialisable facts about the model.

    Returns
    -------
    Path
        The written file.
    """
    return write_text(path, json.dumps(export_model(pipeline, kind, metadata)) + "\n")


@dataclass(frozen=True)
class ExportedModel:
    """A loaded model file, evaluated with numpy.

    Attributes
    ----------
    kind : str
        ``contact_type`` or ``chain``.
    features : list of str
        Its inputs.
    classes : numpy.ndarray
        Class labels of the columns of :meth:`predict_proba`.
    metadata : dict
        As saved.
    """

    kind: str
    features: list
    mean: np.ndarray
    scale: np.ndarray
    weights: tuple
    biases: tuple
    output: str
    classes: np.ndarray
    metadata: dict

    def inputs(self, samples: pd.DataFrame, robot: RobotParameters | None = None) -> np.ndarray:
        """The feature matrix of samples.

        Parameters
        ----------
        samples : pandas.DataFrame
            Samples with ``F_ext_hat_*`` (and ``x_hat_*`` for the chain model, the rates
            of :func:`~prcontact.learn.features.add_time_course` for a time-course model).
        robot : RobotParameters, optional
            Needed for the chain model's distances.

        Returns
        -------
        numpy.ndarray
            (N, n_features).
        """
        if self.kind == "contact_type":
            time_course = self.features == _CONTACT_FEATURES["time_course"]
            return (TimeCourseFeatures() if time_course else ContactTypeFeatures()).transform(
                samples
            )
        if robot is None:
            raise ValueError("the chain model needs the robot's parameters for its features")
        features = ChainFeatures(robot)
        features.model_ = RobotModel(robot)
        return features.transform(samples)

    def predict_proba_features(self, X: np.ndarray) -> np.ndarray:
        """Class probabilities from a feature matrix.

        Parameters
        ----------
        X : numpy.ndarray
            (N, n_features).

        Returns
        -------
        numpy.ndarray
            (N, n_classes), rows summing to 1.
        """
        a = (np.asarray(X, dtype=float) - self.mean) / self.scale
        for W, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            a = np.tanh(a @ W + b)
        z = a @ self.weights[-1] + self.biases[-1]
        if self.output == "logistic":
            p = 1.0 / (1.0 + np.exp(-z[:, 0]))
            return np.column_stack([1.0 - p, p])
        z = z - z.max(axis=1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=1, keepdims=True)


def load_model(path: str | Path) -> ExportedModel:
    """Load and check a model file.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    ExportedModel
        The model.

    Raises
    ------
    ModelFileError
        If the file is not JSON, not a prcontact model of this version, does not match
        the schema, or its content does not match its SHA-256 (edited or damaged).
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise ModelFileError(
            f"{path}: no such model file; train one with prcontact train"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ModelFileError(f"{path}: not a prcontact model file (not JSON)") from None
    payload = document.get("payload") if isinstance(document, dict) else None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a prcontact model file")
    if payload.get("version") != VERSION:
        raise ModelFileError(
            f"{path}: model file version {payload.get('version')}, this prcontact reads "
            f"version {VERSION}; train the model again"
        )
    if document.get("sha256") != _digest(payload):
        raise ModelFileError(
            f"{path}: the content does not match its SHA-256: the file was "
            "edited or damaged; refusing to load it"
        )
    try:
        weights = tuple(np.array(layer["weights"], dtype=float) for layer in payload["layers"])
        biases = tuple(np.array(layer["biases"], dtype=float) for layer in payload["layers"])
        model = ExportedModel(
            kind=payload["kind"],
            features=list(payload["features"]),
            mean=np.array(payload["scaler"]["mean"], dtype=float),
            scale=np.array(payload["scaler"]["scale"], dtype=float),
            weights=weights,
            biases=biases,
            output=payload["output_activation"],
            classes=np.array(payload["classes"]),
            metadata=payload.get("metadata", {}),
        )
        hidden = payload["hidden_activation"]
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(f"{path}: does not match the model schema ({e!r})") from None
    if not _consistent(model, hidden):
        raise ModelFileError(f"{path}: does not match the model schema (shapes or units)")
    return model


def _consistent(model: ExportedModel, hidden: str) -> bool:
    """The shapes and units fit together: a network that can be evaluated as stored."""
    n_in = len(model.features)
    W, b = model.weights, model.biases
    if not W or len(W) != len(b):
        return False
    ok = model.kind in KINDS and hidden == "tanh"
    if model.kind == "contact_type":
        ok = ok and model.features in _CONTACT_FEATURES.values()
    ok = ok and model.mean.shape == (n_in,) and model.scale.shape == (n_in,)
    ok = ok and bool(np.all(model.scale > 0)) and model.classes.ndim == 1
    ok = ok and all(w.ndim == 2 for w in W) and W[0].shape[0] == n_in
    ok = ok and all(a.shape[1] == c.shape[0] for a, c in itertools.pairwise(W))
    ok = ok and all(c.shape == (w.shape[1],) for w, c in zip(W, b, strict=True))
    n_out, n_classes = W[-1].shape[1], len(model.classes)
    if model.output == "logistic":
        ok = ok and n_out == 1 and n_classes == 2
    else:
        ok = ok and model.output == "softmax" and n_out == n_classes >= 2
    finite = all(np.isfinite(a).all() for a in (*W, *b, model.mean, model.scale))
    return ok and finite
