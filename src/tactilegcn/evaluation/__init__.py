"""Evaluation: test scoring and intervals, the generalization and baselines stages."""
