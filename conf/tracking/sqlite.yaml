# Embedded MLflow store in the project: nothing to start. MLFLOW_TRACKING_URI overrides `uri`.
uri: sqlite:///mlflow.db
experiment: tactilegcn
artifact_root: mlruns
# per-fold curves (fold/r{round}_f{fold}/...) besides the fold means
log_fold_curves: true
