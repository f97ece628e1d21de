"""Learning: features, the paper's classifiers, grouped grid search, model files."""
