"""Compiled per-tick kernels of the monitor: the networks' forward pass and the features.

Everything writes into preallocated buffers, so a tick allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from prcontact.monitor.networks import ExportedModel
from prcontact.robot.parameters import BPX, BPY, BX, BY, L1, L2, PSI, RobotParameters, pack


class PackedNetwork:
    """An exported network's weights in one flat array, for :func:`forward`.

    Parameters
    ----------
    model : ExportedModel
        A loaded model file.

    Attributes
    ----------
    params : numpy.ndarray
        Every layer's weights (row-major, ``n_in x n_out``) then biases.
    layout : numpy.ndarray
        ``(layers, 4)``: ``n_in``, ``n_out``, offset of the weights, offset of the biases.
    softmax : bool
        Softmax output (several classes) rather than one logistic unit.
    mean, scale : numpy.ndarray
        The scaler.
    classes : numpy.ndarray
        The class labels of the outputs.
    out : numpy.ndarray
        The class probabilities of the last :func:`forward` (one per class).
    """

    def __init__(self, model: ExportedModel) -> None:
        parts, layout, offset = [], [], 0
        for W, b in zip(model.weights, model.biases, strict=True):
            layout.append((W.shape[0], W.shape[1], offset, offset + W.size))
            parts += [W.ravel(), b]
            offset += W.size + b.size
        self.params = np.ascontiguousarray(np.concatenate(parts))
        self.layout = np.array(layout, dtype=np.int64)
        self.softmax = model.output == "softmax"
        self.mean = np.ascontiguousarray(model.mean)
        self.scale = np.ascontiguousarray(model.scale)
        self.classes = np.asarray(model.classes)
        width = int(max(self.layout[:, 0].max(), self.layout[:, 1].max()))
        self.work_a = np.zeros(width)
        self.work_b = np.zeros(width)
        self.out = np.zeros(max(len(self.classes), 2))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Class probabilities of one input (into :attr:`out`).

        Parameters
        ----------
        x : numpy.ndarray
            Unscaled features, (n_features,).

        Returns
        -------
        numpy.ndarray
            :attr:`out`.
        """
        forward(
            x,
            self.mean,
            self.scale,
            self.params,
            self.layout,
            self.softmax,
            self.work_a,
            self.work_b,
            self.out,
        )
        return self.out


class PackedEnsemble:
    """The members of an ensemble of contact-type networks in one set of arrays, so that
    one compiled call evaluates them all and returns their mean ``p(clamping)``.

    Parameters
    ----------
    models : list of ExportedModel
        The members (same inputs; two classes each).
    """

    def __init__(self, models: list[ExportedModel]) -> None:
        members = [PackedNetwork(m) for m in models]
        depth = max(len(m.layout) for m in members)
        self.layouts = np.zeros((len(members), depth, 4), dtype=np.int64)
        self.n_layers = np.array([len(m.layout) for m in members], dtype=np.int64)
        parts, offset = [], 0
        for k, m in enumerate(members):
            shifted = m.layout.copy()
            shifted[:, 2:] += offset
            self.layouts[k, : len(shifted)] = shifted
            parts.append(m.params)
            offset += m.params.size
        self.params = np.ascontiguousarray(np.concatenate(parts))
        self.means = np.ascontiguousarray(np.stack([m.mean for m in members]))
        self.scales = np.ascontiguousarray(np.stack([m.scale for m in members]))
        self.softmax = np.array([m.softmax for m in members])
        width = max(len(m.work_a) for m in members)
        self.work_a = np.zeros(width)
        self.work_b = np.zeros(width)
        self.out = np.zeros(2)

    def __call__(self, x: np.ndarray) -> float:
        """The members' mean ``p(clamping)`` of one input.

        Parameters
        ----------
        x : numpy.ndarray
            Unscaled features, (n_features,).

        Returns
        -------
        float
            The mean of the members' second-class probabilities.
        """
        return ensemble_mean(
            x,
            self.means,
            self.scales,
            self.params,
            self.layouts,
            self.n_layers,
            self.softmax,
            self.work_a,
            self.work_b,
            self.out,
        )


@njit(cache=True)
def ensemble_mean(x, means, scales, params, layouts, n_layers, softmax, work_a, work_b, out):
    """The mean of :func:`forward`'s ``out[1]`` over the members of a
    :class:`PackedEnsemble`."""
    total = 0.0
    members = layouts.shape[0]
    for k in range(members):
        forward(
            x,
            means[k],
            scales[k],
            params,
            layouts[k, : n_layers[k]],
            softmax[k],
            work_a,
            work_b,
            out,
        )
        total += out[1]
    return total / members


@njit(cache=True)
def forward(x, mean, scale, params, layout, softmax, work_a, work_b, out):
    """Scaler, tanh hidden layers and a logistic or softmax output, as scikit-learn's
    ``MLPClassifier.predict_proba`` (``out[0], out[1]`` = 1 - p, p for one unit)."""
    for i in range(x.shape[0]):
        work_a[i] = (x[i] - mean[i]) / scale[i]
    src, dst = work_a, work_b
    n_layers = layout.shape[0]
    for layer in range(n_layers):
        n_in, n_out, w0, b0 = (
            layout[layer, 0],
            layout[layer, 1],
            layout[layer, 2],
            layout[layer, 3],
        )
        for j in range(n_out):
            s = params[b0 + j]
            for i in range(n_in):
                s += src[i] * params[w0 + i * n_out + j]
            dst[j] = math.tanh(s) if layer < n_layers - 1 else s
        src, dst = dst, src
    n_out = layout[n_layers - 1, 1]
    if softmax:
        top = src[0]
        for j in range(1, n_out):
            top = max(top, src[j])
        total = 0.0
        for j in range(n_out):
            out[j] = math.exp(src[j] - top)
            total += out[j]
        for j in range(n_out):
            out[j] /= total
    else:
        p = 1.0 / (1.0 + math.exp(-src[0]))
        out[0] = 1.0 - p
        out[1] = p


@njit(cache=True)
def line_of_action_distances(F, x, coupling, out):
    """Distances of the force's line of action from the three coupling points (ROBOT.md),
    as :func:`prcontact.learn.features.line_of_action_distances` for one sample.

    ``coupling`` holds the coupling points in the platform frame, (3, 2).
    """
    f2 = max(F[0] * F[0] + F[1] * F[1], 1e-12)
    norm = math.sqrt(f2)
    ux, uy = F[0] / norm, F[1] / norm
    r0x = x[0] + F[2] * F[1] / f2
    r0y = x[1] - F[2] * F[0] / f2
    c, s = math.cos(x[2]), math.sin(x[2])
    for i in range(3):
        cx = x[0] + c * coupling[i, 0] - s * coupling[i, 1]
        cy = x[1] + s * coupling[i, 0] + c * coupling[i, 1]
        out[i] = abs((cx - r0x) * uy - (cy - r0y) * ux)


def coupling_geometry(params: RobotParameters) -> tuple[np.ndarray, np.ndarray]:
    """The arguments of :func:`coupling_misfit` for a robot.

    Parameters
    ----------
    params : RobotParameters
        The robot (the model's parameter set).

    Returns
    -------
    tuple of numpy.ndarray
        Per leg ``B_i``, ``psi_i``, ``l1_i``, ``l2_i`` (3, 5); the platform triangle's
        sides ``|b_i - b_j|`` for the pairs (1, 2), (2, 3), (3, 1).
    """
    packed = pack(params).legs
    b = packed[:, [BPX, BPY]]
    sides = np.array([math.dist(b[i], b[(i + 1) % 3]) for i in range(3)])
    return np.ascontiguousarray(packed[:, [BX, BY, PSI, L1, L2]]), sides


@njit(cache=True)
def coupling_misfit(legs, sides, qa, qp):
    """The largest error of a side of the platform's triangle ``|C_i - C_j|`` when each
    coupling point ``C_i`` is placed by its own leg's encoders (m).

    ``legs`` holds per leg the base ``B_i``, the offset ``psi_i`` and the lengths
    ``l1_i``, ``l2_i``, (3, 5); ``sides`` the sides ``|b_i - b_j|`` for the pairs
    (1, 2), (2, 3), (3, 1).
    """
    cx = np.empty(3)
    cy = np.empty(3)
    for i in range(3):
        t1 = legs[i, 2] + qa[i]
        t2 = t1 + qp[i]
        cx[i] = legs[i, 0] + legs[i, 3] * math.cos(t1) + legs[i, 4] * math.cos(t2)
        cy[i] = legs[i, 1] + legs[i, 3] * math.sin(t1) + legs[i, 4] * math.sin(t2)
    worst = 0.0
    for i in range(3):
        j = (i + 1) % 3
        err = abs(math.hypot(cx[i] - cx[j], cy[i] - cy[j]) - sides[i])
        if not err <= worst:  # NaN propagates
            worst = err
    return worst


@njit(cache=True)
def window_rates(ring, k, lag, t, F, qp, out):
    """Rates of ``F_ext_hat`` and ``qp`` over the last ``lag`` ticks, as
    :func:`prcontact.learn.features.add_time_course` (from the first tick until the
    window is full). ``ring`` is (lag + 1, 7): time, ``F_ext_hat`` and ``qp`` per tick."""
    size = lag + 1
    slot = k % size
    ring[slot, 0] = t
    for i in range(3):
        ring[slot, 1 + i] = F[i]
        ring[slot, 4 + i] = qp[i]
    old = (k - lag) % size if k >= lag else 0
    span = t - ring[old, 0]
    for i in range(6):
        out[i] = (ring[slot, 1 + i] - ring[old, 1 + i]) / span if span > 0.0 else 0.0


# measurement check results
CHECK_OK, CHECK_NON_FINITE, CHECK_RANGE = 0, 1, 2


@njit(cache=True)
def check_measurement(t, qa, qp, tau, qa_range, qp_range, torque_limit):
    """0 if the measurement is usable, 1 if some value is NaN or infinite, 2 if some value
    is outside its range."""
    if not math.isfinite(t):
        return CHECK_NON_FINITE
    for i in range(3):
        if not (math.isfinite(qa[i]) and math.isfinite(qp[i]) and math.isfinite(tau[i])):
            return CHECK_NON_FINITE
    for i in range(3):
        if qa[i] < qa_range[0] or qa[i] > qa_range[1]:
            return CHECK_RANGE
        if qp[i] < qp_range[0] or qp[i] > qp_range[1]:
            return CHECK_RANGE
        if abs(tau[i]) > torque_limit:
            return CHECK_RANGE
    return CHECK_OK
