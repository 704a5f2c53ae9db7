"""Tracking: the MLflow store, runs and their identity, sweeps, archives, the MLflow model."""
