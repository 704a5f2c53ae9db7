# Pipeline stages. Each stage runs its module in pipeline/ (a thin entry point over the library in
# src/tactilegcn/) or train.py, and reads params.yaml
# (conf/ composed; `tactilegcn export-params` regenerates it). Paths and sweep lists come from
# params.yaml through DVC's ${...} templating.
stages:
  download:
    # Only the checksums (data.files) define the data; the source URL is transport and is not a
    # dependency, so TACTILEGCN_DATA_URL or a changed mirror never reruns anything.
    cmd: python -m pipeline.download
    deps:
      - pipeline/__init__.py
      - pipeline/download.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/download.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/files.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/runtime.py
    params:
      - data.files
      - data.raw_dir
    outs:
      - ${data.raw_dir}

  graphs:
    cmd: python -m pipeline.graphs
    deps:
      - pipeline/__init__.py
      - pipeline/graphs.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/files.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/data/resources
      - ${data.raw_dir}
    params:
      - data.files
      - graph.manual_symmetric
      - graph.knn_axes
      - graph.cache_ks
      - graph.root
    outs:
      - ${graph.root}

  # The two sweeps are Hydra multiruns of train.py, pointed at params.yaml so that
  # `dvc exp run -S ...` reaches them; a sweep run by hand (on conf/) logs identical runs.
  sweep_depth:
    cmd: >-
      python train.py --config-path . --config-name params -m
      model.depth=${pipeline.depth_sweep.depths} graph.k=${pipeline.depth_sweep.k}
      hydra/launcher=joblib hydra.launcher.n_jobs=${pipeline.jobs}
      train.threads=${pipeline.threads_per_job}
      sweep.name=depth sweep.summary=${pipeline.results_dir}/sweep_depth
      tracking.experiment=tactilegcn-sweeps
      sweep.reuse=${pipeline.reuse}
    deps:
      - ${graph.root}
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/dense.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
    params:
      - pipeline.depth_sweep
      - pipeline.reuse
      - pipeline.jobs
      - pipeline.threads_per_job
      - model
      - train
      - tracking.experiment
    metrics:  # the headline numbers; every detail (run ids, strings, per point) in metrics.json
      - ${pipeline.results_dir}/sweep_depth/headline.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/sweep_depth/metrics.json:
          cache: false
      - ${pipeline.results_dir}/sweep_depth/points.csv:
          cache: false
      # the sweep's MLflow runs, restorable into a fresh clone's store (tactilegcn restore-runs)
      - ${pipeline.results_dir}/sweep_depth/runs.json.gz:
          cache: false

  sweep_connectivity:
    cmd: >-
      python train.py --config-path . --config-name params -m
      graph.k=${pipeline.connectivity_sweep.ks} model.depth=${pipeline.connectivity_sweep.depth}
      hydra/launcher=joblib hydra.launcher.n_jobs=${pipeline.jobs}
      train.threads=${pipeline.threads_per_job}
      sweep.name=connectivity sweep.summary=${pipeline.results_dir}/sweep_connectivity
      tracking.experiment=tactilegcn-sweeps
      sweep.reuse=${pipeline.reuse}
    deps:
      - ${graph.root}
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/dense.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
    params:
      - pipeline.connectivity_sweep
      - pipeline.reuse
      - pipeline.jobs
      - pipeline.threads_per_job
      - model
      - train
      - tracking.experiment
    metrics:  # the headline numbers; every detail (run ids, strings, per point) in metrics.json
      - ${pipeline.results_dir}/sweep_connectivity/headline.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/sweep_connectivity/metrics.json:
          cache: false
      - ${pipeline.results_dir}/sweep_connectivity/points.csv:
          cache: false
      # the sweep's MLflow runs, restorable into a fresh clone's store (tactilegcn restore-runs)
      - ${pipeline.results_dir}/sweep_connectivity/runs.json.gz:
          cache: false

  # GIN beside the GCN's connectivity sweep: the model section is `models.gin` (what
  # conf/model/gin.yaml composes to), so `python train.py -m model=gin graph.k=...` on conf/ logs
  # the same runs.
  sweep_gin_connectivity:
    cmd: >-
      python train.py --config-path . --config-name params -m
      'model=\${models.gin}' graph.k=${pipeline.gin_connectivity_sweep.ks}
      hydra/launcher=joblib hydra.launcher.n_jobs=${pipeline.jobs}
      train.threads=${pipeline.threads_per_job}
      sweep.name=gin_connectivity sweep.summary=${pipeline.results_dir}/sweep_gin_connectivity
      tracking.experiment=tactilegcn-sweeps
      sweep.reuse=${pipeline.reuse}
    deps:
      - ${graph.root}
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/dense.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/gin.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
    params:
      - pipeline.gin_connectivity_sweep
      - pipeline.reuse
      - pipeline.jobs
      - pipeline.threads_per_job
      - models.gin
      - train
      - tracking.experiment
    metrics:
      - ${pipeline.results_dir}/sweep_gin_connectivity/headline.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/sweep_gin_connectivity/metrics.json:
          cache: false
      - ${pipeline.results_dir}/sweep_gin_connectivity/points.csv:
          cache: false
      - ${pipeline.results_dir}/sweep_gin_connectivity/runs.json.gz:
          cache: false

  generalization:
    cmd: python -m pipeline.generalization
    deps:
      - pipeline/__init__.py
      - pipeline/generalization.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/evaluation/__init__.py
      - src/tactilegcn/evaluation/adaptation.py
      - src/tactilegcn/evaluation/baseline_data.py
      - src/tactilegcn/evaluation/calibration.py
      - src/tactilegcn/evaluation/champion.py
      - src/tactilegcn/evaluation/classical.py
      - src/tactilegcn/evaluation/comparison.py
      - src/tactilegcn/evaluation/families.py
      - src/tactilegcn/evaluation/family_champion.py
      - src/tactilegcn/evaluation/generalization.py
      - src/tactilegcn/evaluation/preregistration.py
      - src/tactilegcn/evaluation/scoring.py
      - src/tactilegcn/evaluation/stats.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/dense.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/adaptation.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - src/tactilegcn/data/resources
      - ${graph.root}
    params:
      - pipeline.generalization
      - model
      - train
      - tracking.experiment
    metrics:  # the headline numbers; every detail (run ids, strings, per point) in metrics.json
      - ${pipeline.results_dir}/generalization/headline.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/generalization/metrics.json:
          cache: false
      - ${pipeline.results_dir}/generalization/runs.json.gz:
          cache: false
      # per test grasp: the champion's ensemble p_slip and the reproduction GCN's
      - ${pipeline.results_dir}/generalization/test_predictions.csv:
          cache: false
      # test accuracy against the number of unlabeled grasps calibrating a session
      - ${pipeline.results_dir}/generalization/calibration_size.csv:
          cache: false
      # the same on held-out training files (leave-one-session-out): size and class mix
      - ${pipeline.results_dir}/generalization/calibration_loso.csv:
          cache: false

  # Classical models, the GCN and two graph ablations on the same folds, under every scaling;
  # hyper-parameters chosen by object-grouped CV on the training objects, the scaling by
  # leave-one-session-out CV (tactilegcn.evaluation.baselines).
  baselines:
    cmd: python -m pipeline.baselines
    deps:
      - pipeline/__init__.py
      - pipeline/baselines.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/data/tactile_image.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/evaluation/__init__.py
      - src/tactilegcn/evaluation/baseline_data.py
      - src/tactilegcn/evaluation/baselines.py
      - src/tactilegcn/evaluation/classical.py
      - src/tactilegcn/evaluation/gcn_baselines.py
      - src/tactilegcn/evaluation/scoring.py
      - src/tactilegcn/evaluation/stats.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/cheb.py
      - src/tactilegcn/models/dense.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/gin.py
      - src/tactilegcn/models/resgcn.py
      - src/tactilegcn/models/sage.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/models/tactile_cnn.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - src/tactilegcn/data/resources
      - ${graph.root}
    params:
      - pipeline.baselines
      - pipeline.jobs
      - model
      - models
      - train
      - tracking.experiment
    metrics:  # the headline numbers; every detail (run ids, strings, per point) in metrics.json
      - ${pipeline.results_dir}/baselines/headline.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/baselines/metrics.json:
          cache: false
      - ${pipeline.results_dir}/baselines/runs.json:
          cache: false
      - ${pipeline.results_dir}/baselines/runs.json.gz:
          cache: false
      # per test grasp: each method's prediction (and slip probability where it has one)
      - ${pipeline.results_dir}/baselines/test_predictions.csv:
          cache: false
      # per training grasp: each method's out-of-fold prediction in object-grouped CV
      - ${pipeline.results_dir}/baselines/cv_grouped_predictions.csv:
          cache: false

  # The two long measurements below are frozen: `dvc repro` (also -f) never reruns them, the
  # report renders their committed results (results/recipe_search, results/authors_protocol:
  # written from their MLflow runs when they ran). To rerun one:
  #   dvc unfreeze recipe_search && dvc repro recipe_search && dvc freeze recipe_search
  # The training-recipe search (174 runs, 183 min of training, ~1.6 h on a 2-core CPU with two
  # parallel jobs): stage A's grid at three probes (A: depth 5 and 10 at k = 0, A23: depth 5 at
  # k = 23), then stages B (+ B23) and B1 (+ B1_23) around the winner of A and A23
  # (conf/experiment/recipe_search_*.yaml). It runs on conf/ (not params.yaml) and states every
  # value it uses, so profile changes never touch it.
  recipe_search:
    frozen: true
    cmd:
      - python train.py -m +experiment=recipe_search_a
      - python train.py -m +experiment=recipe_search_a23
      - >-
        python train.py -m +experiment=recipe_search_b
        $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23
        --keys scaling lr init lr_schedule)
      - >-
        python train.py -m +experiment=recipe_search_b23
        $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23
        --keys scaling lr init lr_schedule)
      - >-
        python train.py -m +experiment=recipe_search_b1
        $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23
        --keys scaling init lr_schedule)
      - >-
        python train.py -m +experiment=recipe_search_b1_23
        $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23
        --keys scaling init lr_schedule)
    deps:
      - ${graph.root}
      - src/tactilegcn/__init__.py
      - src/tactilegcn/cli.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/compose.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/predict.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
      - conf/experiment/_recipe_protocol.yaml
      - conf/experiment/recipe_search_a.yaml
      - conf/experiment/recipe_search_a23.yaml
      - conf/experiment/recipe_search_b.yaml
      - conf/experiment/recipe_search_b23.yaml
      - conf/experiment/recipe_search_b1.yaml
      - conf/experiment/recipe_search_b1_23.yaml
    outs:
      - ${pipeline.results_dir}/recipe_search:
          cache: false

  # The authors' own protocol (batch size 1, raw readings, ...), cut to ~15 min on a 2-core CPU
  # (128 epochs, 1 x 5 folds, depth 5, k = 0)
  # (conf/experiment/authors_partial.yaml); the full one is `python train.py train=authors`.
  authors_protocol:
    frozen: true
    cmd: python train.py -m +experiment=authors_partial
    deps:
      - ${graph.root}
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
      - conf/train/authors.yaml
      - conf/experiment/authors_partial.yaml
    outs:
      - ${pipeline.results_dir}/authors_protocol:
          cache: false

  # The paper's protocol run in full at its headline point, depth 5, k = 0
  # (conf/experiment/paper_protocol_*.yaml): our recipe with the paper's budget (train=paper:
  # 10 x 5 folds, 512 epochs, ~20 min on a 2-core CPU) and the authors' protocol at its 512 epochs
  # (batch size 1, 1 x 5 folds, ~50 min: their code's lr 1e-4 on raw readings beside the paper's
  # lr 0.01 with their min-max flag); then the summary and the test-epoch diagnostic of the
  # generalization models (src/tactilegcn/evaluation/paper_protocol.py). To rerun:
  #   dvc unfreeze paper_protocol && dvc repro paper_protocol && dvc freeze paper_protocol
  paper_protocol:
    frozen: true
    cmd:
      - python train.py -m +experiment=paper_protocol_authors
      - python train.py -m +experiment=paper_protocol_ours
      - python -m pipeline.paper_protocol
    deps:
      - ${graph.root}
      - ${pipeline.results_dir}/generalization/metrics.json
      - pipeline/__init__.py
      - pipeline/paper_protocol.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/evaluation/__init__.py
      - src/tactilegcn/evaluation/epoch_selection.py
      - src/tactilegcn/evaluation/paper_protocol.py
      - src/tactilegcn/evaluation/selection_stats.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
      - conf/train/base.yaml
      - conf/train/paper.yaml
      - conf/train/authors.yaml
      - conf/authors_setting/code.yaml
      - conf/authors_setting/paper.yaml
      - conf/experiment/paper_protocol_authors.yaml
      - conf/experiment/paper_protocol_ours.yaml
    outs:
      - ${pipeline.results_dir}/paper_protocol:
          cache: false

  # The paper's two figures at the paper's budget (train=paper: 10 x 5 folds, 512 epochs): every
  # point of pipeline.paper_budget.points is a resumable unit, trained (one Hydra multirun each,
  # conf/experiment/paper_budget.yaml) only while its results/paper_budget/<point>/ is missing,
  # so each can be committed as it lands. Frozen: hours of CPU, minutes on a GPU. To run what
  # is missing: `python -m pipeline.paper_budget`, then `dvc commit paper_budget`.
  paper_budget:
    frozen: true
    cmd: python -m pipeline.paper_budget
    deps:
      - ${graph.root}
      - ${pipeline.results_dir}/paper_protocol/ours
      - pipeline/__init__.py
      - pipeline/paper_budget.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/closure.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/checks.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/command_line.py
      - src/tactilegcn/config/compose.py
      - src/tactilegcn/config/overrides.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/evaluation/__init__.py
      - src/tactilegcn/evaluation/paper_budget.py
      - src/tactilegcn/evaluation/repeated.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/configuration.py
      - src/tactilegcn/experiments/identity.py
      - src/tactilegcn/experiments/stacked_results.py
      - src/tactilegcn/experiments/sweep.py
      - src/tactilegcn/experiments/sweep_parent.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/models/__init__.py
      - src/tactilegcn/models/backward.py
      - src/tactilegcn/models/ensemble.py
      - src/tactilegcn/models/gcn.py
      - src/tactilegcn/models/stack.py
      - src/tactilegcn/models/stacked_gcn.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/archive.py
      - src/tactilegcn/tracking/curves.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/mlflow_internals.py
      - src/tactilegcn/tracking/payloads.py
      - src/tactilegcn/tracking/provenance.py
      - src/tactilegcn/tracking/quiet.py
      - src/tactilegcn/tracking/readings.py
      - src/tactilegcn/tracking/registry.py
      - src/tactilegcn/tracking/restore.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/serving.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/augment.py
      - src/tactilegcn/training/batches.py
      - src/tactilegcn/training/checkpoints.py
      - src/tactilegcn/training/collapse.py
      - src/tactilegcn/training/cv.py
      - src/tactilegcn/training/folds.py
      - src/tactilegcn/training/loop.py
      - src/tactilegcn/training/members.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/training/scaling.py
      - src/tactilegcn/training/state.py
      - train.py
      - src/tactilegcn/data/resources
      - conf/train/base.yaml
      - conf/train/paper.yaml
      - conf/experiment/paper_budget.yaml
      - conf/experiment/paper_budget_authors.yaml
      - conf/train/authors.yaml
      - conf/authors_setting/code.yaml
    outs:
      - ${pipeline.results_dir}/paper_budget:
          cache: false

  report:
    cmd: python -m pipeline.report
    deps:
      - pipeline/__init__.py
      - pipeline/report.py
      - src/tactilegcn/__init__.py
      - src/tactilegcn/config/__init__.py
      - src/tactilegcn/config/choices.py
      - src/tactilegcn/config/views.py
      - src/tactilegcn/data/__init__.py
      - src/tactilegcn/data/drift.py
      - src/tactilegcn/data/graphs.py
      - src/tactilegcn/data/schema.py
      - src/tactilegcn/data/sensor.py
      - src/tactilegcn/errors.py
      - src/tactilegcn/evaluation/__init__.py
      - src/tactilegcn/evaluation/comparison.py
      - src/tactilegcn/evaluation/repeated.py
      - src/tactilegcn/evaluation/selection_stats.py
      - src/tactilegcn/evaluation/stats.py
      - src/tactilegcn/evaluation/sweep_analysis.py
      - src/tactilegcn/experiments/__init__.py
      - src/tactilegcn/experiments/trials.py
      - src/tactilegcn/files.py
      - src/tactilegcn/report/__init__.py
      - src/tactilegcn/report/authors_gap.py
      - src/tactilegcn/report/build.py
      - src/tactilegcn/report/collect.py
      - src/tactilegcn/report/figures_baselines.py
      - src/tactilegcn/report/figures_calibration.py
      - src/tactilegcn/report/figures_common.py
      - src/tactilegcn/report/figures_curves.py
      - src/tactilegcn/report/figures_graphs.py
      - src/tactilegcn/report/figures_results.py
      - src/tactilegcn/report/figures_test.py
      - src/tactilegcn/report/frames.py
      - src/tactilegcn/report/frozen.py
      - src/tactilegcn/report/inputs.py
      - src/tactilegcn/report/paper.py
      - src/tactilegcn/report/provenance.py
      - src/tactilegcn/report/section.py
      - src/tactilegcn/report/sections/__init__.py
      - src/tactilegcn/report/sections/champion.py
      - src/tactilegcn/report/sections/connectivity.py
      - src/tactilegcn/report/sections/data.py
      - src/tactilegcn/report/sections/depth.py
      - src/tactilegcn/report/sections/differences.py
      - src/tactilegcn/report/sections/epoch_selection.py
      - src/tactilegcn/report/sections/families.py
      - src/tactilegcn/report/sections/glossary.py
      - src/tactilegcn/report/sections/models.py
      - src/tactilegcn/report/sections/new_session.py
      - src/tactilegcn/report/sections/protocol.py
      - src/tactilegcn/report/sections/recipe.py
      - src/tactilegcn/report/sections/session.py
      - src/tactilegcn/report/sections/summary.py
      - src/tactilegcn/report/sections/test_table.py
      - src/tactilegcn/report/sections/test_use.py
      - src/tactilegcn/report/sections/validation.py
      - src/tactilegcn/report/sweep_data.py
      - src/tactilegcn/report/tables.py
      - src/tactilegcn/report/test_history.py
      - src/tactilegcn/runner.py
      - src/tactilegcn/stages.py
      - src/tactilegcn/tracking/__init__.py
      - src/tactilegcn/tracking/headlines.py
      - src/tactilegcn/tracking/runs.py
      - src/tactilegcn/tracking/store.py
      - src/tactilegcn/tracking/summaries.py
      - src/tactilegcn/training/__init__.py
      - src/tactilegcn/training/runtime.py
      - src/tactilegcn/data/resources
      - ${data.raw_dir}
      - ${pipeline.results_dir}/sweep_depth/metrics.json
      - ${pipeline.results_dir}/sweep_connectivity/metrics.json
      - ${pipeline.results_dir}/sweep_gin_connectivity/metrics.json
      - ${pipeline.results_dir}/generalization/metrics.json
      - ${pipeline.results_dir}/generalization/test_predictions.csv
      - ${pipeline.results_dir}/generalization/calibration_size.csv
      - ${pipeline.results_dir}/generalization/calibration_loso.csv
      - ${pipeline.results_dir}/baselines/runs.json
      - ${pipeline.results_dir}/baselines/test_predictions.csv
      - ${pipeline.results_dir}/baselines/cv_grouped_predictions.csv
      - ${pipeline.results_dir}/recipe_search
      - ${pipeline.results_dir}/authors_protocol
      - ${pipeline.results_dir}/paper_protocol
      - ${pipeline.results_dir}/paper_budget
    params:
      - pipeline.report_dir
      - pipeline.statistics
      - tracking.experiment
    # generated but committed (cache: false): reports/ is browsable on the forge
    outs:
      - ${pipeline.report_dir}/README.md:
          cache: false
      - ${pipeline.report_dir}/tables:
          cache: false
      - ${pipeline.report_dir}/figures:
          cache: false
      - ${pipeline.report_dir}/metrics.json:
          cache: false
    metrics:  # the headline numbers; reports/metrics.json has the strings and details too
      - ${pipeline.report_dir}/headline.json:
          cache: false

# `dvc plots show` draws both sweep curves (paths as in pipeline.results_dir).
plots:
  # vega/templates/sweep_lines.json: the points as lines, one colour per series with its whole
  # name in the legend (DVC's linear template smooths, colours by revision only, cuts labels)
  - Validation accuracy vs network depth (GCN, k = 0):
      template: vega/templates/sweep_lines.json
      x: depth
      y:
        results/sweep_depth/points.csv: [acc_best_epoch, acc_final]
      x_label: Network depth [layers]
      y_label: Validation accuracy
  - Validation accuracy vs connectivity (GCN and GIN):
      template: vega/templates/sweep_lines.json
      x: k
      y:
        results/sweep_connectivity/points.csv: [acc_best_epoch, acc_final]
        results/sweep_gin_connectivity/points.csv: [acc_final]
      x_label: Connectivity [k]
      y_label: Validation accuracy
