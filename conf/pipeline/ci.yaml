# The CI pipeline's comparison stages, smaller (scripts/ci-pipeline.sh composes
#   tactilegcn export-params train=ci pipeline=ci):
# every stage, method and family still runs end to end, on fewer sweep points, scalings,
# candidates, seeds, calibration draws and bootstrap resamples, so CI checks the mechanics in
# minutes (the classical models' grids are those of every profile, their tree ensembles smaller
# here). Nothing it produces is a result; the committed results come from the default
# (`pipeline=paper`).
defaults:
  - paper
  - _self_

# the sweeps' points: depth 5 and k = 0 and 1 in each (scripts/ci-pipeline.sh reruns depth 5,
# k = 0 by hand and changes the k list to 0,1,3: one new configuration, two reused; the report's
# connectivity claims compare k = 1 with k = 0), the GIN sweep's ks among the GCN's
depth_sweep:
  depths: "1..5"
connectivity_sweep:
  ks: "0,1,5"
gin_connectivity_sweep:
  ks: "0,1,5"

generalization:
  seeds: 2
  bootstrap: 200
  candidates:
    scaling: [zscore, per_session_grasp]
    augment: [none, noise]
    k: [1]
    epochs_share: [1.0]
  calibration_sizes: [10, all]
  calibration_draws: 2
  calibration_study:
    sizes: [5, 20, all]
    draws: 2
    mix_size: 20
    mix_fractions: [0.1, 0.9]
    tolerance: 1.0       # mechanics only: 1-epoch models need not reach the whole file's accuracy
    classical: {trees: 10}   # hist_gb's boosting iterations
  champion:
    members:             # one classical member, the GCN and the tactile CNN (every kind runs)
      - {name: logreg, classical: logreg, params: {C: 0.01}, scaling: per_session}
      - {name: hist_gb, classical: hist_gb, params: {max_leaf_nodes: 31}, scaling: per_session_grasp}
      - {name: gcn, family: gcn}
      - {name: tactile_cnn, family: tactile_cnn}
    ensembles:
      - [hist_gb, gcn]
      - [logreg, hist_gb, gcn, tactile_cnn]
    trees: 10
  adaptation:
    families: [gin]        # has batch norm: every method runs
    scalings: [per_session_grasp]
baselines:
  scalings: [zscore, per_session]
  family_scalings: [per_session]
  seeds: 2
  cross_seeds: 1
  bootstrap: 200
  cross_orientation: [logreg, gcn]   # one classical model and the network
  trees: 50    # a quarter of the ensembles' trees: random_forest took 95 of the check's ~640 s
