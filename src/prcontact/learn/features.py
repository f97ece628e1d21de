"""Features of a contact that the robot can compute: ``F_ext_hat``, its line of action,
and the contact's time course.

The transformers take a table (pandas DataFrame) of samples with the stack's outputs
(``F_ext_hat_x``, ``F_ext_hat_y``, ``F_ext_hat_phi``, ``x_hat_x``, ``x_hat_y``,
``x_hat_phi``) and return a float array, so they sit at the front of a scikit-learn
pipeline and clone, grid-search and cross-validate like any other step. The time-course
features need the rates of :func:`add_time_course`, computed on whole event logs first
(their window reaches back before the detection).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin

from prcontact.monitor.networks import (
    CHAIN_INPUTS,
    CONTACT_INPUTS,
    F_EXT_HAT,
    Q_P,
    RATES,
    TIME_COURSE_WINDOW,
)
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

X_HAT = ("x_hat_x", "x_hat_y", "x_hat_phi")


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
        raise ValueError(f"the time-course window must be > 0 s, got {window}")
    missing = [c for c in ("event_id", "t", *F_EXT_HAT, *Q_P) if c not in samples]
    if missing:
        raise ValueError(f"time-course features need the columns {missing}")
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
        raise ValueError(
            f"event {event}: a classified sample {1e3 * short.iloc[0]:.0f} ms after the start of "
            f"its log, less than the {1e3 * window:.0f} ms of the time-course window; record "
            "more before the contact (the campaign's recording.pre_contact)"
        )


def line_of_action_distances(
    model: RobotModel, F_ext_hat: np.ndarray, x_hat: np.ndarray
) -> np.ndarray:
    """Distances of the force's line of action from the three coupling points.

    ROBOT.md: ``u = f / |f|``, the closest point of the line to the platform origin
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


class ContactTypeFeatures(TransformerMixin, BaseEstimator):
    """The paper's collision-vs-clamping input: the three components of ``F_ext_hat``."""

    def fit(self, X: pd.DataFrame, y: object = None) -> ContactTypeFeatures:
        """Nothing to learn.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        ContactTypeFeatures
            self.
        """
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """``[F_x, F_y, M_z]`` of ``F_ext_hat``.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.

        Returns
        -------
        numpy.ndarray
            (N, 3).
        """
        return X[list(F_EXT_HAT)].to_numpy(dtype=float)

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            The three names.
        """
        return np.array(CONTACT_INPUTS["paper"], dtype=object)


class ChainFeatures(TransformerMixin, BaseEstimator):
    """The clamped-chain input: ``F_ext_hat`` and the line of action's distances from the
    three coupling points (ROBOT.md), at the pose of the forward kinematics.

    Parameters
    ----------
    robot : RobotParameters
        The model the robot uses (the ``model`` set).
    """

    def __init__(self, robot: RobotParameters | None = None) -> None:
        self.robot = robot

    def fit(self, X: pd.DataFrame, y: object = None) -> ChainFeatures:
        """Check the robot is given.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        ChainFeatures
            self.
        """
        if self.robot is None:
            raise ValueError("ChainFeatures needs the robot's parameters: ChainFeatures(robot)")
        self.model_ = RobotModel(self.robot)
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """``[F_x, F_y, M_z, d_1, d_2, d_3]``.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.

        Returns
        -------
        numpy.ndarray
            (N, 6).
        """
        F = X[list(F_EXT_HAT)].to_numpy(dtype=float)
        x = X[list(X_HAT)].to_numpy(dtype=float)
        return np.column_stack([F, line_of_action_distances(self.model_, F, x)])

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            The six names.
        """
        return np.array(CHAIN_INPUTS, dtype=object)


class TimeCourseFeatures(TransformerMixin, BaseEstimator):
    """The contact-type input with the contact's time course: ``F_ext_hat``, its rates and
    the rates of the passive (clamping) angles over the last :data:`TIME_COURSE_WINDOW`.

    A clamping closes the angle of one chain while the force grows slowly; a collision
    pushes the whole robot and its force jumps. The rates come from
    :func:`add_time_course`.
    """

    def fit(self, X: pd.DataFrame, y: object = None) -> TimeCourseFeatures:
        """Check the rates are there.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples.
        y : object
            Ignored.

        Returns
        -------
        TimeCourseFeatures
            self.
        """
        self.transform(X.iloc[:1])
        return self

    def transform(self, X: pd.DataFrame) -> np.ndarray:
        """``[F_x, F_y, M_z, dF_x/dt, dF_y/dt, dM_z/dt, dqp_1/dt, dqp_2/dt, dqp_3/dt]``.

        Parameters
        ----------
        X : pandas.DataFrame
            Samples with the columns of :func:`add_time_course`.

        Returns
        -------
        numpy.ndarray
            (N, 9).
        """
        missing = [c for c in RATES if c not in X]
        if missing:
            raise ValueError(
                f"time-course features need the rates {missing}: pass the event logs "
                "through prcontact.learn.features.add_time_course first"
            )
        return X[list(self.get_feature_names_out())].to_numpy(dtype=float)

    def get_feature_names_out(self, input_features: object = None) -> np.ndarray:
        """Names of the output features.

        Parameters
        ----------
        input_features : object
            Ignored.

        Returns
        -------
        numpy.ndarray
            The nine names.
        """
        return np.array(CONTACT_INPUTS["time_course"], dtype=object)
