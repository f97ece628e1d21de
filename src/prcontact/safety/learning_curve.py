"""How many configurations must be recorded: a decision policy tuned on ``n`` training
configurations, scored on held-out ones, against ``n``.

For each point of the learning curve (:func:`prcontact.learn.learning_curve.learning_curve_tasks`)
the time-course network's class-wise thresholds on the evidence since detection
(:data:`METHOD`) are tuned on the inner predictions of those ``n`` configurations alone,
for ``R_danger <= eps`` (the simulated outcomes) in their worst configuration, exactly as
:func:`~prcontact.safety.operating_points.tuned_operating_points` tunes every family.
They decide once per contact within the deadline
(:class:`~prcontact.safety.decision.SequentialPolicy`) on each held-out unit. The curve
gives, per point, the share of contacts with their optimal reaction (``E_opt``), with a
dangerous one by the simulated outcomes (``E_danger``) and by the harm definition
(``E_harm``), and the network's balanced accuracy per sample at ``p = 0.5``: pooled over
the held-out units with bootstrap intervals over events, and in the worst unit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from prcontact.safety.decision import SequentialPolicy, decision_outcomes
from prcontact.safety.families import family
from prcontact.safety.operating_points import tuned_operating_points

# the deployable family of the curve: the time-course network, class-wise on the evidence
METHOD = "time_course_temporal_class_wise"
# the answer's tolerance: E_opt within this of the curve's last point
E_OPT_TOLERANCE = 0.02
METRICS = ("E_opt", "E_danger", "E_harm", "balanced_accuracy")
_CURVE_COLUMNS = ("training_configurations", "every_configuration")


def _per_event(predictions, inner, dangers, eps, deadline):
    """Each held-out contact's outcomes under the tuned policy, and its samples' counts
    of right and wrong classifications."""
    policy_of = {}
    column = family(METHOD).probability
    tuned = tuned_operating_points(
        inner.drop(columns=list(_CURVE_COLUMNS)),
        predictions,
        dangers["simulated"],
        (eps,),
        (METHOD,),
    )
    for _, row in tuned[~tuned["configuration"].isin(["all", "worst"])].iterrows():
        policy_of[row["configuration"]] = replace(
            family(METHOD).policy(), t_low=row["t_low"], t_high=row["t_high"]
        )
    frames = []
    for unit, held_out in predictions.groupby("configuration", sort=True):
        decided = SequentialPolicy(policy_of[unit], deadline).predict_action(held_out)
        simulated = decision_outcomes(decided, held_out, dangers["simulated"])
        harm = decision_outcomes(decided, held_out, dangers["harm"])
        clamping = held_out["contact_type"].to_numpy() == "clamping"
        said = held_out[column].to_numpy() >= 0.5
        counts = (
            pd.DataFrame(
                {
                    "event_id": held_out["event_id"].to_numpy(),
                    "clamping": clamping,
                    "collision": ~clamping,
                    "clamping_right": clamping & said,
                    "collision_right": ~clamping & ~said,
                }
            )
            .groupby("event_id")
            .sum()
        )
        frames.append(
            pd.DataFrame(
                {
                    "unit": unit,
                    "E_opt": simulated.optimal,
                    "E_danger": simulated.dangerous,
                    "E_harm": harm.dangerous,
                },
                index=decided.index,
            ).join(counts)
        )
    return pd.concat(frames)


def _rates(events: pd.DataFrame) -> dict[str, float]:
    s = events.drop(columns="unit").sum()  # the counts (not the units' names, joined)
    recall = [
        s["clamping_right"] / max(s["clamping"], 1),
        s["collision_right"] / max(s["collision"], 1),
    ]
    return {
        "E_opt": s["E_opt"] / len(events),
        "E_danger": s["E_danger"] / len(events),
        "E_harm": s["E_harm"] / len(events),
        "balanced_accuracy": float(np.mean(recall)),
    }


def learning_curve(
    predictions: pd.DataFrame,
    inner: pd.DataFrame,
    dangers: dict[str, pd.DataFrame],
    eps: float,
    deadline: float,
    n_boot: int = 200,
    random_state: int = 0,
) -> pd.DataFrame:
    """The curve's table.

    Parameters
    ----------
    predictions, inner : pandas.DataFrame
        The curve's held-out and inner predictions (``Evaluation.curve_predictions``,
        ``Evaluation.curve_inner_predictions``).
    dangers : dict
        The danger tables by definition (``simulated`` and ``harm`` are used), indexed by
        sample.
    eps : float
        Danger budget the thresholds are tuned for.
    deadline : float
        Longest wait for a decision after detection (s).
    n_boot : int
        Bootstrap resamples of the held-out events.
    random_state : int
        Seed of the resampling.

    Returns
    -------
    pandas.DataFrame
        One row per point and metric (:data:`METRICS`): ``point`` (``n`` or ``all``),
        ``training_configurations`` (mean over the held-out units), ``events``,
        ``value`` (pooled), ``ci_low`` and ``ci_high`` (2.5th and 97.5th percentiles over
        bootstrap resamples of events), ``worst`` (the worst held-out unit's).
    """
    rng = np.random.default_rng(random_state)
    rows = []
    keys = predictions[list(_CURVE_COLUMNS)].drop_duplicates()
    points = sorted(
        {int(n) for n in keys.loc[~keys["every_configuration"], "training_configurations"]}
    )
    for point in [*points, "all"]:
        if point == "all":
            at = predictions["every_configuration"].to_numpy()
            at_inner = inner["every_configuration"].to_numpy()
        else:
            at = ~predictions["every_configuration"] & (
                predictions["training_configurations"] == point
            )
            at_inner = ~inner["every_configuration"] & (inner["training_configurations"] == point)
            at, at_inner = at.to_numpy(), at_inner.to_numpy()
        held, tune_on = predictions[at], inner[at_inner]
        if held.empty or tune_on.empty:
            continue
        events = _per_event(held, tune_on, dangers, eps, deadline)
        pooled = _rates(events)
        per_unit = pd.DataFrame([_rates(g) for _, g in events.groupby("unit")])
        draws = pd.DataFrame(
            [_rates(events.iloc[rng.integers(0, len(events), len(events))]) for _ in range(n_boot)]
        )
        n_train = float(held.groupby("configuration")["training_configurations"].first().mean())
        for metric in METRICS:
            worst = (
                per_unit[metric].max()
                if metric in ("E_danger", "E_harm")
                else per_unit[metric].min()
            )
            rows.append(
                {
                    "point": str(point),
                    "training_configurations": n_train,
                    "events": len(events),
                    "metric": metric,
                    "value": pooled[metric],
                    "ci_low": float(draws[metric].quantile(0.025)),
                    "ci_high": float(draws[metric].quantile(0.975)),
                    "worst": float(worst),
                }
            )
    return pd.DataFrame(rows)


def configurations_needed(curve: pd.DataFrame, eps: float) -> dict:
    """The answer to "how many configurations must be recorded", read off the curve.

    Parameters
    ----------
    curve : pandas.DataFrame
        :func:`learning_curve`'s table.
    eps : float
        The danger budget.

    Returns
    -------
    dict
        ``configurations``: the fewest training configurations (a curve point) at which
        the worst held-out unit kept ``E_danger <= eps`` and the pooled ``E_opt`` came
        within :data:`E_OPT_TOLERANCE` of the curve's last point (None if no point did,
        the last one included); ``last_E_opt`` and ``last_configurations``.
    """
    wide = curve.pivot_table(
        index="point", columns="metric", values=["value", "worst"], sort=False
    )
    n = curve.groupby("point", sort=False)["training_configurations"].first()
    last = wide.index[-1]
    target = wide.loc[last, ("value", "E_opt")] - E_OPT_TOLERANCE
    found = None
    for point in wide.index:
        if (
            wide.loc[point, ("worst", "E_danger")] <= eps
            and wide.loc[point, ("value", "E_opt")] >= target
        ):
            found = float(n[point])
            break
    return {
        "configurations": found,
        "last_E_opt": float(wide.loc[last, ("value", "E_opt")]),
        "last_configurations": float(n[last]),
        "eps": eps,
        "tolerance": E_OPT_TOLERANCE,
    }
