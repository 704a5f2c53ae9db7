"""DVC's metrics views stay readable: each stage's ``metrics:`` file holds its headline numbers
only (``headline.json``), a few short flat keys shared by all six files, derived from the stage's
``metrics.json`` alone and equal to what the stage's own plain outputs say."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from tactilegcn.tracking.headlines import (
    HEADLINE,
    KEYS,
    HeadlineError,
    derive,
    folders,
    headline,
    main,
    write_headline,
)

MAX_WIDTH = 200  # characters of every line of `dvc metrics show` (a wide terminal)
MAX_KEYS = 14  # distinct keys over the six files: one column each
GROUPS = ("palm_down", "palm_45", "palm_side", "all")


def dvc_metrics_files(repo_root: Path) -> list[str]:
    """The ``metrics:`` paths of dvc.yaml, with params.yaml's directories filled in."""
    dirs = pipeline_dirs(repo_root)
    out = []
    for stage in yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"].values():
        for entry in stage.get("metrics", []):
            path = next(iter(entry)) if isinstance(entry, dict) else entry
            for key, value in dirs.items():
                path = path.replace(f"${{pipeline.{key}}}", value)
            out.append(path)
    return out


def pipeline_dirs(repo_root: Path) -> dict[str, str]:
    params = yaml.safe_load((repo_root / "params.yaml").read_text())["pipeline"]
    return {"results_dir": params["results_dir"], "report_dir": params["report_dir"]}


def committed(repo_root: Path, rel: str) -> dict:
    return json.loads((repo_root / rel).read_text())


@pytest.fixture(scope="module")
def rebuilt(repo_root, tmp_path_factory) -> Path:
    """A scratch DVC project (no git) holding the committed ``metrics.json`` files and the
    headlines ``python -m tactilegcn.tracking.headlines`` rebuilds from them."""
    root = tmp_path_factory.mktemp("rebuilt")
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(repo_root / name, root / name)
    (root / ".dvc").mkdir()
    (root / ".dvc" / "config").write_text("[core]\n    no_scm = True\n    analytics = false\n")
    dirs = pipeline_dirs(repo_root)
    for folder in folders(dirs["results_dir"], dirs["report_dir"]):
        (root / folder).mkdir(parents=True)
        shutil.copy(repo_root / folder / "metrics.json", root / folder / "metrics.json")
    assert main([str(root / dirs["results_dir"]), str(root / dirs["report_dir"])]) == 0
    return root


def heads(root: Path) -> dict[str, dict]:
    dirs = pipeline_dirs(root)
    out = {}
    for folder in folders(dirs["results_dir"], dirs["report_dir"]):
        out[f"{folder.as_posix()}/{HEADLINE}"] = json.loads((root / folder / HEADLINE).read_text())
    return out


def test_the_rebuilt_folders_are_dvcs_metrics_files(repo_root, rebuilt):
    assert sorted(dvc_metrics_files(repo_root)) == sorted(heads(rebuilt))


def test_the_six_headlines_share_a_few_short_flat_keys(rebuilt):
    union = set()
    for rel, values in heads(rebuilt).items():
        assert len(values) >= 3, (rel, values)
        for key, value in values.items():
            assert type(value) in (bool, int, float), (rel, key, value)  # flat: no dict, no str
        union |= set(values)
    assert len(union) <= MAX_KEYS, sorted(union)
    assert max(len(k) for k in union) <= 10, sorted(union)
    assert union <= set(KEYS)


def test_dvc_metrics_show_fits_200_columns(rebuilt):
    proc = subprocess.run(
        [sys.executable, "-m", "dvc", "metrics", "show"],
        cwd=rebuilt,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == 1 + 6, proc.stdout  # a header, one row per metrics file
    assert max(len(line) for line in lines) <= MAX_WIDTH, proc.stdout  # was 999 with 44 keys
    union = {key for values in heads(rebuilt).values() for key in values}
    assert lines[0].split() == ["Path", *sorted(union)]
    assert sorted(line.split()[0] for line in lines[1:]) == sorted(heads(rebuilt))


def test_committed_headlines_are_rebuilt_from_their_metrics_json(repo_root, rebuilt):
    """The committed headline.json files are what their committed metrics.json give (after a
    change of headline keys: `python -m tactilegcn.tracking.headlines results reports`)."""
    for rel, values in heads(rebuilt).items():
        assert committed(repo_root, rel) == values, rel


def test_check_compares_and_writes_nothing(rebuilt, capsys):
    dirs = [str(rebuilt / d) for d in pipeline_dirs(rebuilt).values()]
    assert main([*dirs, "--check"]) == 0
    path = rebuilt / "results" / "baselines" / "headline.json"
    path.write_text('{"runs": 1}\n')
    capsys.readouterr()
    assert main([*dirs, "--check"]) == 1
    out = capsys.readouterr().out
    assert f"{path}: stale (3 keys)" in out and out.count("up to date") == 5, out
    assert path.read_text() == '{"runs": 1}\n'
    assert main(dirs) == 0 and f"{path}: written (3 keys)" in capsys.readouterr().out
    assert main([*dirs, "--check"]) == 0


def test_sweep_headlines_are_their_points_tables(repo_root, rebuilt):
    for stage in ("sweep_depth", "sweep_connectivity", "sweep_gin_connectivity"):
        head = heads(rebuilt)[f"results/{stage}/headline.json"]
        points = pd.read_csv(repo_root / "results" / stage / "points.csv")
        best = points.loc[points["acc_final"].idxmax()]
        assert head["runs"] == len(points)
        assert head["collapsed"] == int(points["collapsed"].sum())
        assert (head["depth"], head["k"]) == (best["depth"], best["k"])
        assert head["val"] == pytest.approx(best["acc_final"], abs=1e-12)
        assert head["val_best"] == pytest.approx(best["acc_best_epoch"], abs=1e-12)


def test_test_set_headlines_are_their_per_grasp_predictions(repo_root, rebuilt):
    gen = heads(rebuilt)["results/generalization/headline.json"]
    pred = pd.read_csv(repo_root / "results/generalization/test_predictions.csv")
    assert len(pred) == 1149  # 316 + 322 + 511 test grasps
    assert gen["test"] == pytest.approx((pred["pred"] == pred["slipped"]).mean(), abs=1e-12)
    want = (pred["pred:reproduction"] == pred["slipped"]).mean()
    assert gen["repro"] == pytest.approx(want, abs=1e-12)

    base = heads(rebuilt)["results/baselines/headline.json"]
    base_pred = pd.read_csv(repo_root / "results/baselines/test_predictions.csv")
    methods = [c.removeprefix("pred:") for c in base_pred.columns if c.startswith("pred:")]
    scores = pd.DataFrame(committed(repo_root, "results/baselines/metrics.json")).T
    best = scores["cv_session"].astype(float).idxmax()  # the first of ties, as the stage picks
    assert base["runs"] == len(methods) == len(scores)
    assert base["val"] == pytest.approx(scores.loc[best, "cv_session"], abs=1e-12)
    want = (base_pred[f"pred:{best}"] == base_pred["slipped"]).mean()
    assert base["test"] == pytest.approx(want, abs=1e-12), best


def test_generalization_headline_is_its_metrics_json(repo_root, rebuilt):
    gen = heads(rebuilt)["results/generalization/headline.json"]
    metrics = committed(repo_root, "results/generalization/metrics.json")
    champion, winner = metrics["champion"], metrics["selection"]["winner"]
    (chosen,) = [
        c
        for c in metrics["selection"]["candidates"]
        if (c["scaling"], c["augment"], c["k"], c["epochs"])
        == (winner["scaling"], winner["augment"], winner["k"], winner["epochs"])
    ]
    assert gen == {
        "runs": len(metrics["selection"]["candidates"]),
        "depth": champion["depth"],
        "k": champion["k"],
        "val": chosen["cv_session"],
        "test": champion["test"]["all"]["ensemble"]["acc"],
        "repro": metrics["reproduction"]["test"]["all"]["ensemble"]["acc"],
    }


def test_report_headline_holds_the_papers_numbers_beside_ours(repo_root, rebuilt):
    head = heads(rebuilt)["reports/headline.json"]
    # the paper's own number (tactilegcn.tex): 0.927 at depth 5, k = 0
    assert head["paper"] == 0.927 and head["dataset_ok"] is True
    protocol = committed(repo_root, "results/paper_protocol/metrics.json")
    ours = next(r for r in protocol["runs"] if r["run"] == "ours")
    assert head["val_best"] == pytest.approx(ours["acc_best_epoch"], abs=1e-12)
    assert head["val"] == pytest.approx(ours["acc_final"], abs=1e-12)
    gen = heads(rebuilt)["results/generalization/headline.json"]
    assert (head["test"], head["repro"]) == (gen["test"], gen["repro"])
    report = committed(repo_root, "reports/metrics.json")
    assert head["clean"] is report["clean"]
    assert head["depth_p"] == report["depth_friedman_p_laptop"]
    assert (head["k1_k0"], head["k1_k0_p"]) == (
        report["k1_minus_k0_laptop"],
        report["k1_minus_k0_p_laptop"],
    )


def test_write_headline_refuses_what_is_not_a_headline(tmp_path):
    with pytest.raises(HeadlineError, match="val = 'abc' is not a finite number"):
        write_headline(tmp_path, {"runs": 3, "val": "abc"})
    with pytest.raises(HeadlineError, match="val = nan is not a finite number"):
        write_headline(tmp_path, {"val": float("nan")})
    with pytest.raises(HeadlineError, match=r"test = \{'all': 0.5\} is not a finite number"):
        write_headline(tmp_path, {"test": {"all": 0.5}})  # flat only
    with pytest.raises(HeadlineError, match="key 'acc_final' is not a headline key"):
        write_headline(tmp_path, {"acc_final": 0.5})
    assert not (tmp_path / "headline.json").exists()  # nothing half-written
    write_headline(tmp_path, {"runs": 3, "clean": True, "val": 0.75})
    assert json.loads((tmp_path / "headline.json").read_text()) == {
        "runs": 3,
        "clean": True,
        "val": 0.75,
    }


def test_a_bad_metrics_file_is_named(tmp_path):
    with pytest.raises(HeadlineError, match=f"{tmp_path}/metrics.json: not found"):
        derive(tmp_path, "sweep")
    (tmp_path / "metrics.json").write_text('{"runs": 2, "points": {}}')
    with pytest.raises(HeadlineError, match=r"metrics.json: not a sweep stage's .*best_final"):
        derive(tmp_path, "sweep")
    winner = {"k": 1}
    gen = {"selection": {"winner": winner, "candidates": [{"k": 0}]}, "champion": {}}
    with pytest.raises(HeadlineError, match=r"x.json: 0 candidates match the winner \{'k': 1\}"):
        headline("generalization", gen, "x.json")
    with pytest.raises(HeadlineError, match="no headline for 'sweeps'"):
        headline("sweeps", {})
