"""Features of a contact that the robot can compute: ``F_ext_hat``, the contact's time
course, and features of the pose and the joint angles (the line of action, the motor
torques, the force in each chain's frame, the clamping angles).

The transformers take a table (pandas DataFrame) of samples with the stack's outputs
(``F_ext_hat_x``, ``F_ext_hat_y``, ``F_ext_hat_phi``, ``x_hat_x``, ``x_hat_y``,
``x_hat_phi``) and the encoder angles (``qa_*``, ``qp_*``) and return a float array, so
they sit at the front of a scikit-learn pipeline and clone, grid-search and
cross-validate like any other step. The time-course features need the rates of
:func:`add_time_course`, computed on whole event logs first (their window reaches back
before the detection).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin

from prcontact.errors import ConfigError, DatasetError
from prcontact.monitor.networks import (
    DISTANCES,
    F_CHAIN,
    F_EXT_HAT,
    Q_CL,
    Q_P,
    RATES,
    TAU_EXT,
    TIME_COURSE_WINDOW,
    X_HAT,
)
from prcontact.robot.model import RobotModel


def add_time_course(samples: pd.DataFrame, window: float = TIME_COURSE_WINDOW) -> pd.DataFrame:
    """Add the rates of ``F_ext_hat`` and of the passive (clamping) angles over a window.

    Per event and causally: ``(v(t) - v(t - window)) / window`` for each of ``F_ext_hat``
    and the measured passive joint angles ``qp`` (the angle between the two links of a
    chain, which closes on a clamped body part). Early in a log, where the window would
    reach before its first sample, the rate is taken from that first sample (zero at it).
    The 1 kHz monitor computes the same from a ring buffer.

    Parameters
    ----------
    samples : pandas.DataFrame
        Whole event logs: ``event_id``, ``t``, ``F_ext_hat_*`` and ``qp_*``, at a constant
        sample time within each event.
    window : float
        Window length (s), > 0.

    Returns
    -------
    pandas.DataFrame
        ``samples`` (same index and order) with the columns of :data:`RATES` added.
    """
    if not window > 0:
        raise ConfigError(f"the time-course window must be > 0 s, got {window}")
    missing = [c for c in ("event_id", "t", *F_EXT_HAT, *Q_P) if c not in samples]
    if missing:
        raise DatasetError(f"time-course features need the columns {missing}")
    ordered = samples.sort_values(["event_id", "t"], kind="stable")
    groups = ordered.groupby("event_id", sort=False)
    dt = groups["t"].diff().median()
    lag = max(round(window / dt), 1) if np.isfinite(dt) and dt > 0 else 1
    rates = {}
    for column in (*F_EXT_HAT, *Q_P):
        v = ordered[column]
        before = groups[column].shift(lag).fillna(groups[column].transform("first"))
        t_before = groups["t"].shift(lag).fillna(groups["t"].transform("first"))
        span = (ordered["t"] - t_before).to_numpy()
        rates[f"d{column}_dt"] = np.divide(
            (v - before).to_numpy(), span, out=np.zeros(len(v)), where=span > 0
        )
    added = pd.DataFrame(rates, index=ordered.index).loc[samples.index]
    return pd.concat([samples, added], axis=1)


def check_time_course_history(
    samples: pd.DataFrame, classified: pd.Index, window: float = TIME_COURSE_WINDOW
) -> None:
    """Refuse logs that start too late for the rates of the classified samples.

    The 1 kHz monitor has the whole history; an event log of a campaign starts shortly
    before the contact. Where a classified sample comes less than ``window`` after its
    log's start, its offline rates would span less than the monitor's.

    Parameters
    ----------
    samples : pandas.DataFrame
        Whole event logs (``event_id``, ``t``).
    classified : pandas.Index
        The rows that enter classification.
    window : float
        The rates' window (s).

    Raises
    ------
    ValueError
        Naming the event and how to record more.
    """
    start = samples.groupby("event_id")["t"].transform("min")
    elapsed = (samples["t"] - start).loc[classified]
    short = elapsed[elapsed < window - 1e-9]
    if len(short):
        event = samples.loc[short.index[0], "event_id"]
        raise DatasetError(
            f"event {event}: a classified sample {1e3 * short.iloc[0]:.0f} ms after the start of "
            f"its log, less than the {1e3 * window:.0f} ms of the time-course window; record "
            "more before the contact (the campaign's recording.pre_contact)"
        )


def line_of_action_distances(
    model: RobotModel, F_ext_hat: np.ndarray, x_hat: np.ndarray
) -> np.ndarray:
    """Distances of the force's line of action from the three coupling points.

    docs/sources.md: ``u = f / |f|``, the closest point of the line to the platform origin
    ``r0 = [x, y] + M_z [F_y, -F_x] / (F_x^2 + F_y^2)``, ``d_i = |(C_i - r0) x u|``.

    Parameters
    ----------
    model : RobotModel
        The robot's model (for the coupling points at the pose).
    F_ext_hat : numpy.ndarray
        Estimated wrench ``[F_x, F_y, M_z]``, (N, 3).
    x_hat : numpy.ndarray
        Estimated pose, (N, 3).

    Returns
    -------
    numpy.ndarray
        (N, 3) distances (m).
    """
    f = F_ext_hat[:, :2]
    f2 = np.maximum(np.sum(f * f, axis=1), 1e-12)
    u = f / np.sqrt(f2)[:, None]
    r0 = x_hat[:, :2] + F_ext_hat[:, 2:3] * np.column_stack([f[:, 1], -f[:, 0]]) / f2[:, None]
    C = model.coupling_points(x_hat)  # (N, 3, 2)
    d = C - r0[:, None, :]
    return np.abs(d[..., 0] * u[:, None, 1] - d[..., 1] * u[:, None, 0])


Q_A = ("qa_1", "qa_2", "qa_3")
POSE_COLUMNS = (*DISTANCES, *TAU_EXT, *F_CHAIN, *Q_CL)


def pose_features(model: RobotModel, samples: pd.DataFrame) -> pd.DataFrame:
    """The features that use the pose and the joint angles the robot measures.

    The line of action's distances (:func:`line_of_action_distances`), the external
    torque at each motor ``tau_ext = J_x,qa^T F_ext_hat`` at the pose of the forward
    kinematics, ``F_ext_hat``'s force along and across each chain's passive link (at the
    angle ``psi_i + qa_i + qp_i`` of the encoders), and the clamping angles
    ``q_cl,i = pi - qp_i``.

    Parameters
    ----------
    model : RobotModel
        The robot's model (the ``model`` set).
    samples : pandas.DataFrame
        ``F_ext_hat_*``, ``x_hat_*``, ``qa_*`` and ``qp_*``.

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`POSE_COLUMNS`, same index.
    """
    F = samples[list(F_EXT_HAT)].to_numpy(dtype=float)
    x = samples[list(X_HAT)].to_numpy(dtype=float)
    qa = samples[list(Q_A)].to_numpy(dtype=float)
    qp = samples[list(Q_P)].to_numpy(dtype=float)
    tau = np.einsum("nij,ni->nj", model.jacobian_x_qa(x), F)
    psi = np.array([leg.psi for leg in model.params.legs])
    angle = psi + qa + qp
    c, s = np.cos(angle), np.sin(angle)
    axial = F[:, :1] * c + F[:, 1:2] * s
    normal = F[:, 1:2] * c - F[:, :1] * s
    values = np.column_stack(
        [line_of_action_distances(model, F, x), tau, axial, normal, np.pi - qp]
    )
    return pd.DataFrame(values, index=samples.index, columns=list(POSE_COLUMNS))


class InputFeatures(TransformerMixin, BaseEstimator):
    """Named inputs: ``F_ext_hat``, the rates of :func:`add_time_course` and the features
    of :func:`pose_features`, in the order given.

    Parameters
    ----------
    features : tuple of str
        Names from :data:`F_EXT_HAT`, :data:`RATES` and :data:`POSE_COLUMNS`.
    robot : RobotParameters, optional
        The model the robot uses, needed for the pose features.
    """

    def __init__(self, features: tuple[str, ...] = F_EXT_HAT, robot=None) -> None:
        self.features = features
        self.robot = robot

    def fit(self, X: pd.DataFrame, y: object = None) -> InputFeatures:
        """Check the names, and the robot where pose features are asked for.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        InputFeatures
            self.
        """
        known = (*F_EXT_HAT, *RATES, *POSE_COLUMNS)
        unknown = [f for f in self.features if f not in known]
        if unknown or not self.features:
            raise ConfigError(f"unknown input features {unknown}; choose from {list(known)}")
        self.pose_ = any(f in POSE_COLUMNS for f in self.features)
        if self.pose_ and self.robot is None:
            raise ConfigError("pose features need the robot's parameters: InputFeatures(robot=)")
        self.model_ = RobotModel(self.robot) if self.pose_ else None
        self.transform(X.iloc[:1])
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """The named columns.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples (with the rates, where they are asked for).

        Returns
        -------
        numpy.ndarray
            (N, len(features)).
        """
        missing = [c for c in RATES if c in self.features and c not in X]
        if missing:
            raise DatasetError(
                f"time-course features need the rates {missing}: pass the event logs "
                "through prcontact.learn.features.add_time_course first"
            )
        if self.pose_:
            X = pd.concat([X, pose_features(self.model_, X)], axis=1)
        return X[list(self.features)].to_numpy(dtype=float)

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            ``features``.
        """
        return np.array(self.features, dtype=object)
