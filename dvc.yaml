# Pipeline stages. Each stage runs a `tactilegcn` subcommand or train.py, and reads params.yaml
# (conf/ composed; `tactilegcn export-params` regenerates it). Paths and sweep lists come from
# params.yaml through DVC's ${...} templating.
stages:
  download:
    # Only the checksums (data.files) define the data; the source URL is transport and is not a
    # dependency, so TACTILEGCN_DATA_URL or a changed mirror never reruns anything.
    cmd: tactilegcn download
    params:
      - data.files
      - data.raw_dir
    outs:
      - ${data.raw_dir}

  graphs:
    cmd: tactilegcn graphs
    deps:
      - ${data.raw_dir}
      - src/tactilegcn/graphs.py
      - src/tactilegcn/schema.py
      - src/tactilegcn/sensor.py
      - src/tactilegcn/resources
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
      sweep.name=depth sweep.summary=${pipeline.results_dir}/sweep_depth
    deps:
      - ${graph.root}
      - train.py
      - src/tactilegcn/models.py
      - src/tactilegcn/stacked.py
      - src/tactilegcn/training.py
      - src/tactilegcn/folds.py
      - src/tactilegcn/scaling.py
    params:
      - pipeline.depth_sweep
      - model
      - train
      - tracking.experiment
    metrics:
      - ${pipeline.results_dir}/sweep_depth/metrics.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/sweep_depth/points.csv:
          cache: false

  sweep_connectivity:
    cmd: >-
      python train.py --config-path . --config-name params -m
      graph.k=${pipeline.connectivity_sweep.ks} model.depth=${pipeline.connectivity_sweep.depth}
      sweep.name=connectivity sweep.summary=${pipeline.results_dir}/sweep_connectivity
    deps:
      - ${graph.root}
      - train.py
      - src/tactilegcn/models.py
      - src/tactilegcn/stacked.py
      - src/tactilegcn/training.py
      - src/tactilegcn/folds.py
      - src/tactilegcn/scaling.py
    params:
      - pipeline.connectivity_sweep
      - model
      - train
      - tracking.experiment
    metrics:
      - ${pipeline.results_dir}/sweep_connectivity/metrics.json:
          cache: false
    outs:
      - ${pipeline.results_dir}/sweep_connectivity/points.csv:
          cache: false

  generalization:
    cmd: tactilegcn generalize
    deps:
      - ${graph.root}
      - src/tactilegcn/models.py
      - src/tactilegcn/stacked.py
      - src/tactilegcn/training.py
      - src/tactilegcn/scaling.py
      - src/tactilegcn/generalization.py
    params:
      - pipeline.generalization
      - model
      - train
      - tracking.experiment
    metrics:
      - ${pipeline.results_dir}/generalization/metrics.json:
          cache: false

  report:
    cmd: tactilegcn report
    deps:
      - ${data.raw_dir}
      - ${pipeline.results_dir}/sweep_depth/metrics.json
      - ${pipeline.results_dir}/sweep_connectivity/metrics.json
      - ${pipeline.results_dir}/generalization/metrics.json
      - src/tactilegcn/report.py
      - src/tactilegcn/tables.py
      - src/tactilegcn/figures.py
      - src/tactilegcn/paper.py
    params:
      - pipeline.report_dir
      - tracking.experiment
    # generated but committed (cache: false): reports/ is browsable on the forge
    outs:
      - ${pipeline.report_dir}/README.md:
          cache: false
      - ${pipeline.report_dir}/tables:
          cache: false
      - ${pipeline.report_dir}/figures:
          cache: false
    metrics:
      - ${pipeline.report_dir}/metrics.json:
          cache: false

# `dvc plots show` draws both sweep curves (paths as in pipeline.results_dir).
plots:
  - Validation accuracy vs network depth:
      template: linear
      x: depth
      y:
        results/sweep_depth/points.csv: [acc_best_epoch, acc_final]
      x_label: Network depth [layers]
      y_label: Accuracy
  - Validation accuracy vs connectivity:
      template: linear
      x: k
      y:
        results/sweep_connectivity/points.csv: [acc_best_epoch, acc_final]
      x_label: Connectivity [k]
      y_label: Accuracy
