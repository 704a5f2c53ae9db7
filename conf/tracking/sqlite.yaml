# Embedded MLflow store in the project: nothing to start. MLFLOW_TRACKING_URI overrides `uri`.
uri: sqlite:///mlflow.db
experiment: tactilegcn
artifact_root: mlruns
# per-fold curves as the artifact fold_curves.csv (member, round, fold, epoch, val_acc,
# train_loss) besides the fold-mean metrics val/acc and train/loss
log_fold_curves: true
