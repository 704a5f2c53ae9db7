# The MLflow experiments, one per study. Not a tracking profile (never `tracking=studies`): read
# by tactilegcn.tracking.store. `tactilegcn restore-runs` creates them in this order, so a fresh
# store gets the same experiment ids every time (1, 2, ... as listed; 0 is MLflow's Default).
#   experiment:  its name in MLflow
#   stages:      the DVC stages whose runs belong to it (tactilegcn.tracking.store.study_of_stage)
#   archives:    the runs.json.gz it restores: folders under pipeline.results_dir (fnmatch
#                patterns); a nested run stays with its parent, an archive no study names goes
#                to tracking.experiment
#   description: the experiment's description in the UI (mlflow.note.content, Markdown)
studies:
  - experiment: tactilegcn-sweeps
    stages: [sweep_depth, sweep_connectivity, sweep_gin_connectivity]
    archives: [sweep_depth, sweep_connectivity, sweep_gin_connectivity]
    description: >-
      The paper's two figures at the laptop budget (train=laptop): depth 1..10 at k = 0
      (`depth`), k in {0, 1, 3, ..., 23} at the best depth (`connectivity`), and the same k
      list for GIN (`gin_connectivity`). One parent run per sweep with its overrides as params
      and its best configuration as `best/...` metrics; each configuration (`depth{D}-k{K}`)
      is a nested run of cross-validation: `val/acc_final`, `val/acc_best_epoch`, curves
      `val/acc`, `train/loss`.
  - experiment: tactilegcn-paper-budget
    stages: [paper_budget, paper_protocol]
    archives: [paper_budget/depth*, paper_protocol/ours]
    description: >-
      Both figures again at the paper's budget (train=paper: 10 rounds x 5 folds, 512 epochs),
      one configuration per run, named `depth{D}-k{K}`, with its configuration run nested under
      it; `depth5-k0` is the paper_protocol stage's run with this recipe.
  - experiment: tactilegcn-authors-protocol
    stages: [authors_protocol, paper_budget, paper_protocol]  # the last two: their authors' runs
    archives: [paper_budget/authors/*, paper_protocol/authors, authors_protocol]
    description: >-
      The authors' own training protocol (train=authors: batch 1, raw readings, their code's
      settings) at the paper's budget: configurations named `depth{D}-k{K}`, and the protocol
      stages' recipe trials (`paper_protocol_authors`, `authors_partial`) with their
      configuration runs nested.
  - experiment: tactilegcn-recipe-search
    stages: [recipe_search]
    archives: [recipe_search/*]
    description: >-
      The recipe search (one sweep per search step, `recipe_search_<step>`): several training
      recipes per configuration, scored on validation folds only; each trial a nested run.
  - experiment: tactilegcn-baselines
    stages: [baselines]
    archives: [baselines]
    description: >-
      Classical models (logistic regression, SVM, random forest, gradient boosting, MLP) and the
      graph model families (GCN, GIN, GraphSAGE, ChebConv, residual GCN, tactile CNN) on the
      GCN's folds and seeds: one run per method, nested under the stage's run `baselines`.
  - experiment: tactilegcn-generalization
    stages: [generalization]
    archives: [generalization]
    description: >-
      Models trained on all training grasps and scored on the three test files
      (`test/<file>/...`): the reproduction GCN, the champion GCN and the across-families
      champion, registered as `tactilegcn-stability@champion`.
