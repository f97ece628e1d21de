"""Training and evaluation on a dataset: model files, held-out predictions, safety sweeps.

``train`` fits both classifiers on every configuration of a dataset and writes their
model files. ``evaluate`` runs the held-out evaluation (one configuration, or one spatial block of
configurations, out at a time), labels the
misclassified samples by both definitions of danger, sweeps ``p_th`` and writes
everything the report needs into one directory::

    predictions.parquet  held-out predictions, one row per classified sample
    inner_predictions.parquet
                         out-of-fold predictions inside the training configurations
    draw_predictions.parquet
                         with further training draws: the monitor's networks refitted
                         with each draw's seeds and thinning phase, held out as the
                         predictions (column ``draw``)
    danger_geometric.parquet, danger_simulated.parquet, danger_harm.parquet
                         whether each reaction would be dangerous, per sample
    release.parquet      when each reaction started at each sample would release the
                         contact (prcontact.safety.outcome.release_table)
    sweep.parquet        ratios and rates over p_th (see prcontact.safety.sweep)
    agreement.parquet    geometric rule vs simulated outcome
    searches.parquet     grid-search results per held-out configuration
    learning_curve.parquet
                         held-out rates against the number of training configurations
                         (prcontact.safety.learning_curve)
    ablation.parquet     which input features carry across poses
                         (prcontact.learn.ablation)
    evaluation.json      accuracies, confusion matrices, timings, inputs
"""

from __future__ import annotations

import dataclasses
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.base import clone

from prcontact.control.config import ReactionConfig
from prcontact.data.detection import detection_summary, detection_table
from prcontact.data.predictions import (
    MONITOR_SOURCE,
    SOURCES,
    TIME_COURSE_MEMBER,
    check_prediction_columns,
)
from prcontact.data.results import ResultFolder
from prcontact.data.store import load_dataset, package_versions
from prcontact.errors import DatasetError
from prcontact.learn.ablation import ablation_summary, feature_ablation
from prcontact.learn.config import TrainingConfig
from prcontact.learn.evaluate import leave_one_unit_out
from prcontact.learn.features import add_time_course, check_time_course_history
from prcontact.learn.model_file import model_inputs, save_model
from prcontact.learn.predictions import prediction_frame
from prcontact.learn.training import fit_all, network_fit, network_searches, run_searches
from prcontact.learn.uncertainty import ensemble_fits
from prcontact.learn.units import classified_samples
from prcontact.monitor.networks import load_model
from prcontact.pipeline.progress import steps
from prcontact.robot.parameters import RobotParameters
from prcontact.safety.budgets import TARGET_EPS
from prcontact.safety.labels import danger_tables
from prcontact.safety.learning_curve import configurations_needed, learning_curve
from prcontact.safety.outcome import release_table
from prcontact.safety.per_contact import DEADLINE
from prcontact.safety.sweep import agreement, decisions, sweep

# the tables an evaluation writes only with some settings: an earlier run's are removed
# where this one does not write them, lest they be read as this run's
OPTIONAL_TABLES = ("inner_predictions", "draw_predictions", "learning_curve", "ablation")


def _dataset_fingerprint(manifest: dict) -> dict:
    return {name: entry["sha256"] for name, entry in manifest["tables"].items()}


# the monitor's networks of a further training draw, in the models directory
DRAW = "draw_{}"
# the columns of searches.parquet
SEARCH_COLUMNS = ("held_out", "model", "alpha", "hidden", "mean_score", "chosen")


# the networks whose model file alone gives a probability column (the paper's and the
# time-course network), in the order of the predictions' columns
_SINGLE_FILE = tuple(s for s in SOURCES.values() if s.on_monitor and not s.ensemble)


def apply_models(
    samples: pd.DataFrame, robot: RobotParameters, models: str | Path
) -> tuple[pd.DataFrame, dict]:
    """Predictions of a dataset's classified samples by trained model files, as the
    monitor computes them (no training): the columns of the held-out predictions that
    the model files give.

    Parameters
    ----------
    samples : pandas.DataFrame
        A dataset's samples (all of them: the rates need each event's history).
    robot : RobotParameters
        The robot's model (for the pose features).
    models : str or Path
        A directory of :func:`train`: ``contact_type.json``,
        ``contact_type_time_course.json``, its ensemble's members and ``chain.json``.

    Returns
    -------
    predictions : pandas.DataFrame
        ``p_clamping``, ``p_clamping_time_course``, ``p_clamping_time_course_ensemble``
        and ``ensemble_time_course_std`` (the members' mean and spread), ``p_chain_*``,
        with the samples' event, configuration, time and truth.
    metadata : dict
        The time-course ensemble's first member's metadata (training settings, the
        dataset it was trained on), and ``members``.

    Raises
    ------
    DatasetError
        If a model file is missing (naming it and the command that writes it).
    """
    models = Path(models)
    members = sorted(models.glob(TIME_COURSE_MEMBER.format("*")))
    needed = [models / s.model_file for s in _SINGLE_FILE] + [models / "chain.json"]
    for path in [*needed, *([] if members else [models / TIME_COURSE_MEMBER.format(1)])]:
        if not path.is_file():
            raise DatasetError(f"{path} is missing; prcontact train --out {models} writes it")
    classified = classified_samples(add_time_course(samples))

    def proba(path: Path) -> np.ndarray:
        model = load_model(path)
        return model.predict_proba_features(model_inputs(model, classified, robot))

    chain = load_model(models / "chain.json")
    p_chain = np.zeros((len(classified), 3))
    p_chain[:, np.asarray(chain.classes, dtype=int)] = proba(models / "chain.json")
    member_p = np.column_stack([proba(path)[:, 1] for path in members])
    table = prediction_frame(
        classified, classified["configuration"].astype(str).to_numpy(), p_chain
    )
    for source in _SINGLE_FILE:
        table[source.column] = proba(models / source.model_file)[:, 1]
    table[MONITOR_SOURCE.column] = member_p.mean(axis=1)
    table[MONITOR_SOURCE.spread] = member_p.std(axis=1)
    return table, {**load_model(members[0]).metadata, "members": len(members)}


def train(
    dataset_dir: str | Path,
    robot: RobotParameters,
    config: TrainingConfig,
    out: str | Path,
    progress: bool = True,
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
        them) and ``chain.json``; per further training draw ``k``
        (:meth:`~prcontact.learn.config.TrainingConfig.draw`), the monitor's networks
        again in ``draw_<k>/`` (the members and ``chain.json``).
    progress : bool
        Show a progress bar over the grid searches and the ensemble.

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
    with steps("training", 2, progress) as step:
        plans = network_searches(train_set, robot, config, "configuration")
        searches = dict(zip(plans, run_searches(list(plans.values()), config), strict=True))
        step("the grid searches")
        # the chosen networks refitted on every sample, with the time-course network's
        # deep ensemble for the 1 kHz monitor (prcontact.monitor), in one pool
        chosen = {name: result.best_estimator() for name, result in searches.items()}
        fits = [network_fit(name, model, train_set) for name, model in chosen.items()]
        fits += ensemble_fits(chosen["contact_type_time_course"], train_set, config)
        # the further training draws of the monitor's networks (the chain network and the
        # ensemble): the chosen architectures with the draw's seeds and thinning phase
        for k in range(1, config.draws):
            drawn, phase = config.draw(k)
            drawn_set = classified.iloc[phase :: config.decimate]
            chain = clone(chosen["chain"]).set_params(mlp__random_state=drawn.random_state)
            fits.append(network_fit("chain", chain, drawn_set))
            fits += ensemble_fits(chosen["contact_type_time_course"], drawn_set, drawn)
        fitted = fit_all(fits, config)
        models = dict(zip(chosen, fitted, strict=False))
        per_draw = 1 + config.ensemble_members
        members = fitted[len(chosen) : len(chosen) + config.ensemble_members]
        draws = [
            fitted[start : start + per_draw]
            for start in range(len(chosen) + config.ensemble_members, len(fitted), per_draw)
        ]
        step("the networks and the ensemble")
    metadata = {
        "dataset": str(dataset_dir),
        "dataset_sha256": _dataset_fingerprint(data.manifest),
        "training": dataclasses.asdict(config),
        "packages": package_versions(),
    }
    out = Path(out)
    files = {}
    summary = {}
    for m, member in enumerate(members, start=1):
        meta = dict(metadata, ensemble_member=m, of=len(members))
        name = TIME_COURSE_MEMBER.format(m).removesuffix(".json")
        files[name] = str(save_model(out / f"{name}.json", member, "contact_type", meta))
    for name, search in searches.items():
        meta = dict(
            metadata,
            best_params=_jsonable(search.best_params),
            cv_balanced_accuracy=search.best_score,
        )
        kind = "chain" if name == "chain" else "contact_type"
        files[name] = str(save_model(out / f"{name}.json", models[name], kind, meta))
        summary[name] = {
            "params": _jsonable(search.best_params),
            "cv_balanced_accuracy": search.best_score,
        }
    for k, (chain, *drawn_members) in enumerate(draws, start=1):
        drawn, phase = config.draw(k)
        meta = dict(metadata, draw=k, random_state=drawn.random_state, phase=phase)
        target = out / DRAW.format(k)
        files[f"draw_{k}/chain"] = str(save_model(target / "chain.json", chain, "chain", meta))
        for m, member in enumerate(drawn_members, start=1):
            path = target / TIME_COURSE_MEMBER.format(m)
            member_meta = dict(meta, ensemble_member=m, of=len(drawn_members))
            files[f"draw_{k}/{path.stem}"] = str(
                save_model(path, member, "contact_type", member_meta)
            )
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
    models: str | Path | None = None,
    progress: bool = True,
    detection: bool = False,
) -> dict:
    """Leave-one-configuration-out evaluation, or the scores of trained model files on
    another dataset; danger labels and ``p_th`` sweeps.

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
    models : str or Path, optional
        Model files of :func:`train` (for example trained on another campaign): their
        predictions of every sample are scored, with no training and no grid search
        (``config`` is then unused); ``evaluation.json`` names the models and whether
        they were trained on this very dataset (then the figures are not held out).
    progress : bool
        Show a progress bar over the training's two pools and the analyses.
    detection : bool
        Say in ``evaluation.json`` how soon the dataset's contacts were detected, per
        contact type (``detection``: :func:`prcontact.data.detection.detection_summary`);
        it needs the true wrench of a bench's dataset.

    Returns
    -------
    dict
        The content of ``evaluation.json``.
    """
    data = load_dataset(dataset_dir)
    out = Path(out)
    t0 = time.perf_counter()
    # the steps after training: labels, sweep, and the learning curve and ablation if run
    analyses = 2 + (models is None) * (bool(config.learning_curve) + config.feature_ablation)
    with steps("evaluation", analyses if models is not None else None, progress) as step:
        if models is None:
            result = leave_one_unit_out(
                data.samples,
                robot,
                config,
                lambda what, steps: step(what, steps + analyses),
            )
            predictions, searches, inner = (
                result.predictions,
                result.searches,
                result.inner_predictions,
            )
            drawn = result.draw_predictions
            training, seconds = dataclasses.asdict(config), result.seconds
        else:
            predictions, metadata = apply_models(data.samples, robot, models)
            searches, inner, seconds = pd.DataFrame(columns=list(SEARCH_COLUMNS)), None, {}
            drawn = None
            training = {**metadata["training"], "ensemble_members": metadata["members"]}
        for name, frame in (
            ("predictions", predictions),
            ("inner_predictions", inner),
            ("draw_predictions", drawn),
        ):
            if frame is not None:
                check_prediction_columns(frame, name, f"the evaluation's {name}")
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
            config.n_jobs,
        )
        releases = release_table(samples, data.counterfactuals, reactions.opening_variant)
        step("danger labels")

        def statistics():
            curve = None
            if models is None and result.curve_predictions is not None:
                curve = learning_curve(
                    result.curve_predictions,
                    result.curve_inner_predictions,
                    danger,
                    TARGET_EPS,
                    DEADLINE,
                    n_boot,
                    config.random_state,
                )
            return sweep(predictions, danger, n_boot=n_boot), agreement(predictions, danger), curve

        # the sweep and the learning curve's statistics (one core, no pool) run beside the
        # ablation's fits; the fits stay in this thread, where joblib answers an interrupt
        with ThreadPoolExecutor(max_workers=1) as background:
            computed = background.submit(statistics)
            ablation = None
            if models is None and config.feature_ablation:
                ablation = feature_ablation(
                    data.samples, robot, config, danger["simulated"].copy()
                )
            table, agree, curve = computed.result()
        step("p_th sweep")
        tables = [
            ("predictions", predictions),
            ("sweep", table),
            ("agreement", agree),
            ("searches", searches),
        ]
        tables += [
            (f"danger_{name}", frame.reset_index(names="sample")) for name, frame in danger.items()
        ]
        tables.append(("release", releases.reset_index(names="sample")))
        if inner is not None:
            tables.append(("inner_predictions", inner))
        if drawn is not None:
            tables.append(("draw_predictions", drawn))
        if curve is not None:
            tables.append(("learning_curve", curve))
        if curve is not None:
            step("learning curve")
        if ablation is not None:
            tables.append(("ablation", ablation))
            step("feature ablation")
    folder = ResultFolder(out, "evaluation")
    for name, frame in tables:
        folder.write_table(name, frame)
    written = {name for name, _ in tables}
    folder.remove(*(name for name in OPTIONAL_TABLES if name not in written))
    summary = {
        "dataset": str(dataset_dir),
        "dataset_sha256": _dataset_fingerprint(data.manifest),
        "training": training,
        "reactions": dataclasses.asdict(reactions),
        "unknown_labels": {"samples": len(samples), **unknown},
        "accuracy": accuracies(predictions),
        "seconds": {
            "training": seconds,
            "train_total": t_train,
            "total": time.perf_counter() - t0,
        },
        "packages": package_versions(),
    }
    if detection:
        detected = detection_table(data.events, data.samples)
        by_type = detection_summary(detected, "contact_type")
        summary["detection"] = json.loads(by_type.to_json(orient="records"))
    if curve is not None:
        summary["learning_curve"] = configurations_needed(curve, TARGET_EPS)
    if ablation is not None:
        summary["feature_ablation"] = ablation_summary(ablation)
    if models is not None:
        summary["models"] = {
            "directory": str(models),
            "dataset": metadata["dataset"],
            "trained_on_this_dataset": metadata["dataset_sha256"] == summary["dataset_sha256"],
        }
    folder.write_json("evaluation", json.loads(json.dumps(summary)))
    return summary
