# SLURM via submitit: `python train.py -m hydra/launcher=slurm hydra.launcher.partition=gpu ...`
# One job array, a task per configuration; each trains all rounds x folds fold-models of it on
# one GPU (a CPU partition: hydra.launcher.gpus_per_node=0). Point MLFLOW_TRACKING_URI at a
# shared `mlflow server` (see docs/scaling-out.md) so that jobs on other nodes log to one
# store; the sweep's parent run id reaches them via the environment (sbatch passes the
# submitting shell's on). tests/test_slurm.py runs this file on a real single-node cluster.
defaults:
  - submitit_slurm

partition: null          # your cluster's partition
timeout_min: 60
nodes: 1
tasks_per_node: 1
cpus_per_task: 4
gpus_per_node: 1
mem_gb: 16
array_parallelism: 32    # at most this many configurations at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # an array task's: <array id>_<task>
