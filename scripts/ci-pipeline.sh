#!/usr/bin/env bash
# CI pipeline check, run in a fresh clone: the whole pipeline on the `ci` profile, then the
# report files, DVC's no-op rerun and a k-list change that must rerun only what it touches.
# Changes params.yaml of the checkout it runs in, so run it in a scratch clone only.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
# The MLflow store and temporary files on a RAM disk where there is one, unless a store is named
# (scripts/ramdisk.sh: SQLite syncs the disk at every commit); a new store each run, as a
# fresh clone's. Every check below reads the store MLFLOW_TRACKING_URI names, else ./mlflow.db.
ram=$(bash scripts/ramdisk.sh ci-pipeline)
if [[ -n "$ram" && -z "${MLFLOW_TRACKING_URI:-}" ]]; then
  ram=$(mktemp -d -p "$ram" run.XXXXXX)
  trap 'rm -rf "$ram"' EXIT
  export TMPDIR="$ram" MLFLOW_TRACKING_URI="sqlite:///$ram/mlflow.db"
fi
step() { printf 'ci-pipeline: [%5d s] %s\n' "$SECONDS" "$*"; }  # where CI's time goes

step "a fresh clone's main command (committed params) restores every cited run"
dvc repro graphs  # the data and graph caches, which a clone lacks; nothing else may be stale
dvc status --quiet || { dvc status >&2; echo "ci-pipeline: dvc.lock is stale" >&2; exit 1; }
n_csv=$(ls data/raw/*.csv | wc -l) n_pt=$(ls data/graphs/k*/{train,test}.pt | wc -l)
[[ $n_csv == 6 && $n_pt == 48 ]] || {
  echo "ci-pipeline: $n_csv CSVs and $n_pt graph caches, expected 6 and 48 (k = 0..23)" >&2; exit 1; }
start=$SECONDS
bash scripts/repro.sh
step "scripts/repro.sh on a fresh clone took $((SECONDS - start)) s"
check_restored() {
  python - "$@" <<'PY'
import json, os, sys, mlflow, pandas as pd, subprocess
from tactilegcn.tracking.archive import cited_run_ids
client = mlflow.MlflowClient(os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"))
cited = [(path, rid) for path, ids in cited_run_ids("results").items() for rid in ids]
assert len(cited) >= 5, cited
for path, rid in cited:
    assert client.get_run(rid).info.status == "FINISHED", (path, rid)
champion = client.get_model_version_by_alias("tactilegcn-stability", "champion")
# the registered model: the champion across families (the GCN champion's run where it won)
gen = json.load(open("results/generalization/metrics.json"))["across_families"]
assert champion.run_id == gen["run_id"], (champion.run_id, gen["run_id"])
out = "/tmp/tactilegcn-ci-restored-predictions.csv"
test = "data/raw/bts3v2_palm_45_test.csv"  # calibrated on its own session (the whole file)
subprocess.run(["tactilegcn", "predict", "--calibrate", test, test, "-o", out], check=True)
logged = client.get_run(champion.run_id).data.metrics["test/palm_45/acc_ensemble"]
pred = pd.read_csv(out)
acc = (pred["label"] == pred["slipped"]).mean()
assert abs(acc - logged) <= 0.005, (acc, logged)
assert abs(logged - gen["test"]["palm_45"]["acc"]) < 1e-12
print(f"ci-pipeline: {len(cited)} cited runs in the store; champion predicts {acc:.4f} "
      f"on palm_45_test, its run logged {logged:.4f}")
PY
}
check_restored

# the ci profiles at 3 epochs, a quarter of train=ci's 12: this run checks that every stage runs and
# hangs together (its numbers are no result); that train=ci learns is the tests' to check
profile=(train=ci pipeline=ci train.epochs=3)
tactilegcn export-params "${profile[@]}"
step "dvc repro (ci profile)"
dvc repro

step "checking reports/"
for f in README.md metrics.json headline.json tables/dataset.md tables/dataset.csv tables/taxel_coordinates.md \
         tables/depth_sweep.md tables/connectivity_sweep.md tables/generalization.md \
         tables/generalization.csv figures/tactile_graph_3d.png figures/sample_graphs_stable.png \
         figures/sample_graphs_slip.png figures/accuracy_vs_depth.png figures/accuracy_vs_k.png \
         tables/recipe_search.md tables/recipe_factors.md tables/baselines.md tables/baselines.csv \
         tables/baselines_test.md tables/cross_orientation.md tables/validation_bias.md \
         figures/baselines.png figures/test_roc.png figures/test_reliability.png \
         figures/calibration_size.png tables/gin_vs_gcn_k.md figures/gin_vs_gcn_k.png \
         tables/paper_protocol.md figures/paper_protocol_curves.png \
         tables/test_epoch_selection.md figures/test_epoch_selection.png; do
  [[ -s reports/$f ]] || { echo "ci-pipeline: reports/$f missing or empty" >&2; exit 1; }
done
# DVC's metrics views: the six headline files, one row each, every line within 200 characters
dvc metrics show > /tmp/tactilegcn-metrics-show.txt
python - /tmp/tactilegcn-metrics-show.txt <<'PY'
import sys
lines = [line.rstrip("\n") for line in open(sys.argv[1]) if line.strip()]
width = max(len(line) for line in lines)
if lines[0].split()[0] != "Path" or width > 200 or len(lines) != 7:
    sys.exit(f"ci-pipeline: dvc metrics show: {width} characters wide, {len(lines)} lines")
PY
python - <<'PY'
import json, sys
m = json.load(open("reports/metrics.json"))
if not m["dataset_matches_paper"] or m["profile"] != "ci":
    sys.exit(f"ci-pipeline: unexpected report headline {m}")
PY
python - <<'PY'
# collapse is counted for every configuration of both sweeps
import pandas as pd
for stage in ("sweep_depth", "sweep_connectivity"):
    points = pd.read_csv(f"results/{stage}/points.csv")
    assert {"collapsed", "members"} <= set(points.columns), (stage, list(points.columns))
    assert (points["members"] == 5).all(), points
PY
python - <<'PY'
# the baselines stage: at least 5 classical methods, 2 graph ablations and the GCN, six keys each,
# every run in the store, and the report's section
import json, os, mlflow, yaml
m = json.load(open("results/baselines/metrics.json"))
b = yaml.safe_load(open("params.yaml"))["pipeline"]["baselines"]
keys = {"cv_random", "cv_grouped", "cv_session", "test_palm_down", "test_palm_45",
        "test_palm_side", "test_all"}
families = {"gin", "sage", "cheb", "resgcn", "tactile_cnn"}  # the model zoo (conf/model/)
expected = {"logreg", "svm_rbf", "random_forest", "hist_gb", "mlp", "gcn_no_edges", "gcn_complete",
            "gcn"} | families
scalings = set(b["scalings"])  # conf/pipeline/ci.yaml's, fewer than the committed results'
assert expected <= set(m), sorted(m)
for name, v in m.items():  # every method under its scalings, the reported one by session CV
    assert set(v) == keys | {"scaling", "by_scaling"} and all(0 <= v[k] <= 1 for k in keys), v
    own = set(b["family_scalings"]) if name in families else scalings
    assert set(v["by_scaling"]) == own, (name, v)
    assert v["scaling"] == max(v["by_scaling"], key=lambda s: v["by_scaling"][s]["cv_session"])
runs = json.load(open("results/baselines/runs.json"))
client = mlflow.MlflowClient(os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"))
for method, run_id in runs["run_ids"].items():
    run = client.get_run(run_id)
    assert run.data.tags["tactilegcn.kind"] == "baseline", run.data.tags
    assert abs(run.data.metrics["test/all/acc"] - m[method]["test_all"]) < 1e-9
report = open("reports/README.md").read()
assert report.index("## Summary") < report.index("## Reproduction") < report.index(
    "## Beyond the paper") < report.index("## Appendix")
assert "### Baselines and model families" in report and "Over-smoothing?" in report
body = report.split("## Appendix")[0]
assert body.count("\n") <= 250, body.count("\n")
assert " tie " not in report and "(within noise)" not in report
PY
step "the ci profile's runs restored into an empty store equal the originals"
# and the restored champion predicts what its run logged (check_restored): with the runs and
# their files equal to the originals, that is also the registered model's own check
# a copy of the clone's params and of the results the ci profile wrote (the unfrozen stages':
# the frozen stages' committed runs were restored and checked above, by scripts/repro.sh) in a
# folder with no store (the data linked)
fresh=$(mktemp -d)
mkdir "$fresh/results" && cp params.yaml "$fresh/" && ln -s "$PWD/data" "$fresh/data"
python - <<'PY' | xargs -I{} cp -r {} "$fresh/results/"
import os, yaml
for name, stage in yaml.safe_load(open("dvc.yaml"))["stages"].items():
    if not stage.get("frozen") and os.path.isdir(f"results/{name}"):
        print(f"results/{name}")
PY
(cd "$fresh" && export MLFLOW_TRACKING_URI="sqlite:///$fresh/mlflow.db" &&
  tactilegcn restore-runs && check_restored)
FRESH_STORE="sqlite:///$fresh/mlflow.db" FRESH_RESULTS="$fresh/results" python - <<'PY'
import os
from pathlib import Path
from urllib.parse import urlparse

import mlflow
from tactilegcn.tracking.archive import find_archives, read_archive
from tactilegcn.tracking.restore import DIRTY_NOTE_TAG

def files(run):
    root = Path(urlparse(run.info.artifact_uri).path)
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}

old = mlflow.MlflowClient(os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"))
new = mlflow.MlflowClient(os.environ["FRESH_STORE"])
n = 0
for path in find_archives(os.environ["FRESH_RESULTS"]):  # the archives the fresh store restored
    for record in read_archive(path)["runs"]:
        rid = record["run_id"]
        a, b = old.get_run(rid), new.get_run(rid)
        # the restore adds one tag by design: what a dirty checkout meant for the run
        added = {k: v for k, v in b.data.tags.items() if k not in a.data.tags}
        assert set(added) <= {DIRTY_NOTE_TAG}, (rid, added)
        assert (DIRTY_NOTE_TAG in added) == (a.data.tags.get("tactilegcn.git.dirty") == "true"), rid
        tags = {k: v for k, v in b.data.tags.items() if k not in added}
        assert (a.data.params, a.data.tags, a.data.metrics) == (b.data.params, tags,
                                                               b.data.metrics), rid
        ia, ib = a.info, b.info
        assert (ia.run_name, ia.status, ia.start_time, ia.end_time) == (
            ib.run_name, ib.status, ib.start_time, ib.end_time), rid
        for key in a.data.metrics:
            ha = sorted((m.step, m.timestamp, m.value) for m in old.get_metric_history(rid, key))
            hb = sorted((m.step, m.timestamp, m.value) for m in new.get_metric_history(rid, key))
            assert ha == hb, (rid, key)
        # files from disk: the client caches artifact repositories by run id across stores
        fa, fb = files(a), files(b)
        assert set(fa) == set(fb), (rid, set(fa) ^ set(fb))
        assert all(fa[k] == fb[k] for k in fa if k != "learning_curve.png"), rid  # re-drawn
        n += 1
print(f"ci-pipeline: {n} restored runs equal the originals (info, params, tags, histories, files)")
PY

python - <<'PY'
# the dataset table must equal the paper's, checked against the paper's own numbers
import pandas as pd
from tactilegcn.report import paper
t = pd.read_csv("reports/tables/dataset.csv", index_col=0)
for row, counts in paper.DATASET.items():
    assert tuple(int(v) for v in t.loc[row]) == tuple(counts), (row, tuple(t.loc[row]), counts)
PY

step "one configuration rerun by hand reproduces the sweep's number"
# the sweep trained it in a joblib worker with 1 thread; by hand it runs with torch's default
python train.py --config-path . --config-name params model.depth=5 graph.k=0 train.threads=0 \
  > /dev/null 2>&1
python - <<'PY'
import os, mlflow, pandas as pd
mlflow.set_tracking_uri(os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"))
runs = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list",
                          filter_string="attributes.run_name = 'depth5-k0'", order_by=["start_time DESC"])
again = runs[0].data.metrics
swept = pd.read_csv("results/sweep_depth/points.csv").set_index("depth").loc[5]
for key in ("acc_final", "acc_best_epoch"):
    diff = abs(again[f"val/{key}"] - swept[key])
    assert diff <= 0.005, (key, again[f"val/{key}"], swept[key])
print("ci-pipeline: depth 5, k = 0 again:", again["val/acc_final"], "vs", swept["acc_final"])
PY

step "a second dvc repro must do nothing"
again=$(dvc repro 2>&1)
if grep -q "Running stage" <<<"$again"; then echo "$again" >&2; exit 1; fi
dvc status | grep -qi "up to date" || { dvc status >&2; exit 1; }

step "changing only the k list, as a DVC experiment: only sweep_connectivity stale; it trains k = 3 and reuses 0 and 1; then only report stale; dvc exp show lists it"
# only connectivity_sweep's ks (gin_connectivity_sweep has a `ks` of its own). The report is not
# rendered again here (~45 s): the first dvc repro above rendered it, and that DVC now finds it
# stale, and it alone, is what this step checks of it. `dvc exp run` runs the changed workspace
# as a named experiment (one stage: the whole pipeline again would double CI's time)
export GIT_AUTHOR_NAME=${GIT_AUTHOR_NAME:-ci} GIT_AUTHOR_EMAIL=${GIT_AUTHOR_EMAIL:-ci@localhost}
export GIT_COMMITTER_NAME=${GIT_COMMITTER_NAME:-ci} GIT_COMMITTER_EMAIL=${GIT_COMMITTER_EMAIL:-ci@localhost}
sed -i '/^  connectivity_sweep:/,/^  [a-z]/ s/^    ks: .*/    ks: 0,1,3/' params.yaml
stale() { dvc status --json 2>/dev/null | python -c 'import json, sys; print(*sorted(json.load(sys.stdin)))'; }
now=$(stale)
[[ "$now" == "sweep_connectivity" ]] || { echo "ci-pipeline: stale [$now], expected [sweep_connectivity]" >&2; exit 1; }
changed=$(dvc exp run sweep_connectivity -n ci-k013 2>&1)
ran=$(grep -o "Running stage '[a-z_]*'" <<<"$changed" | sort | tr '\n' ' ')
reused=$(grep -c "reused FINISHED run" <<<"$changed" || true)
trained=$(grep -o "depth5-k[0-9]*: val/acc_best_epoch" <<<"$changed" | tr '\n' ' ')
[[ "$ran" == "Running stage 'sweep_connectivity' " && $reused == 2 &&
   "$trained" == "depth5-k3: val/acc_best_epoch " ]] || {
  echo "$changed" >&2
  echo "ci-pipeline: ran [$ran], $reused reused, trained [$trained]; expected sweep_connectivity, 2, k3" >&2
  exit 1
}
now=$(stale)
[[ "$now" == "report" ]] || { echo "ci-pipeline: stale [$now], expected [report]" >&2; exit 1; }
shown=$(dvc exp show --no-pager --csv)
grep -q "ci-k013" <<<"$shown" && grep -qE "results/sweep_connectivity/headline\.json:val(,|$)" <<<"$shown" \
  || { echo "$shown" >&2; echo "ci-pipeline: dvc exp show lacks the experiment" >&2; exit 1; }
git checkout -- params.yaml
step "ok"
