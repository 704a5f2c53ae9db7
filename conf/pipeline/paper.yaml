# What the DVC pipeline runs (dvc.yaml reads these through params.yaml). Lists use train.py's
# sweep syntax: `a..b` is an inclusive range, commas separate values.
depth_sweep:             # the paper's depth/width figure
  depths: "1..10"
  k: 0
connectivity_sweep:      # the paper's connectivity figure, at the paper's chosen network
  ks: "0,1,3,5,7,9,11,13,15,17,19,21,23"
  depth: 5
# The over-smoothing question: GIN (conf/model/gin.yaml, which does not average its neighbours)
# over the same k and folds as the connectivity sweep's GCN, at GIN's config depth (the GCN's 5)
gin_connectivity_sweep:
  ks: "0,1,5,11,23"
generalization:          # trained on all training grasps, scored on the three test sets
  depth: 5
  k: 0                   # the reproduction GCN's graph (the paper's hand-made one); its scaling: train.scaling
  seeds: 5               # models per GCN (one per seed), scored alone and as their ensemble
  bootstrap: 2000        # resamples of the 10 physical test objects (all their grasps) for 95 % intervals
  # The champion: the recipe among these with the best leave-one-session-out validation
  # (train on two training files, validate on the third), never the test sets
  candidates:
    scaling: [zscore, per_grasp, per_session, per_session_grasp]
    augment: [none, noise]      # train.augment: the authors' noise (each batch clean + noisy)
    k: [0, 1]
    epochs_share: [0.25, 1.0]   # of train.epochs (laptop: 16 and 64), rounded
  selection_rounds: 1    # repeats of the 3 session folds (models differ by initialisation only)
  calibration_sizes: [10, 25, 50, 100, all]   # unlabeled grasps calibrating a test session
  calibration_draws: 10  # random draws per size
  # How a new session's calibration holds up, measured on the training files alone (each held
  # out in turn as the new session; tactilegcn.evaluation.calibration): accuracy against the
  # number of calibration grasps and against their share of slips, for the champion's recipe, its
  # median/MAD twin and a classical model. It sets the registered model's minimum calibration
  # and whether it calibrates by mean/SD or median/MAD.
  calibration_study:
    sizes: [5, 10, 15, 20, 30, 50, 100, all]
    draws: 10
    mix_size: 50
    mix_fractions: [0.1, 0.3, 0.5, 0.7, 0.9]
    tolerance: 0.01      # the minimum: the smallest size from which on accuracy is within this of all
    # the classical model with the best leave-one-session-out accuracy in the baselines stage
    # (hist_gb, per_session_grasp; max_leaf_nodes at scikit-learn's default)
    classical: {method: hist_gb, params: {max_leaf_nodes: 31}, scaling: per_session_grasp, trees: 200}
  # The champion across families (tactilegcn.evaluation.families), fixed before any test number
  # is computed: each member alone and each ensemble listed (the mean of its members' slip
  # probabilities), all validated leave-one-session-out on the same three folds. Network members
  # train with the GCN recipe chosen above; classical members with the scaling and
  # hyper-parameters the baselines stage chose for them on the training files (grouped CV for
  # the hyper-parameters, session CV for the scaling). The rule: the highest mean accuracy over
  # the held-out files; within tie_margin of it, the simplest candidate (fewest members, then
  # members listed earlier). The winner is the registered model, whatever its family.
  champion:
    members:             # simplest first
      - {name: logreg, classical: logreg, params: {C: 0.01}, scaling: per_session}
      - {name: svm_rbf, classical: svm_rbf, params: {C: 1.0}, scaling: per_session}
      - {name: random_forest, classical: random_forest, params: {min_samples_leaf: 1}, scaling: per_session_grasp}
      - {name: hist_gb, classical: hist_gb, params: {max_leaf_nodes: 31}, scaling: per_session_grasp}
      - {name: gcn, family: gcn}               # the GCN champion's recipe and statistic
      - {name: tactile_cnn, family: tactile_cnn}   # the same recipe, on the tactile image
    ensembles:
      - [svm_rbf, hist_gb]
      - [random_forest, hist_gb]
      - [svm_rbf, random_forest, hist_gb]
      - [hist_gb, gcn]
      - [svm_rbf, hist_gb, gcn]
      - [gcn, tactile_cnn]
      - [svm_rbf, random_forest, hist_gb, gcn, tactile_cnn]
    tie_margin: 0.005    # a near-tie: within half a point of the best
    trees: 200           # random_forest's trees, hist_gb's boosting iterations
  register_model: true   # log the champion's ensemble as an MLflow model, tactilegcn-stability@champion
  # Unsupervised domain adaptation to a new session (tactilegcn.evaluation.adaptation): every
  # scaling x family x method, validated leave-one-session-out (the held-out training file's
  # readings unlabeled as the target) and scored on each test file with its readings as the target
  adaptation:
    families: [gcn, gin]   # gcn: `model` at generalization.depth; others: models.<name>; [] for none
    methods: [none, coral, dann, adabn, tent]   # adabn, tent: families with batch norm only
    scalings: [per_grasp, per_session_grasp]    # without and with per-session calibration
    k: 1                   # the graph: the champion candidates' best k under session CV
    epochs_share: 0.25     # of train.epochs (laptop: 16), rounded, at least 1
    seeds: 1               # members per candidate and new session (their mean slip probability)
    coral_weight: 1.0      # Deep CORAL's loss weight (the paper's choice of 1)
    dann_weight: 1.0       # DANN's largest gradient-reversal coefficient (the paper's schedule to 1)
    tent_epochs: 1         # TENT's passes over the new session's readings
    tent_lr: 0.001         # TENT's Adam learning rate (the paper's 1e-3)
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
# Baselines stage (tactilegcn.evaluation.baselines): classical models on the 72 readings, the GCN and
# two graph ablations, each under every scaling below; a classical method's hyper-parameters are
# chosen per scaling by grouped CV on training objects, its scaling by leave-one-session-out CV.
# The model families (gin ... tactile_cnn: `models.<name>`, conf/model/<name>.yaml) train like the
# GCN on the hand-made graph, at their config's depth, with the same recipe, folds and seeds.
baselines:
  methods: [logreg, svm_rbf, random_forest, hist_gb, mlp, gcn_no_edges, gcn_complete, gcn, gin, sage, cheb, resgcn, tactile_cnn]
  scalings: [zscore, per_grasp, per_session, per_session_grasp]   # each crossed with each method's grid (classical.GRIDS)
  # The families choose among the two per-session scalings only: every method of the last run
  # chose one of them by session CV (zscore and per_grasp never won), and all four would cost the
  # families about 60 % more CPU time (42 fold-models each instead of 26).
  family_scalings: [per_session, per_session_grasp]
  selection_seed: 1000            # grouped folds for the choice; never the reported folds
  rounds: 1                       # reported CV: rounds x train.folds, random and grouped
  gcn_depth: 5
  seeds: 5                        # GCN test models per scaling (their ensemble is scored)
  cross_seeds: 2                  # GCN models per held-out orientation (cross_orientation)
  bootstrap: 2000                 # resamples of the 10 physical test objects for 95 % intervals
  cross_orientation: [logreg, random_forest, gcn]   # train on two orientations, test the third
  trees: 200                      # random_forest's trees, hist_gb's boosting iterations
# The paper's two figures at the paper's budget (conf/experiment/paper_budget.yaml): the frozen
# DVC stage paper_budget trains each published point not yet in results/paper_budget/, in the
# order they are listed (the depth figure first: it answers the peak question). depth5-k0 is not
# here: it is the paper_protocol stage's run (results/paper_protocol/ours), reused.
paper_budget:
  points:
    depth1-k0: {depth: 1, k: 0}
    depth2-k0: {depth: 2, k: 0}
    depth3-k0: {depth: 3, k: 0}
    depth4-k0: {depth: 4, k: 0}
    depth6-k0: {depth: 6, k: 0}
    depth7-k0: {depth: 7, k: 0}
    depth8-k0: {depth: 8, k: 0}
    depth9-k0: {depth: 9, k: 0}
    depth10-k0: {depth: 10, k: 0}
    depth5-k1: {depth: 5, k: 1}
    depth5-k3: {depth: 5, k: 3}
    depth5-k5: {depth: 5, k: 5}
    depth5-k7: {depth: 5, k: 7}
    depth5-k9: {depth: 5, k: 9}
    depth5-k11: {depth: 5, k: 11}
    depth5-k13: {depth: 5, k: 13}
    depth5-k15: {depth: 5, k: 15}
    depth5-k17: {depth: 5, k: 17}
    depth5-k19: {depth: 5, k: 19}
    depth5-k21: {depth: 5, k: 21}
    depth5-k23: {depth: 5, k: 23}
  # The authors' protocol (conf/experiment/paper_budget_authors.yaml: batch 1, raw readings,
  # lr 1e-4, 512 epochs, 1 x 5 folds) at the points furthest from the paper, fixed before they
  # ran: per figure the largest |best epoch - paper|, each point at the paper's budget where
  # done, else at the laptop budget (2026-12-21: depth 2, +0.045 at the paper's budget; k = 19,
  # +0.162 at the laptop's). Once a figure's points are all in, its furthest point then is added
  # (2026-12-22, the depth figure complete: depth 10, +0.058). depth5-k0 is the paper_protocol
  # stage's run (setting `code`).
  authors: [depth5-k0, depth2-k0, depth5-k19, depth10-k0]
  # the stage trains the points without a results folder (false: only summarise the done ones)
  train: true
# The report's statistics, fixed before the numbers they judge (reports/README.md)
statistics:
  equivalence_margin: 0.02  # "equivalent" only when two one-sided tests reject a difference of +-2 points
  paper_tolerance: 0.015    # a point "matches the paper" when within +-1.5 points of its value
  mlflow_ui: http://127.0.0.1:5000   # report links to runs point here (`mlflow ui`'s default address)
