"""Learning: features, the paper's classifiers, grouped grid search over spatial blocks,
the ensembles and uncertainty, the held-out evaluation and its learning curve, model
files, the outcome model."""
