"""The seed paper's classifiers as scikit-learn pipelines, and their hyper-parameter grids.

Contact type (collision 0 / clamping 1) from ``F_ext_hat``; clamped chain (0, 1, 2) from
``F_ext_hat`` and the line of action's distances to the coupling points. Both are
standardised inputs into an ``MLPClassifier`` with tanh units trained by Adam.
"""

from __future__ import annotations

from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from prcontact.learn.features import ChainFeatures, ContactTypeFeatures, TimeCourseFeatures
from prcontact.robot.parameters import RobotParameters

# The paper's grid: L2 weight x 1-5 hidden layers x neurons per layer.
PAPER_ALPHAS = (0.0, 1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0)
PAPER_LAYERS = (1, 2, 3, 4, 5)
PAPER_NEURONS = (5, 10, 17, 25, 30)


def paper_grid() -> dict:
    """The full grid of the seed paper (8 x 25 = 200 points).

    Returns
    -------
    dict
        ``param_grid`` for ``GridSearchCV`` over a pipeline from this module.
    """
    return {
        "mlp__alpha": list(PAPER_ALPHAS),
        "mlp__hidden_layer_sizes": [(n,) * k for k in PAPER_LAYERS for n in PAPER_NEURONS],
    }


def small_grid() -> dict:
    """A 12-point subset of the paper's grid spanning its range (for the default run).

    Returns
    -------
    dict
        ``param_grid``: L2 weight 1e-4, 1e-2, 1 x (10), (30), (17, 17), (25, 25, 25).
    """
    return {
        "mlp__alpha": [1e-4, 1e-2, 1.0],
        "mlp__hidden_layer_sizes": [(10,), (30,), (17, 17), (25, 25, 25)],
    }


def _mlp(hidden: tuple[int, ...], alpha: float, random_state: int, max_iter: int) -> MLPClassifier:
    return MLPClassifier(
        hidden_layer_sizes=hidden,
        activation="tanh",
        solver="adam",
        alpha=alpha,
        max_iter=max_iter,
        early_stopping=True,  # a validation tenth stops training when it stops improving
        n_iter_no_change=15,
        random_state=random_state,
    )


def contact_type_classifier(
    hidden: tuple[int, ...] = (10,),
    alpha: float = 1e-3,
    random_state: int = 0,
    max_iter: int = 300,
    time_course: bool = False,
) -> Pipeline:
    """Collision (0) vs clamping (1) from ``F_ext_hat`` (the paper), or from ``F_ext_hat``
    and the rates of its time course (:class:`~prcontact.learn.features.TimeCourseFeatures`).

    Parameters
    ----------
    hidden : tuple of int
        Neurons per hidden layer.
    alpha : float
        L2 weight.
    random_state : int
        Seed of the initial weights and of the early-stopping split.
    max_iter : int
        Most Adam epochs.
    time_course : bool
        Use the time-course features instead of the paper's three inputs.

    Returns
    -------
    sklearn.pipeline.Pipeline
        ``features -> scaler -> mlp``.
    """
    return Pipeline(
        [
            ("features", TimeCourseFeatures() if time_course else ContactTypeFeatures()),
            ("scaler", StandardScaler()),
            ("mlp", _mlp(hidden, alpha, random_state, max_iter)),
        ]
    )


def chain_classifier(
    robot: RobotParameters,
    hidden: tuple[int, ...] = (17,),
    alpha: float = 1e-3,
    random_state: int = 0,
    max_iter: int = 300,
) -> Pipeline:
    """The clamped chain (0, 1, 2) from ``F_ext_hat`` and the line-of-action distances.

    Parameters
    ----------
    robot : RobotParameters
        The robot's model (for the coupling points).
    hidden : tuple of int
        Neurons per hidden layer.
    alpha : float
        L2 weight.
    random_state : int
        Seed.
    max_iter : int
        Most Adam epochs.

    Returns
    -------
    sklearn.pipeline.Pipeline
        ``features -> scaler -> mlp``.
    """
    return Pipeline(
        [
            ("features", ChainFeatures(robot)),
            ("scaler", StandardScaler()),
            ("mlp", _mlp(hidden, alpha, random_state, max_iter)),
        ]
    )
