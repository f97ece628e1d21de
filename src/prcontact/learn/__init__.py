"""Learning: features, the paper's classifiers, grouped grid search over spatial blocks,
the ensembles and uncertainty, the held-out evaluation and its learning curve, model
files, the outcome model."""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: they need scikit-learn)
_PUBLIC = {
    # training and the held-out evaluation
    "TrainingConfig": "prcontact.learn.config",
    "SpatialBlocks": "prcontact.learn.blocks",
    "Evaluation": "prcontact.learn.evaluate",
    "leave_one_unit_out": "prcontact.learn.evaluate",
    "classified_samples": "prcontact.learn.units",
    # the classifiers and their inputs
    "contact_type_classifier": "prcontact.learn.classifiers",
    "chain_classifier": "prcontact.learn.classifiers",
    "paper_grid": "prcontact.learn.classifiers",
    "small_grid": "prcontact.learn.classifiers",
    "InputFeatures": "prcontact.learn.features",
    "add_time_course": "prcontact.learn.features",
    "pose_features": "prcontact.learn.features",
    "SearchPlan": "prcontact.learn.search",
    "SearchResult": "prcontact.learn.search",
    # model files, the outcome model, the feature ablation
    "export_model": "prcontact.learn.model_file",
    "save_model": "prcontact.learn.model_file",
    "fit_outcome_model": "prcontact.learn.outcome_model",
    "save_outcome_model": "prcontact.learn.outcome_model",
    "feature_ablation": "prcontact.learn.ablation",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
