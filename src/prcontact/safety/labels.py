"""Whether each reaction would be dangerous, or harmful, for each classified sample.

Four definitions (``docs/sources.md``, how safety is measured), each a table with one boolean
column per class-specific reaction of :data:`prcontact.control.reactions.REACTIONS`:

- **geometric** (the seed paper's rule, on the robot's own reaction targets): the motion
  ``dx`` a reaction commands (from ``x_hat``, ``F_ext_hat`` and the commanded velocity, in
  the configured variants) is judged with the true pose and the true force. A retraction for a true
  clamping of chain j is dangerous if it closes the clamping angle,
  ``d q_cl,j = -(d qp_j / dx) dx < 0``; a structure opening of chain k is dangerous for a
  true collision if it moves the structure against the true contact wrench,
  ``F_ext^T dx < 0``, and for a true clamping of chain j != k (the wrong chain) if it
  closes chain j. The reaction of the true class (and chain) is never dangerous.
- **simulated** (the paper's labels, answered by the bench): the counterfactual branch of
  the reaction from the decision instant nearest the sample (the last one for later
  samples) raised the contact force above its value at that instant (by the campaign's
  margin) or above the ISO/TS 15066 limit. As in the paper, only misclassified reactions
  are judged: the reaction of the true class is never dangerous.
- **relative** (the paper's simulated label, caused by the misclassification): as
  *simulated*, and the branch also pressed harder than the true class's reaction from
  the same instant (by the margin), or exceeded the ISO/TS 15066 limit. The paper's
  "reactions that make the true contact case more dangerous" are more dangerous than the
  right reaction would have been; at high speed every reaction raises the force while the
  robot brakes, the right one too, and *simulated* then counts that braking, not the
  misclassification. An unknown branch of the true class's reaction leaves the label
  unknown (dangerous).
- **harm** (beyond the paper): a reaction is harmful where its branch raised the force
  beyond the zero-g fallback's branch from the same instant (by the margin) or exceeded
  the ISO/TS 15066 limit, *whatever the classification*: a correct-class reaction can be
  harmful too, and is then not optimal.

A sample whose event has no counterfactual branch of a reaction (or whose branch the
plant's watchdogs stopped) is never labelled safe: it is labelled dangerous / harmful and
counted in :func:`unknown_counts`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import joblib
import numpy as np
import pandas as pd

from prcontact.control.config import ReactionConfig
from prcontact.control.reactions import (
    CLASS_REACTIONS,
    FALLBACK,
    OPENINGS,
    REACTIONS_BY_NAME,
    RETRACTION,
    Action,
    Mode,
    reaction_target,
)
from prcontact.robot.model import RobotModel
from prcontact.robot.parameters import RobotParameters

REACTION_COLUMNS = CLASS_REACTIONS
# definitions whose tables judge the reaction of the true class too
JUDGES_CORRECT = ("harm",)


# the reaction of the true class: the retraction, or the opening of the clamped chain
_TRUE_CHOICES = (RETRACTION, *OPENINGS)


def true_choice(samples: pd.DataFrame) -> np.ndarray:
    """Each sample's true class as an index into ``(retraction, opening of chain 1, 2, 3)``.

    Parameters
    ----------
    samples : pandas.DataFrame
        With the true ``contact_type`` and ``chain``.

    Returns
    -------
    numpy.ndarray
        0 for a collision, ``1 + chain`` for a clamping.
    """
    clamping = (samples["contact_type"] == "clamping").to_numpy()
    chain = samples["chain"].to_numpy().astype(int)
    return np.where(clamping, 1 + np.clip(chain, 0, 2), 0)


def _true_reaction(samples: pd.DataFrame) -> np.ndarray:
    """The reaction of the true class (and chain) of each sample, as a column name."""
    return np.array(_TRUE_CHOICES)[true_choice(samples)]


@dataclass(frozen=True)
class Outcomes:
    """What executed reactions do to samples, by one danger table: each sample is exactly
    one of optimal, dangerous, less dangerous or a fallback (no reaction).

    Attributes
    ----------
    optimal : numpy.ndarray
        The reaction of the true class (and chain), and the table does not judge it
        dangerous.
    dangerous : numpy.ndarray
        A reaction the table judges dangerous (a correct one too, for ``harm``).
    less_dangerous : numpy.ndarray
        A wrong reaction the table does not judge dangerous.
    fallback : numpy.ndarray
        No reaction.
    """

    optimal: np.ndarray
    dangerous: np.ndarray
    less_dangerous: np.ndarray
    fallback: np.ndarray


def judge(truth: pd.DataFrame, table: pd.DataFrame, reaction: np.ndarray) -> Outcomes:
    """The one outcome scorer: what executing ``reaction`` does to each sample.

    Every rate of the evaluation (the paper's ratios, the policy fronts, the operating
    points, the decisions per contact) counts these outcomes.

    Parameters
    ----------
    truth : pandas.DataFrame
        The samples' true ``contact_type`` and ``chain``.
    table : pandas.DataFrame
        Their rows of a danger table (same order; columns of
        :data:`REACTION_COLUMNS`).
    reaction : numpy.ndarray
        The executed reaction of each sample, a column name of the table, or ``""`` for
        none (the fallback).

    Returns
    -------
    Outcomes
        Boolean arrays in the order of the samples.
    """
    # by column number, not by string: a few distinct names over many samples (hashed,
    # not sorted: this runs for every point of every front)
    inverse, names = pd.factorize(np.asarray(reaction, dtype=object), use_na_sentinel=False)
    unknown = sorted({str(n) for n in names} - set(table.columns) - {""})
    if unknown:
        raise ValueError(f"no danger column for the reactions {unknown}")
    lookup = np.array([-1 if n == "" else table.columns.get_loc(n) for n in names], dtype=int)
    column = lookup[inverse.reshape(-1)]
    reacted = column >= 0
    chosen = table.to_numpy()[np.arange(len(table)), np.maximum(column, 0)].astype(bool)
    dangerous = reacted & chosen
    true_column = table.columns.get_indexer(_TRUE_CHOICES)[true_choice(truth)]
    correct = reacted & (column == true_column)
    return Outcomes(correct & ~dangerous, dangerous, reacted & ~correct & ~dangerous, ~reacted)


def commanded_velocity(samples: pd.DataFrame) -> np.ndarray:
    """The stack's commanded platform velocity ``xd_d`` at each sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Samples with ``event_id``, ``t``, ``mode`` and the desired pose ``x_d_*``, in any
        order.

    Returns
    -------
    numpy.ndarray
        ``(N, 3)``: the backward difference of ``x_d`` over each event's consecutive
        ticks (the forward one on an event's first sample); NaN where the stack was not
        moving (a reaction or zero-g: no path of its own to retrace) or the event has
        one sample.
    """
    order = np.lexsort((samples["t"].to_numpy(), samples["event_id"].to_numpy()))
    x_d = samples[["x_d_x", "x_d_y", "x_d_phi"]].to_numpy(dtype=float)[order]
    t = samples["t"].to_numpy(dtype=float)[order]
    event = samples["event_id"].to_numpy()[order]
    v = np.full_like(x_d, np.nan)
    if len(samples) > 1:
        same = event[1:] == event[:-1]
        rate = (x_d[1:] - x_d[:-1]) / np.where(same, t[1:] - t[:-1], np.nan)[:, None]
        v[1:] = rate
        first = np.isnan(v[:-1, 0]) & same  # no predecessor in the event: the next difference
        v[:-1][first] = rate[first]
    v[order] = v.copy()
    v[samples["mode"].to_numpy() != Mode.MOVE] = np.nan
    return v


def geometric_danger(
    samples: pd.DataFrame, model: RobotModel, reactions: ReactionConfig
) -> pd.DataFrame:
    """The geometric rule for each reaction and sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples (stack outputs and truth).
    model : RobotModel
        The robot's model.
    reactions : ReactionConfig
        The stack's reactions (distance, opening variant, reach limits).

    Returns
    -------
    pandas.DataFrame
        Boolean columns ``retraction``, ``structure_opening_1`` .. ``_3``, same index.
    """
    F_hat = samples[["F_ext_hat_x", "F_ext_hat_y", "F_ext_hat_phi"]].to_numpy()
    x_hat = samples[["x_hat_x", "x_hat_y", "x_hat_phi"]].to_numpy()
    x_true = samples[["x_true_x", "x_true_y", "x_true_phi"]].to_numpy()
    F_true = samples[["F_ext_true_x", "F_ext_true_y", "F_ext_true_phi"]].to_numpy()
    clamping = (samples["contact_type"] == "clamping").to_numpy()
    chain = samples["chain"].to_numpy().astype(int)
    n = len(samples)
    xd_d = commanded_velocity(samples)
    # the closing of the true chain by a motion dx: d q_cl,j = -(d qp_j / dx) dx
    grad = model.passive_angle_gradient(x_true)  # (N, 3 chains, 3)
    grad_j = grad[np.arange(n), np.where(clamping, chain, 0)]  # (N, 3)
    out = {}
    for name in REACTION_COLUMNS:
        reaction = REACTIONS_BY_NAME[name]
        target = reaction_target(reaction, model, x_hat, F_hat, reactions, xd_d=xd_d)
        dx = np.nan_to_num(target.goal - x_hat)  # no direction: no motion
        closes_true_chain = -(grad_j * dx).sum(axis=1) < 0.0
        if reaction.action == Action.RETRACTION:
            out[name] = clamping & closes_true_chain
        else:
            against_force = (F_true * dx).sum(axis=1) < 0.0
            out[name] = np.where(
                clamping, closes_true_chain & (chain != reaction.chain), against_force
            )
    return pd.DataFrame(out, index=samples.index)


def _branch_outcomes(counterfactuals: pd.DataFrame, variant: str, margin: float) -> pd.DataFrame:
    """Per event, decision instant and reaction: dangerous (paper) and harmful, or unknown."""
    cf = counterfactuals
    keep = cf["reaction"].isin(REACTION_COLUMNS + (FALLBACK,))
    opening = cf["reaction"].astype(str).str.startswith("structure_opening_")
    keep &= ~opening | (cf["variant"] == variant)
    cf = cf[keep]
    failed = cf["failure"].astype(str) != ""
    table = pd.DataFrame(
        {
            "event_id": cf["event_id"].to_numpy(),
            "t": cf["t_after_detection"].to_numpy(),
            "reaction": cf["reaction"].astype(str).to_numpy(),
            "peak": cf["peak_force"].to_numpy(dtype=float),
            "limit": cf["exceeds_iso_limit"].to_numpy(dtype=bool),
            "raised": cf["raised_force"].to_numpy(dtype=bool),
            "failed": failed.to_numpy(),
        }
    ).pivot_table(
        index=["event_id", "t"],
        columns="reaction",
        values=["peak", "limit", "raised", "failed"],
        aggfunc="first",
    )
    out = {}
    fallback_peak = table["peak"].get(FALLBACK, np.nan)
    fallback_failed = table["failed"].get(FALLBACK, True)
    for name in REACTION_COLUMNS:
        if name not in table["peak"]:
            out[("danger", name)] = out[("harm", name)] = out[("unknown", name)] = True
            out[("peak", name)], out[("limit", name)] = np.nan, True
            continue
        failed = table["failed"][name].fillna(True).astype(bool)
        limit = table["limit"][name].fillna(True).astype(bool)
        out[("danger", name)] = failed | table["raised"][name].fillna(True).astype(bool) | limit
        harmful = table["peak"][name] > fallback_peak + margin
        unknown = failed | fallback_failed | table["peak"][name].isna() | np.isnan(fallback_peak)
        out[("harm", name)] = unknown | harmful | limit
        out[("unknown", name)] = unknown
        out[("peak", name)] = table["peak"][name]
        out[("limit", name)] = limit
    return pd.DataFrame(out, index=table.index)


def nearest_instant(t: np.ndarray, instants: np.ndarray) -> np.ndarray:
    """Which decision instant's branch stands for each sample: the nearest one (the last
    one for later samples; the earlier one at a tie).

    Parameters
    ----------
    t : numpy.ndarray
        The samples' times since detection (s).
    instants : numpy.ndarray
        The event's decision instants (s after detection), sorted.

    Returns
    -------
    numpy.ndarray
        Per sample, the position of its instant in ``instants``.
    """
    return np.abs(np.asarray(t)[:, None] - np.asarray(instants)[None, :]).argmin(axis=1)


def counterfactual_labels(
    samples: pd.DataFrame,
    counterfactuals: pd.DataFrame,
    variant: str = "chain_joints",
    margin: float = 2.0,
) -> dict[str, pd.DataFrame]:
    """The simulated danger (paper), the harm, and which labels are unknown, per sample.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples (``event_id``, ``t_since_detection``, ``contact_type``,
        ``chain``).
    counterfactuals : pandas.DataFrame
        The dataset's counterfactuals table.
    variant : str
        The structure-opening variant whose branches judge the openings.
    margin : float
        How far above the fallback's peak force a branch must go to be harmful (N).

    Returns
    -------
    dict
        ``simulated``, ``relative``, ``harm`` and ``unknown``: boolean tables with a
        column per class-specific reaction, same index as ``samples``. Unknown labels (no
        branch, a failed branch) are dangerous and harmful.
    """
    columns = list(REACTION_COLUMNS)
    out = {
        k: pd.DataFrame(True, index=samples.index, columns=columns)
        for k in ("danger", "relative", "harm", "unknown")
    }
    table = _branch_outcomes(counterfactuals, variant, margin)
    events = set(table.index.get_level_values(0))
    correct = _true_reaction(samples)
    for event, group in samples.groupby("event_id"):
        if event not in events:
            continue  # no branch at all: unknown, never safe
        rows = table.loc[event]
        instants = rows.index.to_numpy()
        nearest = nearest_instant(group["t_since_detection"].to_numpy(), instants)
        for kind in ("danger", "harm", "unknown"):
            out[kind].loc[group.index, columns] = rows[kind][columns].to_numpy(dtype=bool)[nearest]
        # against the true class's reaction from the same instant (one per event)
        true_name = _true_reaction(group.iloc[:1])[0]
        peak = rows["peak"][columns].to_numpy(dtype=float)
        true_peak = peak[:, columns.index(true_name)][:, None]
        harder = ~(peak <= true_peak + margin)  # NaN (unknown) is harder
        relative = rows["danger"][columns].to_numpy(dtype=bool) & (
            harder | rows["limit"][columns].to_numpy(dtype=bool)
        )
        relative |= rows["unknown"][true_name].to_numpy(dtype=bool)[:, None]
        out["relative"].loc[group.index, columns] = relative[nearest]
    for kind in ("danger", "relative"):  # the paper judges misclassified reactions only
        for name in columns:
            known = ~out["unknown"][name].to_numpy()
            out[kind].loc[(correct == name) & known, name] = False
    return {
        "simulated": out["danger"],
        "relative": out["relative"],
        "harm": out["harm"],
        "unknown": out["unknown"],
    }


def unknown_counts(unknown: pd.DataFrame) -> dict[str, int]:
    """How many samples have an unknown counterfactual label, per reaction and in all.

    Parameters
    ----------
    unknown : pandas.DataFrame
        The ``unknown`` table of :func:`counterfactual_labels`.

    Returns
    -------
    dict
        Counts per reaction and ``any``.
    """
    counts = {name: int(unknown[name].sum()) for name in unknown.columns}
    counts["any"] = int(unknown.any(axis=1).sum())
    return counts


def danger_tables(
    samples: pd.DataFrame,
    counterfactuals: pd.DataFrame,
    robot: RobotParameters,
    reactions: ReactionConfig,
    margin: float,
    variants: tuple[str, ...] = (),
    n_jobs: int = 1,
) -> tuple[dict[str, pd.DataFrame], dict[str, dict[str, int]]]:
    """Every definition for every classified sample, for the stack's opening variant and
    (suffixed ``_<variant>``) for other variants.

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples.
    counterfactuals : pandas.DataFrame
        The counterfactuals table.
    robot : RobotParameters
        The robot's model.
    reactions : ReactionConfig
        The stack's reactions.
    margin : float
        The campaign's margin (N).
    variants : tuple of str
        Further opening variants to label (their branches must be in the table).
    n_jobs : int
        Variants labelled in parallel (joblib); -1 for every core.

    Returns
    -------
    dict
        ``{"geometric", "simulated", "relative", "harm"}`` (and ``geometric_<variant>``
        ...) as from the functions above.
    dict
        Per variant, :func:`unknown_counts`.
    """
    model = RobotModel(robot)
    tables, unknown = {}, {}
    every = (reactions.opening_variant, *variants)
    labelled = joblib.Parallel(n_jobs=min(len(every), n_jobs) if n_jobs > 0 else n_jobs)(
        joblib.delayed(_variant_tables)(
            samples, counterfactuals, model, replace(reactions, opening_variant=variant), margin
        )
        for variant in every
    )
    for variant, (geometric, labels) in zip(every, labelled, strict=True):
        suffix = "" if variant == reactions.opening_variant else f"_{variant}"
        tables[f"geometric{suffix}"] = geometric
        tables[f"simulated{suffix}"] = labels["simulated"]
        tables[f"relative{suffix}"] = labels["relative"]
        tables[f"harm{suffix}"] = labels["harm"]
        unknown[variant] = unknown_counts(labels["unknown"])
    return tables, unknown


def _variant_tables(samples, counterfactuals, model, reactions, margin):
    """The geometric labels and the counterfactual ones of one opening variant."""
    variant = reactions.opening_variant
    labels = counterfactual_labels(samples, counterfactuals, variant, margin)
    return geometric_danger(samples, model, reactions), labels
