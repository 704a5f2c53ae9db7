#!/usr/bin/env bash
# One GPU measurement, ready to run on a lent machine (<= 10 minutes on one GPU):
#   1. benchmarks/throughput.py on the device: stacked b32 and b1, PyG b32 and b1, matmul
#      ceiling, in interleaved rounds (medians);
#   2. one `paper`-profile configuration (50 fold-models, depth 5, k 0) for a fixed number of
#      epochs through train.py, into a throw-away MLflow store, timed;
#   3. one epoch of the authors' connectivity sweep (batch size 1, 13 k, 50 fold-models each)
#      through train.py twice: the basic launcher (13 stacks of 50) and hydra/launcher=stacked
#      (one stack of 650), timed, with the largest difference between their accuracies;
#   4. the frozen `paper_protocol` stage's two sweeps (+experiment=paper_protocol_ours: train=paper
#      at depth 5, k 0; +experiment=paper_protocol_authors: the authors' protocol at batch 1, two
#      settings) for PROTOCOL_EPOCHS epochs each into the throw-away store, timed, extrapolated
#      to their 512 epochs;
# then prints ONE JSON object (last line) with all four.
#
#   bash benchmarks/gpu.sh                      # on CUDA
#   bash benchmarks/gpu.sh --device cpu --quick # the same script on the CPU, small (the tests)
#
# Environment: PYTHON (default .venv/bin/python, else python), GRAPH_ROOT (data/graphs; build the
# caches first with `dvc repro graphs`), EPOCHS (paper-profile epochs, 16; --quick: 1), STACK_KS
# (step 3's k values: the connectivity sweep's 13; --quick: 0,3 on the ci profile),
# PROTOCOL_EPOCHS (step 4's epochs, 8; --quick: 1, one round for paper_protocol_ours and only the
# authors' code setting of paper_protocol_authors).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

device=cuda
quick=0
while [ $# -gt 0 ]; do
  case "$1" in
    --device) device="$2"; shift 2 ;;
    --device=*) device="${1#*=}"; shift ;;
    --quick) quick=1; shift ;;
    *) echo "gpu.sh: unknown argument '$1' (expected --device cuda|cpu, --quick)" >&2; exit 2 ;;
  esac
done
case "$device" in cuda|cpu) ;; *) echo "gpu.sh: --device must be cuda or cpu, got '$device'" >&2; exit 2 ;; esac

py="${PYTHON:-}"
if [ -z "$py" ]; then
  if [ -x .venv/bin/python ]; then py=.venv/bin/python; else py=python; fi
fi
graph_root="${GRAPH_ROOT:-data/graphs}"
if [ ! -f "$graph_root/k0/train.pt" ]; then
  echo "gpu.sh: no graph cache at $graph_root/k0/train.pt: run \`dvc repro graphs\` first" >&2
  exit 2
fi
if [ "$quick" = 1 ]; then
  # one round, no autograd contender: tests/test_benchmarks.py's throughput test covers the
  # rounds and the autograd rows; here the script's wiring and the stacked batch-1 epoch
  bench=(--members 5 --epochs 1 --rounds 1 --skip-autograd --pyg-b32-steps 20 --pyg-b1-steps 20
         --matmul-size 256 --stacked-b1-epochs 1)
  epochs="${EPOCHS:-1}"
  stack_ks="${STACK_KS:-0,3}"
  stack_profile=(train=ci train.epochs=1)
  protocol_epochs="${PROTOCOL_EPOCHS:-1}"
  ours_extra=(train.rounds=1)
  authors_extra=(+authors_setting=code)  # one of the two settings (their composition: tests)
else
  bench=(--rounds 3)
  epochs="${EPOCHS:-16}"
  stack_ks="${STACK_KS:-0,1,3,5,7,9,11,13,15,17,19,21,23}"
  stack_profile=(train=authors train.epochs=1)
  protocol_epochs="${PROTOCOL_EPOCHS:-8}"
  ours_extra=()
  authors_extra=()
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

failed() {  # $1: log file, $2: what failed
  tail -30 "$1" >&2
  echo "gpu.sh: $2 failed" >&2
  exit 1
}

echo "# 1/4 throughput benchmark on $device" >&2
"$py" benchmarks/throughput.py --device "$device" --graph-root "$graph_root" "${bench[@]}" \
  | tee "$work/throughput.log" >&2

echo "# 2/4 one paper-profile configuration, $epochs epochs, on $device" >&2
start=$(date +%s.%N)
CI=true "$py" train.py train=paper train.epochs="$epochs" train.device="$device" \
  train.checkpoint_every=0 graph.root="$graph_root" \
  tracking.uri="sqlite:///$work/mlflow.db" tracking.artifact_root="$work/mlruns" \
  hydra.run.dir="$work/run" >"$work/train.log" 2>&1 \
  || failed "$work/train.log" "the paper-profile configuration"
end=$(date +%s.%N)

for launcher in basic stacked; do
  echo "# 3/4 ${stack_profile[*]} k=$stack_ks, hydra/launcher=$launcher, on $device" >&2
  t0=$(date +%s.%N)
  CI=true "$py" train.py -m hydra/launcher="$launcher" "${stack_profile[@]}" graph.k="$stack_ks" \
    train.device="$device" train.checkpoint_every=0 graph.root="$graph_root" \
    tracking.uri="sqlite:///$work/$launcher.db" tracking.artifact_root="$work/mlruns-$launcher" \
    hydra.sweep.dir="$work/multirun-$launcher" >"$work/$launcher.log" 2>&1 \
    || failed "$work/$launcher.log" "the $launcher-launcher sweep"
  t1=$(date +%s.%N)
  echo "$t0 $t1" >"$work/$launcher.time"
done

for sweep in ours authors; do
  echo "# 4/4 +experiment=paper_protocol_$sweep, $protocol_epochs epochs, on $device" >&2
  extra=()
  if [ "$sweep" = ours ]; then extra=("${ours_extra[@]}"); else extra=("${authors_extra[@]}"); fi
  t0=$(date +%s.%N)
  CI=true "$py" train.py -m +experiment="paper_protocol_$sweep" train.epochs="$protocol_epochs" \
    "${extra[@]}" train.device="$device" train.checkpoint_every=0 graph.root="$graph_root" \
    tracking.uri="sqlite:///$work/pp-$sweep.db" tracking.artifact_root="$work/mlruns-pp-$sweep" \
    sweep.summary="$work/pp-$sweep" hydra.sweep.dir="$work/multirun-pp-$sweep" \
    >"$work/pp-$sweep.log" 2>&1 || failed "$work/pp-$sweep.log" "paper_protocol_$sweep"
  t1=$(date +%s.%N)
  echo "$t0 $t1" >"$work/pp-$sweep.time"
done

"$py" - "$work" "$start" "$end" "$epochs" "$device" <<'EOF'
import json
import sys
from pathlib import Path

import mlflow

work, start, end, epochs, device = sys.argv[1:]
bench = json.loads(Path(work, "throughput.log").read_text().strip().splitlines()[-1])
client = mlflow.MlflowClient(f"sqlite:///{work}/mlflow.db")
(run,) = client.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'configuration'")
m = run.data.metrics
train_s = m["time/train_s"]


def sweep(launcher):
    c = mlflow.MlflowClient(f"sqlite:///{work}/{launcher}.db")
    runs = c.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'configuration'")
    t0, t1 = map(float, Path(work, f"{launcher}.time").read_text().split())
    acc = {int(r.data.metrics["graph.k"]): r.data.metrics["val/acc_final"] for r in runs}
    train = sum(r.data.metrics["time/train_s"] for r in runs)
    return acc, train, t1 - t0


(acc_b, train_b, wall_b), (acc_s, train_s_stacked, wall_s) = sweep("basic"), sweep("stacked")


def protocol(name):
    c = mlflow.MlflowClient(f"sqlite:///{work}/pp-{name}.db")
    runs = c.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'configuration'")
    t0, t1 = map(float, Path(work, f"pp-{name}.time").read_text().split())
    out = []
    for r in sorted(runs, key=lambda r: -float(r.data.params["train.lr"])):
        per_epoch = r.data.metrics["time/train_s"] / float(r.data.params["train.epochs"])
        out.append(
            {
                "lr": float(r.data.params["train.lr"]),
                "scaling": r.data.params["train.scaling"],
                "members": int(r.data.metrics["val/members"]),
                "epochs": int(r.data.params["train.epochs"]),
                "seconds_per_epoch": per_epoch,
                "extrapolated_512_epochs_s": per_epoch * 512,
                "status": r.info.status,
            }
        )
    return {"runs": out, "wall_seconds": t1 - t0}

print(
    json.dumps(
        {
            "device": device,
            "throughput": bench,
            "paper_configuration": {
                "members": int(m["val/members"]),
                "epochs": int(epochs),
                "train_seconds": train_s,
                "seconds_per_epoch": train_s / int(epochs),
                "wall_seconds": float(end) - float(start),
                "extrapolated_512_epochs_s": train_s / int(epochs) * 512,
                "val_acc_final": m["val/acc_final"],
                "status": run.info.status,
            },
            "stacked_launcher": {
                "ks": sorted(acc_b),
                "basic_train_seconds": train_b,
                "stacked_train_seconds": train_s_stacked,
                "speedup_train": train_b / train_s_stacked,
                "basic_wall_seconds": wall_b,
                "stacked_wall_seconds": wall_s,
                "max_abs_diff_val_acc_final": max(abs(acc_b[k] - acc_s[k]) for k in acc_b),
                "same_configurations": sorted(acc_b) == sorted(acc_s),
            },
            "paper_protocol": {name: protocol(name) for name in ("ours", "authors")},
        }
    )
)
EOF
