"""DVC's metrics views stay readable: each stage's ``metrics:`` file holds its headline numbers
only (``headline.json``), equal to what the stage's own plain outputs say."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from tactilegcn.tracking.summaries import MAX_HEADLINE, write_headline

MAX_COLUMNS = 60  # what `dvc metrics show` may print, Path column included (a wide terminal)


def dvc_metrics_files(repo_root: Path) -> list[str]:
    """The ``metrics:`` paths of dvc.yaml, with params.yaml's directories filled in."""
    params = yaml.safe_load((repo_root / "params.yaml").read_text())
    dirs = {
        "${pipeline.results_dir}": params["pipeline"]["results_dir"],
        "${pipeline.report_dir}": params["pipeline"]["report_dir"],
    }
    out = []
    for stage in yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"].values():
        for entry in stage.get("metrics", []):
            path = next(iter(entry)) if isinstance(entry, dict) else entry
            for key, value in dirs.items():
                path = path.replace(key, value)
            out.append(path)
    return out


def leaves(tree: dict, prefix: str = "") -> dict[str, object]:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_every_metrics_file_is_a_small_headline(repo_root):
    files = dvc_metrics_files(repo_root)
    assert len(files) == 6 and all(f.endswith("/headline.json") for f in files), files
    for rel in files:
        values = leaves(json.loads((repo_root / rel).read_text()))
        assert 3 <= len(values) <= MAX_HEADLINE, (rel, len(values))
        for key, value in values.items():
            assert isinstance(value, bool | int | float), (rel, key, value)
            assert not isinstance(value, float) or math.isfinite(value), (rel, key)


def test_sweep_headlines_are_their_points_tables(repo_root):
    for stage in ("sweep_depth", "sweep_connectivity", "sweep_gin_connectivity"):
        head = json.loads((repo_root / "results" / stage / "headline.json").read_text())
        points = pd.read_csv(repo_root / "results" / stage / "points.csv")
        best = points.loc[points["acc_final"].idxmax()]
        assert head["runs"] == len(points)
        assert head["collapsed"] == int(points["collapsed"].sum())
        assert head["best"]["depth"] == best["depth"] and head["best"]["k"] == best["k"]
        assert head["best"]["acc_final"] == pytest.approx(best["acc_final"], abs=1e-12)
        assert head["best"]["acc_best_epoch"] == pytest.approx(best["acc_best_epoch"], abs=1e-12)


def test_test_set_headlines_are_their_per_grasp_predictions(repo_root):
    gen = json.loads((repo_root / "results/generalization/headline.json").read_text())
    pred = pd.read_csv(repo_root / "results/generalization/test_predictions.csv")
    base = json.loads((repo_root / "results/baselines/headline.json").read_text())
    base_pred = pd.read_csv(repo_root / "results/baselines/test_predictions.csv")
    for group in ("palm_down", "palm_45", "palm_side", "all"):
        rows = pred if group == "all" else pred[pred["orientation"] == group]
        want = (rows["pred"] == rows["slipped"]).mean()
        assert gen["champion"][f"test_{group}"] == pytest.approx(want, abs=1e-12), group
        want = (rows["pred:reproduction"] == rows["slipped"]).mean()
        assert gen["reproduction"][f"test_{group}"] == pytest.approx(want, abs=1e-12), group
    assert len(pred) == 1149  # 316 + 322 + 511 test grasps
    methods = [c.removeprefix("pred:") for c in base_pred.columns if c.startswith("pred:")]
    assert set(base["test_all"]) == set(methods)
    for method in methods:
        want = (base_pred[f"pred:{method}"] == base_pred["slipped"]).mean()
        assert base["test_all"][method] == pytest.approx(want, abs=1e-12), method


def test_report_headline_holds_the_papers_numbers_beside_ours(repo_root):
    head = json.loads((repo_root / "reports/headline.json").read_text())
    # the paper's own number (tactilegcn.tex): 0.927 at depth 5, k = 0
    assert head["paper"] == 0.927 and head["dataset_matches_paper"] is True
    protocol = json.loads((repo_root / "results/paper_protocol/metrics.json").read_text())
    ours = next(r for r in protocol["runs"] if r["run"] == "ours")
    assert head["headline_best_epoch"] == pytest.approx(ours["acc_best_epoch"], abs=1e-12)
    assert head["headline_final"] == pytest.approx(ours["acc_final"], abs=1e-12)
    gen = json.loads((repo_root / "results/generalization/headline.json").read_text())
    for group in ("palm_down", "palm_45", "palm_side", "all"):
        key = f"reproduction_test_{group}_ensemble"
        assert head[key] == pytest.approx(gen["reproduction"][f"test_{group}"], abs=1e-12)
    assert head["champion_test_all_ensemble"] == pytest.approx(gen["champion"]["test_all"])


def test_dvc_metrics_show_fits_a_terminal(repo_root):
    proc = subprocess.run(
        [sys.executable, "-m", "dvc", "metrics", "show"],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    header = lines[0].split()
    assert header[0] == "Path" and len(header) <= MAX_COLUMNS, (len(header), header)
    assert len(lines) == 1 + 6  # one row per metrics file
    assert max(len(line) for line in lines) <= 1200  # was 8,058 characters with every detail


def test_write_headline_refuses_what_is_not_a_headline(tmp_path):
    with pytest.raises(ValueError, match="commit = 'abc' is not a finite number"):
        write_headline(tmp_path, {"acc": 0.5, "commit": "abc"})
    with pytest.raises(ValueError, match="a.b = nan is not a finite number"):
        write_headline(tmp_path, {"a": {"b": float("nan")}})
    with pytest.raises(ValueError, match=r"a.b = \{'c': 1\} is not a finite number"):
        write_headline(tmp_path, {"a": {"b": {"c": 1}}})  # one level of nesting at most
    with pytest.raises(ValueError, match=f"17 values, at most {MAX_HEADLINE}"):
        write_headline(tmp_path, {f"m{i}": float(i) for i in range(17)})
    assert not (tmp_path / "headline.json").exists()  # nothing half-written
    write_headline(tmp_path, {"runs": 3, "ok": True, "best": {"acc": 0.75}})
    assert json.loads((tmp_path / "headline.json").read_text()) == {
        "runs": 3,
        "ok": True,
        "best": {"acc": 0.75},
    }
