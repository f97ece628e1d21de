"""Distribution-free guarantees: class-conditional conformal p-values and Learn-then-Test
risk control of the dangerous-reaction rate.

Both calibrate on the out-of-fold predictions of the *training* configurations
(``inner_predictions``: each predicted by models that did not see it), so that the
calibration data carry the shift of an unseen configuration, and both are then scored
on the held-out configuration, which they never saw.

Their guarantees assume the calibration and test samples exchangeable. Two things break
that here, and the held-out score says by how much: samples of one contact are strongly
dependent (1 kHz), which overstates the effective sample size; and a new configuration is
a shift, not a fresh draw. ``held`` in :func:`certified_points` reports whether the
bound held on the unseen configuration.

- Conformal: a Mondrian (class-conditional) conformal classifier on the hinge score
  ``1 - p(true class)``; a class's p-value is ``(k + 1) / (q + 1)`` for ``k`` of its
  ``q`` calibration samples at least as nonconforming (Vovk et al., *Algorithmic
  Learning in a Random World*; crepes' ``ConformalClassifier`` without smoothing, which
  the tests compare it to: crepes counts with a Python loop per sample, a sorted search
  counts the same in a thousandth of the time). Read by
  :class:`prcontact.safety.decision.ConformalPolicy`.
- Learn-then-Test (MAPIE's ``BinaryClassificationController``): over a grid of class-wise
  thresholds ``(t_low, t_high)``, or of prices of the expected-harm policy, the points
  whose ``R_danger`` is certified at most ``eps`` with confidence ``1 - delta``
  (Hoeffding-Bentkus p-values, Bonferroni-Holm over the grid); among them the one with
  the most optimal reactions in calibration.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
from mapie.risk_control import BinaryClassificationController, BinaryRisk

from prcontact.data.predictions import conformal_columns
from prcontact.errors import DatasetError
from prcontact.monitor.policy import (
    P_CHAIN,
    ExpectedHarmPolicy,
    least_cost_reactions,
)
from prcontact.safety.budgets import BUDGETS
from prcontact.safety.expected_harm import (
    decode_harm_table,
    encode_harm_table,
    harm_table,
    outcome_codes,
    reaction_outcome_matrix,
)
from prcontact.safety.families import family
from prcontact.safety.fronts import reaction_outcomes
from prcontact.safety.operating_points import (
    operating_policy,
    optimal_available,
    score_operating_point,
    summarise_operating_points,
)

# thresholds of the Learn-then-Test grid on each side (12 x 12 = 144 hypotheses: a finer
# grid pays for itself in the Bonferroni-Holm correction)
LTT_THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999, 0.9999)
# prices of the expected-harm policy's Learn-then-Test grid (as few as the thresholds')
LTT_PRICES = tuple(float(p) for p in np.logspace(-1, 4, 16))
# calibrate on every tenth sample of a contact (10 ms apart), the training grain
CALIBRATION_STRIDE = 10


def conformal_p_values(
    calibration: pd.DataFrame, samples: pd.DataFrame, probability: str
) -> np.ndarray:
    """Class-conditional conformal p-values of collision and clamping.

    Parameters
    ----------
    calibration : pandas.DataFrame
        Predictions not used for training, with the true ``contact_type``.
    samples : pandas.DataFrame
        Predictions to compute p-values for.
    probability : str
        The column holding ``p(clamping)``.

    Returns
    -------
    numpy.ndarray
        (N, 2): the p-values of collision (0) and clamping (1).

    Raises
    ------
    DatasetError
        If the calibration samples are of one contact type only.
    """
    p_cal = calibration[probability].to_numpy(dtype=float)
    y_cal = (calibration["contact_type"] == "clamping").to_numpy().astype(int)
    if len(np.unique(y_cal)) < 2:
        raise DatasetError(
            "conformal calibration needs detected samples of both contact types (collision "
            "and clamping) in the training configurations; run a campaign with both"
        )
    alphas_cal = np.where(y_cal == 1, 1.0 - p_cal, p_cal)  # hinge: 1 - p(true class)
    p = samples[probability].to_numpy(dtype=float)
    out = np.empty((len(p), 2))
    for c, alpha in ((0, p), (1, 1.0 - p)):  # each sample's score were it of class c
        of_class = alphas_cal[y_cal == c]
        calibrated = np.sort(of_class[~np.isnan(of_class)])  # NaN is never at least as high
        at_least = len(calibrated) - np.searchsorted(calibrated, alpha, side="left")
        out[:, c] = (at_least + 1) / (len(of_class) + 1)
    return out


def add_conformal_p_values(
    predictions: pd.DataFrame,
    inner_predictions: pd.DataFrame,
    sources: dict[str, str],
) -> pd.DataFrame:
    """Conformal p-value columns for each held-out configuration, calibrated on the
    out-of-fold predictions of its training configurations (every
    :data:`CALIBRATION_STRIDE`-th sample of a contact, as the certificates).

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions.
    inner_predictions : pandas.DataFrame
        Out-of-fold predictions of the training configurations, with ``outer``.
    sources : dict of str to str
        Column prefix -> probability column, for example ``{"conformal": "p_clamping"}``.

    Returns
    -------
    pandas.DataFrame
        ``predictions`` with ``{prefix}_p_collision`` and ``{prefix}_p_clamping``.
    """
    out = predictions.copy()
    for prefix, probability in sources.items():
        values = np.full((len(out), 2), np.nan)
        for outer, inner in inner_predictions.groupby("outer"):
            rows = (out["configuration"] == outer).to_numpy()
            inner = inner.sort_values(["event_id", "t_since_detection"], kind="stable")
            calibration = inner.iloc[::CALIBRATION_STRIDE]
            values[rows] = conformal_p_values(calibration, out[rows], probability)
        collision, clamping = conformal_columns(prefix)
        out[collision], out[clamping] = values[:, 0], values[:, 1]
    return out


def _risks():
    everyone = lambda y_true, y_pred: np.ones(len(y_true), bool)  # noqa: E731
    danger = BinaryRisk(
        risk_occurrence=lambda y_true, y_pred: (y_pred == 1) & (y_true == 1),
        risk_condition=everyone,
        higher_is_better=False,
    )
    optimal = BinaryRisk(
        risk_occurrence=lambda y_true, y_pred: (y_pred == 1) & (y_true == 2),
        risk_condition=everyone,
        higher_is_better=True,
    )
    return danger, optimal


def certify(
    calibration: pd.DataFrame, danger: pd.DataFrame, score: str, eps: float, delta: float
) -> tuple[float, float] | None:
    """The class-wise thresholds whose ``R_danger <= eps`` is certified on ``calibration``.

    Parameters
    ----------
    calibration : pandas.DataFrame
        Predictions not used for training, one decision instant per row.
    danger : pandas.DataFrame
        A danger table.
    score : str
        The column the thresholds apply to (``p(clamping)``, or the evidence since
        detection); it also chooses the class of the reaction.
    eps : float
        The danger budget.
    delta : float
        Allowed probability that the certificate is wrong.

    Returns
    -------
    tuple of float or None
        ``(t_low, t_high)`` of the certified point with the most optimal reactions in
        calibration, or None where no grid point can be certified.
    """
    calibration = calibration.reset_index(drop=True)
    values = calibration[score].to_numpy(dtype=float)
    # what reacting (as the more probable class) would be: 0 less dangerous, 1 dangerous,
    # 2 optimal
    outcome = reaction_outcomes(calibration, danger, score)
    y = np.select([outcome["optimal"], outcome["dangerous"]], [2, 1], default=0)
    grid = np.array([(1.0 - lo, hi) for lo in LTT_THRESHOLDS for hi in LTT_THRESHOLDS])
    danger_risk, optimal = _risks()
    controller = BinaryClassificationController(
        predict_function=lambda index, t_low, t_high: (
            (values[index[:, 0]] < t_low) | (values[index[:, 0]] > t_high)
        ).astype(int),
        risk=danger_risk,
        target_level=eps,
        confidence_level=1.0 - delta,
        best_predict_param_choice=optimal,
        list_predict_params=grid,
        fwer_method="bonferroni_holm",
    )
    with warnings.catch_warnings():  # "no parameter found" is a result here: None
        warnings.simplefilter("ignore", UserWarning)
        controller.calibrate(np.arange(len(calibration))[:, None], y)
    if controller.best_predict_param is None:
        return None
    t_low, t_high = controller.best_predict_param
    return float(t_low), float(t_high)


def certify_price(
    calibration: pd.DataFrame,
    danger: pd.DataFrame,
    policy: ExpectedHarmPolicy,
    eps: float,
    delta: float,
) -> float | None:
    """The price of the expected-harm policy whose ``R_danger <= eps`` is certified on
    ``calibration``, as :func:`certify` certifies thresholds.

    Which reaction the policy takes, and so whether it harms, changes with the price, so
    each grid point's prediction is "a dangerous reaction at this price" (the risk is its
    share); among the certified prices, the one with the most optimal reactions in
    calibration.

    Parameters
    ----------
    calibration : pandas.DataFrame
        Predictions not used for training (the policy's probability column,
        ``p_chain_*``; ``event_id`` and ``t_since_detection`` for the evidence).
    danger : pandas.DataFrame
        A danger table.
    policy : ExpectedHarmPolicy
        The policy with its harm table (its price is not used).
    eps, delta : float
        As for :func:`certify`.

    Returns
    -------
    float or None
        The certified price, or None where no grid price can be certified.
    """
    calibration = calibration.reset_index(drop=True)
    p_chain = calibration[list(P_CHAIN)].to_numpy(dtype=float)
    chosen = least_cost_reactions(
        policy.score(calibration), p_chain, policy.harm, np.array(LTT_PRICES)
    )
    codes = outcome_codes(reaction_outcome_matrix(calibration, danger), chosen)
    column = {price: k for k, price in enumerate(LTT_PRICES)}
    danger_risk, _ = _risks()
    controller = BinaryClassificationController(
        # the second parameter only puts MAPIE on its path for predictions that are
        # decisions already: 1 where the price's reaction is dangerous
        predict_function=lambda index, price, _: (codes[index[:, 0], column[price]] == 1).astype(
            int
        ),
        risk=danger_risk,
        target_level=eps,
        confidence_level=1.0 - delta,
        # MAPIE needs a choice; the one made below (the most optimal reactions) is not a
        # risk of these binary predictions
        best_predict_param_choice=danger_risk,
        list_predict_params=np.array([(price, 0.0) for price in LTT_PRICES]),
        fwer_method="bonferroni_holm",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        # y = 1: the risk counts the dangerous predictions themselves
        controller.calibrate(np.arange(len(calibration))[:, None], np.ones(len(calibration)))
    if len(controller.valid_predict_params) == 0:
        return None
    valid = [column[float(price)] for price, _ in controller.valid_predict_params]
    optimal = (codes[:, valid] == 0).sum(axis=0)
    return LTT_PRICES[valid[int(np.argmax(optimal))]]


def certified_points(
    inner_predictions: pd.DataFrame,
    predictions: pd.DataFrame,
    danger: pd.DataFrame,
    methods: tuple[str, ...],
    eps: tuple[float, ...] = BUDGETS,
    delta: float = 0.1,
) -> pd.DataFrame:
    """Learn-then-Test operating points per held-out configuration, and whether they held.

    Parameters
    ----------
    inner_predictions : pandas.DataFrame
        Out-of-fold predictions of the training configurations, with ``outer``.
    predictions : pandas.DataFrame
        Held-out predictions.
    danger : pandas.DataFrame
        A danger table.
    methods : tuple of str
        Class-wise threshold families, or expected-harm families (their harm table
        learned from the training configurations' even-numbered events, the price
        certified on the others).
    eps : tuple of float
        Danger budgets.
    delta : float
        Allowed probability that a certificate is wrong.

    Returns
    -------
    pandas.DataFrame
        ``method``, ``eps``, ``delta``, ``configuration`` (held-out names, ``all``,
        ``worst``), ``certified`` (a point was found; if not, the robot always falls
        back), ``t_low``, ``t_high``, ``price``, ``harm_table``, ``calibration_samples``,
        the held-out rates
        (``R_opt``, ``R_danger``, ``R_ldanger``, ``R_fb``, ``R_kept``), ``samples`` and
        ``held`` (``R_danger <= eps``).
    """
    rows = []
    for outer, inner in inner_predictions.groupby("outer"):
        inner = inner.sort_values(["event_id", "t_since_detection"], kind="stable")
        held_out = predictions[predictions["configuration"] == outer]
        # Learn-then-Test needs the policy fixed apart from its calibration samples: the
        # expected-harm table is learned on half of the training events, certified on the
        # other half
        learns = inner["event_id"].to_numpy() % 2 == 0
        harm = encode_harm_table(harm_table(inner[learns], danger))
        for method in methods:
            expected_harm = family(method).rule == "expected_harm"
            if expected_harm:
                neutral = family(method).policy(decode_harm_table(harm))
                rows_used = ~learns
            else:
                neutral = family(method).policy()
                rows_used = np.ones(len(inner), bool)
            # the evidence runs over every sample; the certificate over every tenth
            scored = inner.assign(_score=neutral.score(inner))[rows_used]
            calibration = scored.iloc[::CALIBRATION_STRIDE]
            available = optimal_available(neutral, held_out, danger)
            for e in eps:
                if expected_harm:
                    on_score = replace(neutral, probability="_score", evidence=False)
                    price = certify_price(calibration, danger, on_score, e, delta)
                    certified = price is not None
                    point = {"t_low": np.nan, "t_high": np.nan, "harm_table": harm}
                    point["price"] = np.inf if price is None else price
                else:
                    found = certify(calibration, danger, "_score", e, delta)
                    certified = found is not None
                    t_low, t_high = (0.0, 1.0) if found is None else found
                    point = {"t_low": t_low, "t_high": t_high, "price": np.nan, "harm_table": ""}
                policy = operating_policy(method, point)
                rates = score_operating_point(policy, held_out, danger, available)
                rows.append(
                    {
                        "method": method,
                        "eps": e,
                        "delta": delta,
                        "configuration": str(outer),
                        "certified": certified,
                        **point,
                        "calibration_samples": len(calibration),
                        **rates,
                        "samples": len(held_out),
                        "held": rates["R_danger"] <= e,
                    }
                )
    return summarise_operating_points(pd.DataFrame(rows))
