"""Training and evaluation on a dataset: model files, held-out predictions, safety sweeps.

``train`` fits both classifiers on every configuration of a dataset and writes their
model files. ``evaluate`` runs the leave-one-configuration-out evaluation, labels the
misclassified samples by both definitions of danger, sweeps ``p_th`` and writes
everything the report needs into one directory:

    predictions.parquet  held-out predictions, one row per classified sample
    inner_predictions.parquet
                         out-of-fold predictions inside the training configurations
    danger_geometric.parquet, danger_simulated.parquet
                         whether each reaction would be dangerous, per sample
    sweep.parquet        ratios and rates over p_th (see prcontact.safety.sweep)
    agreement.parquet    geometric rule vs simulated outcome
    searches.parquet     grid-search results per held-out configuration
    evaluation.json      accuracies, confusion matrices, timings, inputs
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from prcontact.control.config import ReactionConfig
from prcontact.data.results import ResultFolder
from prcontact.data.store import load_dataset, package_versions
from prcontact.learn.evaluate import (
    TrainingConfig,
    classified_samples,
    fit_ensemble,
    fit_models,
    leave_one_configuration_out,
)
from prcontact.learn.features import add_time_course, check_time_course_history
from prcontact.learn.model_file import save_model
from prcontact.robot.parameters import RobotParameters
from prcontact.safety.labels import danger_tables
from prcontact.safety.sweep import agreement, decisions, sweep


def _dataset_fingerprint(manifest: dict) -> dict:
    return {name: entry["sha256"] for name, entry in manifest["tables"].items()}


# the file of each network prcontact train writes, by the probability column it gives
CONTACT_MODEL_FILES = {
    "p_clamping": "contact_type.json",
    "p_clamping_time_course": "contact_type_time_course.json",
}
_MEMBER = "contact_type_time_course_member_{}.json"


def monitor_models(probability: str, members: int) -> list[str] | None:
    """The contact-type model files of :func:`train` that give a probability column on the
    robot (the monitor's ``contact_models``), or None where the monitor has none.

    Parameters
    ----------
    probability : str
        A column of the held-out predictions: ``p_clamping``, ``p_clamping_time_course``
        or ``p_clamping_time_course_ensemble`` (its members). The ensemble of the paper's
        network (``p_clamping_ensemble``) is evaluated but not exported.
    members : int
        ``ensemble_members`` of the training.

    Returns
    -------
    list of str or None
        File names in the models directory.
    """
    if probability == "p_clamping_time_course_ensemble":
        return [_MEMBER.format(m) for m in range(1, members + 1)]
    found = CONTACT_MODEL_FILES.get(probability)
    return None if found is None else [found]


def train(
    dataset_dir: str | Path,
    robot: RobotParameters,
    config: TrainingConfig,
    out: str | Path,
) -> dict:
    """Fit both classifiers on every configuration and write their model files.

    Parameters
    ----------
    dataset_dir : str or Path
        A campaign directory.
    robot : RobotParameters
        The robot's model.
    config : TrainingConfig
        Grid and parallelism.
    out : str or Path
        Directory for ``contact_type.json`` (the paper's inputs),
        ``contact_type_time_course.json`` (with the time course), the members of its deep
        ensemble ``contact_type_time_course_member_1.json`` .. (``ensemble_members`` of
        them) and ``chain.json``.

    Returns
    -------
    dict
        Chosen hyper-parameters, cross-validated scores, seconds, files.
    """
    data = load_dataset(dataset_dir)
    t0 = time.perf_counter()
    classified = classified_samples(add_time_course(data.samples))
    check_time_course_history(data.samples, classified.index)
    train_set = classified.iloc[:: config.decimate]
    contact, chain = fit_models(train_set, robot, config)
    contact_time_course, _ = fit_models(train_set, robot, config, time_course=True)
    metadata = {
        "dataset": str(dataset_dir),
        "dataset_sha256": _dataset_fingerprint(data.manifest),
        "training": dataclasses.asdict(config),
        "packages": package_versions(),
    }
    out = Path(out)
    files = {}
    searches = {
        "contact_type": contact,
        "contact_type_time_course": contact_time_course,
        "chain": chain,
    }
    summary = {}
    # the time-course network's deep ensemble, for the 1 kHz monitor (prcontact.monitor)
    members = fit_ensemble(contact_time_course.best_estimator_, train_set, config)
    for m, member in enumerate(members, start=1):
        meta = dict(metadata, ensemble_member=m, of=len(members))
        name = _MEMBER.format(m).removesuffix(".json")
        files[name] = str(save_model(out / f"{name}.json", member, "contact_type", meta))
    for name, search in searches.items():
        meta = dict(
            metadata,
            best_params=_jsonable(search.best_params_),
            cv_balanced_accuracy=float(search.best_score_),
        )
        kind = "chain" if name == "chain" else "contact_type"
        files[name] = str(save_model(out / f"{name}.json", search.best_estimator_, kind, meta))
        summary[name] = {
            "params": _jsonable(search.best_params_),
            "cv_balanced_accuracy": float(search.best_score_),
        }
    return {**summary, "seconds": time.perf_counter() - t0, "files": files}


def _jsonable(params: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}


def accuracies(predictions: pd.DataFrame) -> dict:
    """Row-normalised confusion matrices per held-out configuration and pooled.

    Parameters
    ----------
    predictions : pandas.DataFrame
        Held-out predictions.

    Returns
    -------
    dict
        Per configuration (and ``all``): ``clamping`` and ``collision`` (fraction right),
        ``balanced``, the contact-type confusion ``[[coll->coll, coll->clamp],
        [clamp->coll, clamp->clamp]]``, the chain confusion over true clampings, and the
        samples.
    """
    d = decisions(predictions)
    out = {}
    groups = [(str(c), g.index) for c, g in predictions.groupby("configuration")]
    for name, index in [*groups, ("all", predictions.index)]:
        p, dd = predictions.loc[index], d.loc[index]
        clamp = (p["contact_type"] == "clamping").to_numpy()
        pred = dd["predicted_clamping"].to_numpy()
        confusion = [
            [float(np.mean(~pred[~clamp])), float(np.mean(pred[~clamp]))],
            [float(np.mean(~pred[clamp])), float(np.mean(pred[clamp]))],
        ]
        chain = p["chain"].to_numpy()[clamp]
        chain_pred = dd["predicted_chain"].to_numpy()[clamp]
        chain_confusion = [
            [
                float(np.mean(chain_pred[chain == j] == k)) if np.any(chain == j) else None
                for k in range(3)
            ]
            for j in range(3)
        ]
        out[name] = {
            "collision": confusion[0][0],
            "clamping": confusion[1][1],
            "balanced": 0.5 * (confusion[0][0] + confusion[1][1]),
            "contact_type_confusion": confusion,
            "chain_confusion": chain_confusion,
            "samples": len(p),
        }
    return out


def evaluate(
    dataset_dir: str | Path,
    robot: RobotParameters,
    config: TrainingConfig,
    out: str | Path,
    reactions: ReactionConfig,
    n_boot: int = 200,
) -> dict:
    """Leave-one-configuration-out evaluation, danger labels and ``p_th`` sweeps.

    Parameters
    ----------
    dataset_dir : str or Path
        A campaign directory.
    robot : RobotParameters
        The robot's model.
    config : TrainingConfig
        Grid and parallelism.
    out : str or Path
        Output directory (files listed in the module docstring).
    reactions : ReactionConfig
        The stack's reactions, for the geometric rule; the other opening variants the
        campaign branched are labelled too (``danger_<definition>_<variant>``).
    n_boot : int
        Bootstrap resamples of events.

    Returns
    -------
    dict
        The content of ``evaluation.json``.
    """
    data = load_dataset(dataset_dir)
    out = Path(out)
    t0 = time.perf_counter()
    result = leave_one_configuration_out(data.samples, robot, config)
    t_train = time.perf_counter() - t0
    samples = classified_samples(data.samples)
    counterfactuals = data.manifest["campaign"]["campaign"]["counterfactuals"]
    variants = [
        v
        for v in counterfactuals.get("opening_variants", [reactions.opening_variant])
        if v != reactions.opening_variant
    ]
    danger, unknown = danger_tables(
        samples,
        data.counterfactuals,
        robot,
        reactions,
        counterfactuals["margin"],
        tuple(variants),
    )
    table = sweep(result.predictions, danger, n_boot=n_boot)
    agree = agreement(result.predictions, danger)
    tables = [
        ("predictions", result.predictions),
        ("sweep", table),
        ("agreement", agree),
        ("searches", result.searches),
    ]
    tables += [
        (f"danger_{name}", frame.reset_index(names="sample")) for name, frame in danger.items()
    ]
    if result.inner_predictions is not None:
        tables.append(("inner_predictions", result.inner_predictions))
    folder = ResultFolder(out, "evaluation")
    for name, frame in tables:
        folder.write_table(name, frame)
    summary = {
        "dataset": str(dataset_dir),
        "dataset_sha256": _dataset_fingerprint(data.manifest),
        "training": dataclasses.asdict(config),
        "reactions": dataclasses.asdict(reactions),
        "unknown_labels": {"samples": len(samples), **unknown},
        "accuracy": accuracies(result.predictions),
        "seconds": {
            "grid_searches": result.seconds,
            "train_total": t_train,
            "total": time.perf_counter() - t0,
        },
        "packages": package_versions(),
    }
    folder.write_json("evaluation", json.loads(json.dumps(summary)))
    return summary
