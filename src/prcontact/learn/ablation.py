"""Which input features carry across poses: an ablation on the held-out units.

The robot knows its pose and joint angles, so a network may use them
(:func:`prcontact.learn.features.pose_features`). Each variant below adds groups of such
features to a network's inputs without them (or swaps one group for another); every
variant is fitted with the same fixed architecture on the training units and scored on
the held-out unit, as the evaluation holds units out
(:func:`prcontact.learn.units.held_out_units`): a feature group that describes one
pose rather than the contact shows as a loss there. The chain network is also scored on
the collisions: it never learns them, but a collision called clamping opens the chain it
picks, and whether that opening harms is part of its safety. The default inputs
(:data:`~prcontact.monitor.networks.CONTACT_INPUTS`,
:data:`~prcontact.monitor.networks.CHAIN_INPUTS`) are the variants that beat the
reference pooled and in the worst unit by more than the spread over the seeds' fits and,
for the chain, open no more dangerously on collisions.
"""

from __future__ import annotations

import joblib
import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from prcontact.learn.classifiers import mlp
from prcontact.learn.config import TrainingConfig
from prcontact.learn.features import InputFeatures
from prcontact.learn.training import parallel_backend
from prcontact.learn.units import held_out_units, training_samples
from prcontact.monitor.networks import (
    CHAIN_INPUTS,
    CONTACT_INPUTS,
    DISTANCES,
    F_CHAIN,
    F_EXT_HAT,
    Q_CL,
    RATES,
    TAU_EXT,
)
from prcontact.robot.parameters import RobotParameters

_TIME_COURSE = (*F_EXT_HAT, *RATES)
_PAPER_CHAIN = (*F_EXT_HAT, *DISTANCES)
_POSE = (*TAU_EXT, *F_CHAIN, *Q_CL)
VARIANTS = {
    "contact_type": {
        "paper (F_ext_hat)": F_EXT_HAT,
        "time course": _TIME_COURSE,
        "+ clamping angles": (*_TIME_COURSE, *Q_CL),
        "+ motor torques": (*_TIME_COURSE, *TAU_EXT),
        "+ chain frames": (*_TIME_COURSE, *F_CHAIN),
        "+ distances": (*_TIME_COURSE, *DISTANCES),
        "+ all pose features (default)": CONTACT_INPUTS["time_course"],
    },
    "chain": {
        "paper (F_ext_hat, distances)": _PAPER_CHAIN,
        "+ clamping angles": (*_PAPER_CHAIN, *Q_CL),
        "+ motor torques": (*_PAPER_CHAIN, *TAU_EXT),
        "+ chain frames": (*_PAPER_CHAIN, *F_CHAIN),
        "+ all pose features": (*_PAPER_CHAIN, *_POSE),
        "motor torques instead of distances (default)": CHAIN_INPUTS,
    },
}
"""Per network, the variants' names and inputs: the reference without pose features
(:data:`REFERENCE`), groups of pose features added to it or swapped into it, and the
default inputs, marked."""
REFERENCE = {"contact_type": "time course", "chain": "paper (F_ext_hat, distances)"}
"""The variant each network's changes are measured against: its inputs without pose
features."""

HIDDEN, ALPHA = (17, 17), 1e-2
"""The fixed architecture of every variant (the one the small grid picks most often)."""
SEEDS = 3
"""Fits of each variant and unit, with their own initial weights: the spread over them
says which differences are more than the luck of a fit."""


def _network(features: tuple[str, ...], robot: RobotParameters, seed: int) -> Pipeline:
    return Pipeline(
        [
            ("features", InputFeatures(features, robot)),
            ("scaler", StandardScaler()),
            ("mlp", mlp(HIDDEN, ALPHA, seed, 300)),
        ]
    )


def _target(network: str, samples: pd.DataFrame) -> np.ndarray:
    if network == "chain":
        return samples["chain"].astype(int).to_numpy()
    return (samples["contact_type"] == "clamping").to_numpy().astype(int)


COLLISION = -1
"""The label of the chain network's rows on collisions: ``correct`` counts the collision
samples whose predicted chain's opening is not dangerous."""


def _score(network, variant, features, robot, seed, train, test, held_out, danger) -> list[dict]:
    collisions = test[test["contact_type"] == "collision"]
    if network == "chain":
        train = train[train["contact_type"] == "clamping"]
        test = test[test["contact_type"] == "clamping"]
    y_train, y_test = _target(network, train), _target(network, test)
    if len(np.unique(y_train)) < 2 or test.empty:
        return []
    model = clone(_network(features, robot, seed)).fit(train, y_train)
    predicted = model.predict(test)
    row = {
        "network": network,
        "variant": variant,
        "features": " ".join(features),
        "held_out": held_out,
        "seed": seed,
    }
    rows = [
        {
            **row,
            "label": int(label),
            "samples": int(np.sum(y_test == label)),
            "correct": int(np.sum((y_test == label) & (predicted == label))),
        }
        for label in np.unique(y_test)
    ]
    if network == "chain" and danger is not None:
        # a collision called clamping opens the chain this network picks: which one
        # decides whether the opening is dangerous
        known = collisions[collisions.index.isin(danger.index)]
        if len(known):
            chain = model.predict(known)
            columns = [f"structure_opening_{c + 1}" for c in chain]
            labels = danger.loc[known.index]
            dangerous = labels.to_numpy()[
                np.arange(len(known)), [labels.columns.get_loc(c) for c in columns]
            ]
            rows.append(
                {
                    **row,
                    "label": COLLISION,
                    "samples": len(known),
                    "correct": int(np.sum(~dangerous.astype(bool))),
                }
            )
    return rows


def feature_ablation(
    samples: pd.DataFrame,
    robot: RobotParameters,
    config: TrainingConfig,
    danger: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Fit every variant of :data:`VARIANTS` on the training units and count what it gets
    right on the held-out unit, for each unit in turn.

    Parameters
    ----------
    samples : pandas.DataFrame
        The dataset's samples table (whole event logs).
    robot : RobotParameters
        The robot's model.
    config : TrainingConfig
        Units (``cv_blocks``), ``decimate``, seed, parallelism.
    danger : pandas.DataFrame, optional
        Per sample (index) whether each reaction is dangerous
        (:func:`prcontact.safety.labels.danger_tables`): then the chain network is also
        scored on the held-out collisions, by whether the opening of the chain it picks
        would be dangerous (label :data:`COLLISION`).

    Returns
    -------
    pandas.DataFrame
        Per network, variant, held-out unit, seed (:data:`SEEDS` from
        ``config.random_state``) and true label (contact type: 1 clamping; chain: 0-2):
        ``samples`` and ``correct``.
    """
    units = held_out_units(samples, robot, config)
    tasks = []
    for held_out in units.names:
        train = training_samples(units.samples, held_out, config.decimate)
        test = units.of(held_out)
        for network, variants in VARIANTS.items():
            for variant, features in variants.items():
                for seed in range(config.random_state, config.random_state + SEEDS):
                    tasks.append((network, variant, features, seed, train, test, held_out))
    with parallel_backend(config.scheduler):
        rows = joblib.Parallel(n_jobs=config.n_jobs)(
            joblib.delayed(_score)(n, v, f, robot, seed, tr, te, h, danger)
            for n, v, f, seed, tr, te, h in tasks
        )
    return pd.DataFrame([row for found in rows for row in found])


def _balanced(rows: pd.DataFrame) -> tuple[float, str, float]:
    """Pooled balanced accuracy, the worst unit and its balanced accuracy, of one fit."""
    rows = rows[rows["label"] != COLLISION]
    pooled = rows.groupby("label")[["correct", "samples"]].sum()
    per_unit = rows.assign(share=rows["correct"] / rows["samples"]).groupby("held_out")["share"]
    per_unit = per_unit.mean()
    return (
        float((pooled["correct"] / pooled["samples"]).mean()),
        str(per_unit.idxmin()),
        float(per_unit.min()),
    )


def ablation_summary(table: pd.DataFrame) -> list[dict]:
    """Balanced accuracy of each variant, pooled over the held-out units and in the worst,
    the mean over the seeds' fits.

    Parameters
    ----------
    table : pandas.DataFrame
        Of :func:`feature_ablation`.

    Returns
    -------
    list of dict
        Per network and variant (in :data:`VARIANTS` order): ``balanced_accuracy``
        (pooled: the mean over labels of the share right) with its range over the seeds
        (``balanced_accuracy_range``), ``worst_balanced_accuracy`` (the mean over the
        seeds of each fit's worst unit; ``worst_unit``, the unit worst for the most
        seeds), and the change of both against the network's :data:`REFERENCE`; for the
        chain network with danger labels, ``safe_openings_on_collisions``: the share of
        held-out collision samples whose predicted chain's opening is not dangerous (over
        the seeds).
    """
    out = []
    for network, variants in VARIANTS.items():
        rows = table[table["network"] == network]
        scores = {}
        for variant in variants:
            fits = [_balanced(fit) for _, fit in rows[rows["variant"] == variant].groupby("seed")]
            if not fits:
                continue
            pooled = [f[0] for f in fits]
            on_collisions = rows[(rows["variant"] == variant) & (rows["label"] == COLLISION)]
            safe = on_collisions["correct"].sum() / max(on_collisions["samples"].sum(), 1)
            scores[variant] = {
                "network": network,
                "variant": variant,
                "features": rows.loc[rows["variant"] == variant, "features"].iloc[0].split(),
                "balanced_accuracy": float(np.mean(pooled)),
                "balanced_accuracy_range": [min(pooled), max(pooled)],
                "worst_unit": pd.Series([f[1] for f in fits]).mode().iloc[0],
                "worst_balanced_accuracy": float(np.mean([f[2] for f in fits])),
                "seeds": len(fits),
                "safe_openings_on_collisions": float(safe) if len(on_collisions) else None,
            }
        reference = scores.get(REFERENCE[network])
        for score in scores.values():
            for key in ("balanced_accuracy", "worst_balanced_accuracy"):
                change = score[key] - reference[key] if reference else float("nan")
                score[f"{key}_change"] = change
            out.append(score)
    return out
