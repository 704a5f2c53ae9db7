"""Tracking: the MLflow adapter only: the store, runs and their provenance, archive/restore,
the results files and curves a run holds, the served MLflow model. It never imports
:mod:`tactilegcn.experiments`, the orchestration built on it."""
