#!/usr/bin/env bash
# One GPU measurement, ready to run on a lent machine (<= 10 minutes on one GPU):
#   1. benchmarks/throughput.py on the device: stacked b32 and b1, PyG b32 and b1, matmul
#      ceiling, in interleaved rounds (medians);
#   2. one `paper`-profile configuration (50 fold-models, depth 5, k 0) for a fixed number of
#      epochs through train.py, into a throw-away MLflow store, timed;
# then prints ONE JSON object (last line) with both.
#
#   bash benchmarks/gpu.sh                      # on CUDA
#   bash benchmarks/gpu.sh --device cpu --quick # the same script on the CPU, small (the tests)
#
# Environment: PYTHON (default .venv/bin/python, else python), GRAPH_ROOT (data/graphs; build the
# caches first with `dvc repro graphs`), EPOCHS (paper-profile epochs, 16; --quick: 1).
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
  bench=(--members 5 --epochs 1 --rounds 2 --pyg-b32-steps 20 --pyg-b1-steps 20
         --matmul-size 256 --stacked-b1-epochs 1)
  epochs="${EPOCHS:-1}"
else
  bench=(--rounds 3)
  epochs="${EPOCHS:-16}"
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

echo "# 1/2 throughput benchmark on $device" >&2
"$py" benchmarks/throughput.py --device "$device" --graph-root "$graph_root" "${bench[@]}" \
  | tee "$work/throughput.log" >&2

echo "# 2/2 one paper-profile configuration, $epochs epochs, on $device" >&2
start=$(date +%s.%N)
CI=true "$py" train.py train=paper train.epochs="$epochs" train.device="$device" \
  train.checkpoint_every=0 graph.root="$graph_root" \
  tracking.uri="sqlite:///$work/mlflow.db" tracking.artifact_root="$work/mlruns" \
  hydra.run.dir="$work/run" >"$work/train.log" 2>&1 || {
  tail -30 "$work/train.log" >&2
  echo "gpu.sh: the paper-profile configuration failed" >&2
  exit 1
}
end=$(date +%s.%N)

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
        }
    )
)
EOF
