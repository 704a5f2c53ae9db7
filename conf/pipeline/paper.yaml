# What the DVC pipeline runs (dvc.yaml reads these through params.yaml). Lists use train.py's
# sweep syntax: `a..b` is an inclusive range, commas separate values.
depth_sweep:             # the paper's depth/width figure
  depths: "1..10"
  k: 0
connectivity_sweep:      # the paper's connectivity figure, at the paper's chosen network
  ks: "0,1,3,5,7,9,11,13,15,17,19,21,23"
  depth: 5
generalization:          # trained on all training grasps, scored on the three test sets
  depth: 5
  k: 0
  register_model: true   # log the ensemble as an MLflow model, registered tactilegcn-stability@champion
# Sweep stages copy configurations that already FINISHED with the same config, code and data
# (sweep.reuse) instead of training them again; `dvc exp run -S pipeline.reuse=false` retrains.
reuse: true
results_dir: results     # small metrics/points files per stage (dvc metrics / plots)
report_dir: reports
# The sweep stages run their configurations in parallel with Hydra's joblib launcher: `jobs`
# processes of `threads_per_job` torch threads each (keep jobs x threads <= cores). On 2 cores,
# 2 x 1 trains ~1.4x faster than 1 x 2 (tiny matmuls scale badly over threads) and gives the same
# numbers. On a GPU use jobs: 1, threads_per_job: 0 (torch's default).
jobs: 2
threads_per_job: 1
# Baselines stage (tactilegcn.evaluation.baselines): classical models on the 72 readings, the GCN and two
# graph ablations; hyper-parameters and scaling chosen by grouped CV on training objects only.
baselines:
  methods: [logreg, svm_rbf, random_forest, hist_gb, mlp, gcn_no_edges, gcn_complete, gcn]
  scalings: [zscore, per_grasp]   # crossed with each method's grid (tactilegcn.evaluation.classical.GRIDS)
  selection_seed: 1000            # grouped folds for the choice; never the reported folds
  rounds: 1                       # reported CV: rounds x train.folds, random and grouped
  gcn_depth: 5
  bootstrap: 2000                 # resamples for the test sets' 95 % intervals
  cross_orientation: [logreg, random_forest, gcn]   # train on two orientations, test the third
