"""Training: folds, scaling, collapse, batches, the stacked loop, checkpoints, the CV trainer."""
