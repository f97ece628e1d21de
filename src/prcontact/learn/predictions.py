"""Tables of predictions, and the networks behind them, fitted together in one pool."""

from __future__ import annotations

from dataclasses import dataclass

import joblib
import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline

from prcontact.data.predictions import network_sources
from prcontact.learn.config import TrainingConfig
from prcontact.learn.search import Fit
from prcontact.learn.training import SEARCHED, fit_all, network_fit
from prcontact.learn.uncertainty import ensemble_fits
from prcontact.monitor.networks import P_CHAIN, TICK_STATE


def prediction_frame(
    samples: pd.DataFrame, configuration: str | np.ndarray, p_chain: np.ndarray
) -> pd.DataFrame:
    """The columns every table of predictions starts with: each sample's identity, truth,
    chain probabilities and the tick's state that a policy may use (the contact-type
    probabilities are added to it).

    Parameters
    ----------
    samples : pandas.DataFrame
        Classified samples.
    configuration : str or numpy.ndarray
        The held-out configuration (or block), or each sample's.
    p_chain : numpy.ndarray
        Probabilities of chains 0, 1, 2, (N, 3).

    Returns
    -------
    pandas.DataFrame
        ``sample``, ``event_id``, ``configuration``, ``t_since_detection``,
        ``contact_type``, ``chain``, ``p_chain_0`` .. ``p_chain_2``, ``F_ext_hat_*`` and
        ``x_hat_*`` (:data:`~prcontact.monitor.networks.TICK_STATE`).
    """
    return pd.DataFrame(
        {
            "sample": samples.index.to_numpy(),
            "event_id": samples["event_id"].to_numpy(),
            "configuration": configuration,
            "t_since_detection": samples["t_since_detection"].to_numpy(),
            "contact_type": samples["contact_type"].astype(str).to_numpy(),
            "chain": samples["chain"].to_numpy(),
            **{name: p_chain[:, j] for j, name in enumerate(P_CHAIN)},
            **{c: samples[c].to_numpy(dtype=float) for c in TICK_STATE[1:]},
        }
    )


def _by_chain(model: Pipeline, proba: np.ndarray) -> np.ndarray:
    p = np.zeros((len(proba), 3))
    p[:, model.classes_.astype(int)] = proba
    return p


def chain_probabilities(model: Pipeline, samples: pd.DataFrame) -> np.ndarray:
    """Probabilities of chains 0, 1, 2 (zero for a chain absent from the training data).

    Parameters
    ----------
    model : sklearn.pipeline.Pipeline
        A fitted chain classifier.
    samples : pandas.DataFrame
        Samples.

    Returns
    -------
    numpy.ndarray
        (N, 3).
    """
    return _by_chain(model, model.predict_proba(samples))


class SharedInputs:
    """One table's input features, computed once per feature set: a network and its
    ensemble's members read the same features (the pose features cost several times the
    networks' forward pass).

    Parameters
    ----------
    samples : pandas.DataFrame
        The samples to predict.
    """

    def __init__(self, samples: pd.DataFrame) -> None:
        self.samples = samples
        self.features: dict[str, np.ndarray] = {}

    def predict_proba(self, model: Pipeline) -> np.ndarray:
        """``model.predict_proba(samples)``, its first step's output shared.

        Parameters
        ----------
        model : sklearn.pipeline.Pipeline
            A fitted network whose first step computes its input features.

        Returns
        -------
        numpy.ndarray
            The class probabilities of every sample.
        """
        step = model.steps[0][1]
        key = joblib.hash((type(step), step.get_params()))  # the features it computes
        if key not in self.features:
            self.features[key] = step.transform(self.samples)
        return model[1:].predict_proba(self.features[key])

    def chain_probabilities(self, model: Pipeline) -> np.ndarray:
        """:func:`chain_probabilities` of a fitted chain classifier, its inputs shared.

        Parameters
        ----------
        model : sklearn.pipeline.Pipeline
            The fitted chain network.

        Returns
        -------
        numpy.ndarray
            ``(N, 3)``: the probability of each chain.
        """
        return _by_chain(model, self.predict_proba(model))


@dataclass(frozen=True)
class TableNetworks:
    """The networks behind one table of predictions (:meth:`PredictionFits.add_table`).

    Attributes
    ----------
    networks : dict of str to Fit or sklearn.pipeline.Pipeline
        Per network of :data:`~prcontact.learn.training.SEARCHED`: its fit, or the
        fitted network given.
    ensembles : dict of str to tuple of Fit
        Per contact-type network, the fits of its deep ensemble's members (none without
        ``ensemble_members``).
    """

    networks: dict[str, Fit | Pipeline]
    ensembles: dict[str, tuple[Fit, ...]]


class PredictionFits:
    """The networks behind prediction tables, fitted together in one pool (:meth:`fit`):
    per table the networks of :data:`~prcontact.learn.training.SEARCHED` (fitted on the
    table's training samples, or given fitted) and a deep ensemble of each contact-type
    network (:func:`~prcontact.learn.uncertainty.ensemble_fits`); and any other fit
    (:meth:`add`).

    Parameters
    ----------
    config : TrainingConfig
        ``ensemble_members``, seeds and the pool's settings.
    """

    def __init__(self, config: TrainingConfig) -> None:
        self.config = config
        self.fits: list[Fit] = []
        self.fitted: dict[Fit, Pipeline] = {}

    def add(self, fit: Fit) -> Fit:
        """A fit to make with the others.

        Parameters
        ----------
        fit : Fit
            The estimator and its training data.

        Returns
        -------
        Fit
            ``fit`` itself: the key of its result in :meth:`model`.
        """
        self.fits.append(fit)
        return fit

    def add_table(
        self,
        networks: dict[str, Pipeline],
        train: pd.DataFrame,
        given: frozenset[str] | set[str] = frozenset(),
    ) -> TableNetworks:
        """The networks of one table, fitted on ``train`` (the chain network on its
        clampings) except those named in ``given``; the ensembles always on ``train``.

        Parameters
        ----------
        networks : dict of str to sklearn.pipeline.Pipeline
            Keyed as :data:`~prcontact.learn.training.SEARCHED`.
        train : pandas.DataFrame
            The table's training samples.
        given : set of str
            Networks used as given (already fitted).

        Returns
        -------
        TableNetworks
            The fits (or given networks) and the ensembles' fits.
        """
        fits, ensembles = {}, {}
        for network, model in networks.items():
            fits[network] = (
                model if network in given else self.add(network_fit(network, model, train))
            )
            if SEARCHED[network] is not None and self.config.ensemble_members:
                members = ensemble_fits(model, train, self.config)
                ensembles[network] = tuple(self.add(m) for m in members)
        return TableNetworks(fits, ensembles)

    def fit(self) -> None:
        """Fit every network added."""
        self.fitted = dict(zip(self.fits, fit_all(self.fits, self.config), strict=True))

    def model(self, fit: Fit) -> Pipeline:
        """The fitted estimator of a fit (after :meth:`fit`).

        Parameters
        ----------
        fit : Fit
            As :meth:`add` returned it.

        Returns
        -------
        sklearn.pipeline.Pipeline
            The fitted estimator.
        """
        return self.fitted[fit]

    def network(self, table: TableNetworks, network: str) -> Pipeline:
        """A table's fitted network.

        Parameters
        ----------
        table : TableNetworks
            From :meth:`add_table`.
        network : str
            A name of :data:`~prcontact.learn.training.SEARCHED`.

        Returns
        -------
        sklearn.pipeline.Pipeline
            The fitted network.
        """
        model = table.networks[network]
        return self.model(model) if isinstance(model, Fit) else model

    def predictions(
        self,
        table: TableNetworks,
        samples: pd.DataFrame,
        unit: str,
        pose_configuration: bool,
    ) -> pd.DataFrame:
        """The predictions of ``samples`` by a table's networks.

        Parameters
        ----------
        table : TableNetworks
            The networks (fitted).
        samples : pandas.DataFrame
            Classified samples.
        unit : str
            Their unit (the tables' ``configuration``).
        pose_configuration : bool
            Also give each sample's own configuration (``pose_configuration``), where
            the units are blocks of them.

        Returns
        -------
        pandas.DataFrame
            :func:`prediction_frame` with the column of each contact-type network's
            source and, with its ensemble, the ensemble's column and spread
            (:func:`~prcontact.data.predictions.network_sources`).
        """
        inputs = SharedInputs(samples)
        p_chain = inputs.chain_probabilities(self.network(table, "chain"))
        frame = prediction_frame(samples, unit, p_chain)
        if pose_configuration:
            frame["pose_configuration"] = samples["configuration"].astype(str).to_numpy()
        for network, suffix in SEARCHED.items():
            if suffix is None:
                continue
            single, ensemble = network_sources(network)
            frame[single.column] = inputs.predict_proba(self.network(table, network))[:, 1]
            if network in table.ensembles:
                members = np.column_stack(
                    [inputs.predict_proba(self.model(m))[:, 1] for m in table.ensembles[network]]
                )
                frame[ensemble.column] = members.mean(axis=1)
                frame[ensemble.spread] = members.std(axis=1)
        return frame
