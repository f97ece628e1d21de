"""Grid searches planned first, so that the fits of several share one pool, each distinct
fit is made once, and the best candidate keeps its fold networks.

scikit-learn's ``GridSearchCV`` runs one search at a time: its folds in a pool, then the
refit of the best candidate alone while the other cores wait, and it keeps only that
refit. The evaluation runs three searches per held-out unit for every unit, and then
needs the best candidate fitted without each training unit (the inner folds' networks):
the very fits the search made. And the inner fold that leaves unit ``j`` out of held-out
unit ``k``'s training trains on the same samples as the one that leaves ``k`` out of
``j``'s. So a :class:`SearchPlan` lists its fits; every plan's fits go to one pool, each
distinct fit once (:func:`fit_unique`); each :class:`SearchResult` then scores, ranks and
chooses as ``GridSearchCV`` does (the scorer on each held-out fold, the unweighted mean
over folds, ranked with ties at the lowest rank, the first best-ranked candidate chosen)
and keeps the best candidate's fold networks. The refit of the chosen candidate on every
training sample is left to the caller's next pool.
"""

from __future__ import annotations

from dataclasses import dataclass

import joblib
import numpy as np
import pandas as pd
from scipy.stats import rankdata
from sklearn.base import clone
from sklearn.metrics import get_scorer
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut, ParameterGrid
from sklearn.pipeline import Pipeline

SCORING = "balanced_accuracy"


@dataclass
class SearchPlan:
    """One grid search: a pipeline, its grid and its folds.

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        The unfitted pipeline.
    grid : dict
        ``param_grid`` as for ``GridSearchCV``.
    X : pandas.DataFrame
        Training samples.
    y : numpy.ndarray
        Labels.
    groups : numpy.ndarray
        The fold unit of each sample: one fold holds out each unit
        (``LeaveOneGroupOut``); with a single unit, two folds of whole events
        (``GroupKFold(2)`` over ``X["event_id"]``).
    """

    pipeline: Pipeline
    grid: dict
    X: pd.DataFrame
    y: np.ndarray
    groups: np.ndarray

    def __post_init__(self) -> None:
        self.y = np.asarray(self.y)
        self.candidates = list(ParameterGrid(self.grid))
        groups = np.asarray(self.groups)
        if len(np.unique(groups)) > 1:
            self.splits = list(LeaveOneGroupOut().split(self.X, self.y, groups))
            self.fold_names = [str(g) for g in np.unique(groups)]
        else:  # one unit: folds of whole events instead
            events = self.X["event_id"].to_numpy()
            self.splits = list(GroupKFold(2).split(self.X, self.y, events))
            self.fold_names = [f"events_{k}" for k in range(len(self.splits))]

    def candidate(self, index: int) -> Pipeline:
        """The unfitted pipeline with candidate ``index``'s hyper-parameters.

        Parameters
        ----------
        index : int
            Into ``candidates`` (the order of ``ParameterGrid``).

        Returns
        -------
        sklearn.pipeline.Pipeline
            A clone.
        """
        return clone(self.pipeline).set_params(**clone(self.candidates[index], safe=False))


@dataclass
class SearchResult:
    """A finished :class:`SearchPlan`: fold scores, the choice, its fold networks.

    Attributes
    ----------
    plan : SearchPlan
        The search.
    scores : numpy.ndarray
        ``(candidates, folds)``, the scorer on each held-out fold.
    fold_models : list of sklearn.pipeline.Pipeline
        The best candidate fitted on each fold's training part (``plan.fold_names``: the
        unit each one left out).
    """

    plan: SearchPlan
    scores: np.ndarray
    fold_models: list

    @property
    def mean_scores(self) -> np.ndarray:
        """Mean score over the folds, per candidate."""
        return np.average(self.scores, axis=1)

    @property
    def ranks(self) -> np.ndarray:
        """Rank per candidate, 1 the best; ties share the lowest rank, and a NaN score
        ties with the worst (as ``GridSearchCV``)."""
        means = self.mean_scores
        if np.isnan(means).all():
            return np.ones(len(means), np.int32)
        means = np.nan_to_num(means, nan=np.nanmin(means) - 1)
        return rankdata(-means, method="min").astype(np.int32)

    @property
    def best_index(self) -> int:
        """The chosen candidate: the first of those ranked 1."""
        return int(self.ranks.argmin())

    @property
    def best_params(self) -> dict:
        """Hyper-parameters of the chosen candidate."""
        return self.plan.candidates[self.best_index]

    @property
    def best_score(self) -> float:
        """Its mean score over the folds."""
        return float(self.mean_scores[self.best_index])

    def best_estimator(self) -> Pipeline:
        """The chosen candidate, unfitted (to refit on every training sample).

        Returns
        -------
        sklearn.pipeline.Pipeline
            A clone of the plan's pipeline with the chosen hyper-parameters.
        """
        return self.plan.candidate(self.best_index)

    def fold_model(self, left_out: str) -> Pipeline:
        """The chosen candidate fitted without unit ``left_out``.

        Parameters
        ----------
        left_out : str
            One of ``plan.fold_names``.

        Returns
        -------
        sklearn.pipeline.Pipeline
            The fitted fold network.
        """
        return self.fold_models[self.plan.fold_names.index(left_out)]

    def table(self, held_out: str, model: str) -> pd.DataFrame:
        """The search as rows: the held-out unit, the model, each candidate's parameters,
        its mean score and whether it ranks first.

        Parameters
        ----------
        held_out : str
            The unit the search's data left out (``all`` for the final models).
        model : str
            The network's name.

        Returns
        -------
        pandas.DataFrame
            ``held_out``, ``model``, ``alpha``, ``hidden``, ``mean_score``, ``chosen``.
        """
        candidates = self.plan.candidates
        return pd.DataFrame(
            {
                "held_out": held_out,
                "model": model,
                "alpha": [p["mlp__alpha"] for p in candidates],
                "hidden": [str(p["mlp__hidden_layer_sizes"]) for p in candidates],
                "mean_score": self.mean_scores,
                "chosen": self.ranks == 1,
            }
        )


@dataclass(frozen=True, eq=False)
class Fit:
    """One estimator to fit on its samples and labels.

    Fits compare (and hash) by identity, so a fit is the key of its own fitted estimator.

    Parameters
    ----------
    estimator : sklearn.pipeline.Pipeline
        The unfitted estimator (fitted in place, in the worker).
    X : pandas.DataFrame
        Samples.
    y : numpy.ndarray
        Labels, one per sample fitted on.
    rows : numpy.ndarray, optional
        Fit on ``X.iloc[rows]`` (the worker takes the rows, so that fits on one table
        send it once); all of ``X`` if None.
    """

    estimator: Pipeline
    X: pd.DataFrame
    y: np.ndarray
    rows: np.ndarray | None = None


def fit_unique(fits: list[Fit], n_jobs: int) -> list:
    """Fit estimators on their data in one joblib pool, each distinct fit once.

    A fit is a deterministic function of the estimator's parameters (its seed among
    them) and of its samples and labels: fits that agree in all three (an inner fold's
    training set is the same for two outer units, so are the deep ensembles drawn on it)
    are fitted once and share the result.

    Parameters
    ----------
    fits : list of Fit
        The fits.
    n_jobs : int
        Parallel fits, -1 for all cores (the active joblib backend: Dask under
        ``joblib.parallel_backend("dask")``).

    Returns
    -------
    list
        The fitted estimators, in the order of ``fits``.
    """
    row_hashes: dict[int, tuple] = {}  # per table, once: its columns and each row's hash
    keys, unique = [], {}
    for fit in fits:
        X, rows = fit.X, fit.rows
        if id(X) not in row_hashes:
            columns = (tuple(X.columns), tuple(X.dtypes.astype(str)))
            row_hashes[id(X)] = columns, pd.util.hash_pandas_object(X, index=True).to_numpy()
        columns, hashes = row_hashes[id(X)]
        key = joblib.hash(
            (fit.estimator, columns, hashes if rows is None else hashes[rows], fit.y)
        )
        keys.append(key)
        unique.setdefault(key, fit)
    done = joblib.Parallel(n_jobs=n_jobs)(
        joblib.delayed(_fit)(fit.estimator, fit.X, fit.y, fit.rows) for fit in unique.values()
    )
    fitted = dict(zip(unique, done, strict=True))
    return [fitted[key] for key in keys]


def _fit(estimator, X, y, rows):
    return estimator.fit(X if rows is None else X.iloc[rows], y)


def run_searches(plans: list[SearchPlan], n_jobs: int) -> list[SearchResult]:
    """Every fit of every plan in one joblib pool, each distinct fit once
    (:func:`fit_unique`), then each scored on its held-out fold.

    Parameters
    ----------
    plans : list of SearchPlan
        The searches.
    n_jobs : int
        Parallel fits, -1 for all cores.

    Returns
    -------
    list of SearchResult
        In the order of ``plans``.
    """
    fits = [
        Fit(plan.candidate(c), plan.X, plan.y[train], train)
        for plan in plans
        for c in range(len(plan.candidates))
        for train, _ in plan.splits
    ]
    fitted = iter(fit_unique(fits, n_jobs))
    scorer = get_scorer(SCORING)
    results = []
    for plan in plans:
        folds = len(plan.splits)
        models = [[next(fitted) for _ in plan.splits] for _ in plan.candidates]
        scores = np.array(
            [
                [
                    scorer(model, plan.X.iloc[test], plan.y[test])
                    for model, (_, test) in zip(row, plan.splits, strict=True)
                ]
                for row in models
            ]
        ).reshape(len(plan.candidates), folds)
        result = SearchResult(plan, scores, [])
        result.fold_models = models[result.best_index]
        results.append(result)
    return results
