# Embedded MLflow store in the project: nothing to start. MLFLOW_TRACKING_URI overrides `uri`.
uri: sqlite:///mlflow.db
experiment: tactilegcn
artifact_root: mlruns
# per-fold curves as the artifact fold_curves.csv (member, round, fold, epoch, val_acc,
# train_loss) besides the fold-mean metrics val/acc and train/loss
log_fold_curves: true
# Against an mlflow server (tracking=server, or MLFLOW_TRACKING_URI=http://...): MLflow's HTTP
# retries per request, backoff factor and timeout (its own defaults, 7 and 2, wait ~4 min on a
# dead server). MLFLOW_HTTP_REQUEST_MAX_RETRIES / _BACKOFF_FACTOR / _TIMEOUT, if set, win.
http_retries: 3
http_backoff_factor: 1
http_timeout_s: 30
