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
results_dir: results     # small metrics/points files per stage (dvc metrics / plots)
report_dir: reports
# The sweep stages run their configurations in parallel with Hydra's joblib launcher: `jobs`
# processes of `threads_per_job` torch threads each (keep jobs x threads <= cores). On 2 cores,
# 2 x 1 trains ~1.4x faster than 1 x 2 (tiny matmuls scale badly over threads) and gives the same
# numbers. On a GPU use jobs: 1, threads_per_job: 0 (torch's default).
jobs: 2
threads_per_job: 1
