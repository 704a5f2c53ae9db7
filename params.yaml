# Generated from conf/ by `tactilegcn export-params`: edit conf/, then regenerate.
# This is what `dvc repro` reads; tests/test_config.py checks it equals conf/ composed.
data:
  base_url: https://raw.githubusercontent.com/3dperceptionlab/biotacsp-stability-set-v2/50245a427e522bbe476039b203a408767195e065
  raw_dir: data/raw
  mirrors: [../shared/biotacsp-stability-set-v2]
  retries: 4
  backoff_s: 1.0
  timeout_s: 60
  files:
  - name: bts3v2_palm_down.csv
    split: train
    orientation: palm_down
    rows: 1276
    stable: 667
    slip: 609
    objects: 41
    sha256: 7abe522411416909f6c71adc37eabc17d3ee62bed5073da1297757bea951715f
  - name: bts3v2_palm_side.csv
    split: train
    orientation: palm_side
    rows: 1273
    stable: 603
    slip: 670
    objects: 41
    sha256: 79d8ce7220317f9df4061a2b983eb62bdaae56e2b4428a69a7d3369de2457a87
  - name: bts3v2_palm_45.csv
    split: train
    orientation: palm_45
    rows: 2133
    stable: 1058
    slip: 1075
    objects: 41
    sha256: 6e94f40cd6d4e33fd53fb0a3179c948d0144b57d325d7e8761365d6c4c0ae4cb
  - name: bts3v2_palm_down_test.csv
    split: test
    orientation: palm_down
    rows: 316
    stable: 153
    slip: 163
    objects: 10
    sha256: e38555bc8381b7151b1d0c507141d35b06b02ec7efbdabaaa92007e205bf9c44
  - name: bts3v2_palm_side_test.csv
    split: test
    orientation: palm_side
    rows: 322
    stable: 157
    slip: 165
    objects: 10
    sha256: 763da1d8512f33d2cbe3d7444691fe689b5517b8ee29a30c92dad7d567e1c3ef
  - name: bts3v2_palm_45_test.csv
    split: test
    orientation: palm_45
    rows: 511
    stable: 250
    slip: 261
    objects: 10
    sha256: a9f42a68e6fee3153ae15833ba81180444e9cc46d238a7b191af2d7509b18678
graph:
  k: 0
  manual_symmetric: true
  knn_axes: [x, z]
  cache_ks: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23]
  root: data/graphs
model:
  _target_: tactilegcn.models.dense.DenseGCN
  depth: 5
  width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
  hidden_channels: 128
  head_activation: null
train:
  profile: laptop
  rounds: 2
  folds: 5
  epochs: 64
  cv: random
  batch_size: 64
  lr: 0.003
  lr_schedule: cosine
  warmup_epochs: 2
  grad_clip: null
  weight_decay: 0.0005
  init: kaiming
  scaling: zscore
  augment: none
  noise_counts: [287, 197, 236]
  seed: 0
  checkpoint_every: 16
  checkpoint_dir: checkpoints
  device: auto
  threads: 0
tracking:
  uri: sqlite:///mlflow.db
  experiment: tactilegcn
  artifact_root: mlruns
  log_fold_curves: true
  http_retries: 3
  http_backoff_factor: 1
  http_timeout_s: 30
pipeline:
  depth_sweep:
    depths: 1..10
    k: 0
  connectivity_sweep:
    ks: 0,1,3,5,7,9,11,13,15,17,19,21,23
    depth: 5
  gin_connectivity_sweep:
    ks: 0,1,5,11,23
  generalization:
    depth: 5
    k: 0
    seeds: 5
    bootstrap: 2000
    candidates:
      scaling: [zscore, per_grasp, per_session, per_session_grasp]
      augment: [none, noise]
      k: [0, 1]
      epochs_share: [0.25, 1.0]
    selection_rounds: 1
    calibration_sizes: [10, 25, 50, 100, all]
    calibration_draws: 10
    calibration_study:
      sizes: [5, 10, 15, 20, 30, 50, 100, all]
      draws: 10
      mix_size: 50
      mix_fractions: [0.1, 0.3, 0.5, 0.7, 0.9]
      tolerance: 0.01
      classical:
        method: hist_gb
        params:
          max_leaf_nodes: 31
        scaling: per_session_grasp
        trees: 200
    champion:
      members:
      - name: logreg
        classical: logreg
        params:
          C: 0.01
        scaling: per_session
      - name: svm_rbf
        classical: svm_rbf
        params:
          C: 1.0
        scaling: per_session
      - name: random_forest
        classical: random_forest
        params:
          min_samples_leaf: 1
        scaling: per_session_grasp
      - name: hist_gb
        classical: hist_gb
        params:
          max_leaf_nodes: 31
        scaling: per_session_grasp
      - name: gcn
        family: gcn
      - name: tactile_cnn
        family: tactile_cnn
      ensembles:
      - [svm_rbf, hist_gb]
      - [random_forest, hist_gb]
      - [svm_rbf, random_forest, hist_gb]
      - [hist_gb, gcn]
      - [svm_rbf, hist_gb, gcn]
      - [gcn, tactile_cnn]
      - [svm_rbf, random_forest, hist_gb, gcn, tactile_cnn]
      tie_margin: 0.005
      trees: 200
    register_model: true
    adaptation:
      families: [gcn, gin]
      methods: [none, coral, dann, adabn, tent]
      scalings: [per_grasp, per_session_grasp]
      k: 1
      epochs_share: 0.25
      seeds: 1
      coral_weight: 1.0
      dann_weight: 1.0
      tent_epochs: 1
      tent_lr: 0.001
  reuse: true
  results_dir: results
  report_dir: reports
  jobs: 2
  threads_per_job: 1
  baselines:
    methods: [logreg, svm_rbf, random_forest, hist_gb, mlp, gcn_no_edges, gcn_complete, gcn, gin, sage, cheb, resgcn, tactile_cnn]
    scalings: [zscore, per_grasp, per_session, per_session_grasp]
    family_scalings: [per_session, per_session_grasp]
    selection_seed: 1000
    rounds: 1
    gcn_depth: 5
    seeds: 5
    cross_seeds: 2
    bootstrap: 2000
    cross_orientation: [logreg, random_forest, gcn]
    trees: 200
  paper_budget:
    points:
      depth1-k0:
        depth: 1
        k: 0
      depth2-k0:
        depth: 2
        k: 0
      depth3-k0:
        depth: 3
        k: 0
      depth4-k0:
        depth: 4
        k: 0
      depth6-k0:
        depth: 6
        k: 0
      depth7-k0:
        depth: 7
        k: 0
      depth8-k0:
        depth: 8
        k: 0
      depth9-k0:
        depth: 9
        k: 0
      depth10-k0:
        depth: 10
        k: 0
      depth5-k1:
        depth: 5
        k: 1
      depth5-k3:
        depth: 5
        k: 3
      depth5-k5:
        depth: 5
        k: 5
      depth5-k7:
        depth: 5
        k: 7
      depth5-k9:
        depth: 5
        k: 9
      depth5-k11:
        depth: 5
        k: 11
      depth5-k13:
        depth: 5
        k: 13
      depth5-k15:
        depth: 5
        k: 15
      depth5-k17:
        depth: 5
        k: 17
      depth5-k19:
        depth: 5
        k: 19
      depth5-k21:
        depth: 5
        k: 21
      depth5-k23:
        depth: 5
        k: 23
    authors: [depth5-k0, depth2-k0, depth5-k19, depth10-k0]
    train: true
  statistics:
    equivalence_margin: 0.02
    paper_tolerance: 0.015
    mlflow_ui: http://127.0.0.1:5000
models:
  gin:
    _target_: tactilegcn.models.gin.GIN
    depth: 5
    width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
    hidden_channels: 128
    head_activation: null
    train_eps: true
    eps: 0.0
    batch_norm: true
  sage:
    _target_: tactilegcn.models.sage.GraphSAGE
    depth: 5
    width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
    hidden_channels: 128
    head_activation: null
  cheb:
    _target_: tactilegcn.models.cheb.ChebNet
    depth: 5
    width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
    hidden_channels: 128
    head_activation: null
    K: 3
  resgcn:
    _target_: tactilegcn.models.resgcn.ResGCN
    depth: 5
    width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
    hidden_channels: 128
    head_activation: null
  tactile_cnn:
    _target_: tactilegcn.models.tactile_cnn.TactileCNN
    depth: 1
    width_schedule: [16, 32, 64, 64]
    hidden_channels: 128
    head_activation: relu
    kernel_size: 3
    batch_norm: true
    fill: nearest
    height: 12
    width: 11
    flip: true
    rotate_deg: 10.0
sweep:
  name: null
  summary: null
  summary_format: points
  reuse: false
hydra:
  job:
    chdir: false
  run:
    dir: outputs/train
  sweep:
    dir: multirun
  callbacks:
    mlflow_sweep:
      _target_: tactilegcn.experiments.sweep.MlflowSweepCallback
