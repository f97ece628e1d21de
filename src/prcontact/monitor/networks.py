"""The networks' model files, read side: format, inputs, and numpy evaluation.

A model file (written by :func:`prcontact.learn.model_file.save_model`) holds the
network's kind, its input names, the scaler, every layer's weights and biases, the
output unit, the classes and metadata, plus the SHA-256 of that payload; JSON, never
pickle. Loading checks the format, the version, the schema and the hash, so a foreign,
damaged or edited file is refused with a clear error. This module needs only numpy and
the standard library: the 1 kHz monitor reads the files without scikit-learn.

The input names are defined here, once, for the offline features
(:mod:`prcontact.learn.features`) and the monitor's online ones alike.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prcontact.errors import ModelFileError
from prcontact.io import read_json

FORMAT = "prcontact.model"
VERSION = 1
# the classifiers, and the outcome model of prcontact.monitor.policy.OutcomePolicy (one
# logistic output per target: what each reaction would do to the person)
KINDS = ("contact_type", "chain", "outcome")

F_EXT_HAT = ("F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi")
Q_P = ("qp_1", "qp_2", "qp_3")
# 50 ms: long enough to average the observer's noise (its own time constant is 50 ms),
# short enough to reach back only to the contact's start at detection; chosen
# on held-out configurations against 30 and 100 ms (the issue notes have the figures)
TIME_COURSE_WINDOW = 0.05
# the rates over TIME_COURSE_WINDOW of F_ext_hat and of the passive (clamping) angles
RATES = tuple(f"d{c}_dt" for c in (*F_EXT_HAT, *Q_P))
# the line of action's distance from each chain's coupling point (m)
DISTANCES = ("d_1", "d_2", "d_3")
# features that use the pose and the joint angles the robot measures:
# the external torque at each motor, J_x,qa^T F_ext_hat (N m; the authors pick the clamped
# chain by the largest), F_ext_hat's force along and across each chain's passive link (N),
# and the clamping angles pi - qp_i (rad)
TAU_EXT = ("tau_ext_1", "tau_ext_2", "tau_ext_3")
F_CHAIN = ("F_axial_1", "F_axial_2", "F_axial_3", "F_normal_1", "F_normal_2", "F_normal_3")
Q_CL = ("q_cl_1", "q_cl_2", "q_cl_3")
# every input a network may have, in the order of the monitor's feature vector
INPUT_FEATURES = (*F_EXT_HAT, *RATES, *DISTANCES, *TAU_EXT, *F_CHAIN, *Q_CL)
# the contact-type networks' inputs: the paper's, or with the time course and the pose
# features, which carry across poses better than the time course alone (the feature
# ablation of prcontact.learn.ablation chose them; the issue notes have the figures)
CONTACT_INPUTS = {
    "paper": F_EXT_HAT,
    "time_course": (*F_EXT_HAT, *RATES, *DISTANCES, *TAU_EXT, *F_CHAIN, *Q_CL),
}
# the chain network: F_ext_hat and the motor torques (the ablation preferred them to the
# line of action's distances, the paper's)
CHAIN_INPUTS = (*F_EXT_HAT, *TAU_EXT)
# the stack's estimated pose
X_HAT = ("x_hat_x", "x_hat_y", "x_hat_phi")
P_CHAIN = ("p_chain_0", "p_chain_1", "p_chain_2")
# what the monitor knows of the contact at a classified tick besides the probabilities:
# the time since detection (s), F_ext_hat and the pose (the state a policy may use)
TICK_STATE = ("t_since_detection", *F_EXT_HAT, *X_HAT)
# the outcome model's inputs: the class of the contact (one-hot: a collision, a clamping of
# chain 1, 2, 3; the policy asks for each and weighs the answers by the classifiers'
# probabilities) and the tick's state
CLASS_INPUTS = ("is_collision", "is_clamping_1", "is_clamping_2", "is_clamping_3")
OUTCOME_INPUTS = (*CLASS_INPUTS, *TICK_STATE)


# what to do about a missing or bad model file
_MAKE_IT = "write it with prcontact train (the outcome model: prcontact compare)"


def digest(payload: dict) -> str:
    """The SHA-256 that a model file stores beside its payload.

    Parameters
    ----------
    payload : dict
        The file's ``payload``.

    Returns
    -------
    str
        Hex digest of the payload's canonical JSON.
    """
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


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
        Class labels of the columns of :meth:`predict_proba_features` (for an
        ``outcome`` model, the names of its targets).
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

    def predict_proba_features(self, X: np.ndarray) -> np.ndarray:
        """Class probabilities from a feature matrix.

        Parameters
        ----------
        X : numpy.ndarray
            (N, n_features).

        Returns
        -------
        numpy.ndarray
            (N, n_classes), rows summing to 1; for an ``outcome`` model, one independent
            probability per target.
        """
        a = (np.asarray(X, dtype=float) - self.mean) / self.scale
        for W, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            a = np.tanh(a @ W + b)
        z = a @ self.weights[-1] + self.biases[-1]
        if self.kind == "outcome":
            return 1.0 / (1.0 + np.exp(-z))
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
        If the file is missing, not JSON, not a prcontact model of this version, does not match
        the schema, or its content does not match its SHA-256 (edited or damaged).
    """
    path = Path(path)
    document = read_json(path, ModelFileError, _MAKE_IT)
    payload = document.get("payload") if isinstance(document, dict) else None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a prcontact model file; {_MAKE_IT}")
    if payload.get("version") != VERSION:
        raise ModelFileError(
            f"{path}: model file version {payload.get('version')}, this prcontact reads "
            f"version {VERSION}; train the model again"
        )
    if document.get("sha256") != digest(payload):
        raise ModelFileError(
            f"{path}: the content does not match its SHA-256: the file was "
            f"edited or damaged, refusing to load it; {_MAKE_IT}"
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
        raise ModelFileError(
            f"{path}: does not match the model schema ({e!r}); {_MAKE_IT}"
        ) from None
    if not _consistent(model, hidden):
        raise ModelFileError(
            f"{path}: does not match the model schema (shapes or units); {_MAKE_IT}"
        )
    return model


def _consistent(model: ExportedModel, hidden: str) -> bool:
    """The shapes and units fit together: a network that can be evaluated as stored."""
    n_in = len(model.features)
    W, b = model.weights, model.biases
    if not W or len(W) != len(b):
        return False
    inputs = OUTCOME_INPUTS if model.kind == "outcome" else INPUT_FEATURES
    ok = model.kind in KINDS and hidden == "tanh"
    ok = ok and n_in == len(set(model.features)) and set(model.features) <= set(inputs)
    ok = ok and model.mean.shape == (n_in,) and model.scale.shape == (n_in,)
    ok = ok and bool(np.all(model.scale > 0)) and model.classes.ndim == 1
    ok = ok and all(w.ndim == 2 for w in W) and W[0].shape[0] == n_in
    ok = ok and all(a.shape[1] == c.shape[0] for a, c in itertools.pairwise(W))
    ok = ok and all(c.shape == (w.shape[1],) for w, c in zip(W, b, strict=True))
    n_out, n_classes = W[-1].shape[1], len(model.classes)
    if model.kind == "outcome":  # one logistic unit per named target
        ok = ok and model.output == "logistic" and n_out == n_classes >= 1
    elif model.output == "logistic":
        ok = ok and n_out == 1 and n_classes == 2
    else:
        ok = ok and model.output == "softmax" and n_out == n_classes >= 2
    finite = all(np.isfinite(a).all() for a in (*W, *b, model.mean, model.scale))
    return ok and finite
