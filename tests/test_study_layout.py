"""The MLflow store laid out like the study: one experiment per study (conf/tracking/studies.yaml)
with its description, parents named by what they are, and every run id that results/ cites
restored from the committed archives."""

from __future__ import annotations

import collections
import json
from pathlib import Path

import mlflow
import pytest
import yaml

from tactilegcn.tracking.archive import cited_run_ids, find_archives
from tactilegcn.tracking.store import load_studies, study_of_archive

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "results"


def test_every_run_id_in_a_results_file_is_cited_whatever_its_key(tmp_path):
    ids = [f"{c}" * 32 for c in "abcdef"]
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "metrics.json").write_text(
        json.dumps(
            {
                "run_id": ids[0],
                "models": {"champion": {"generalization_run": ids[1]}},
                "runs": [{"run_id": ids[2]}, ids[3]],
                "run_ids": {"x": ids[4]},
                "commit": "0" * 40,  # a git commit, not a run
                "model_uri": f"models:/m-{ids[5]}",  # a logged model's id, not a run
            }
        )
    )
    assert cited_run_ids(tmp_path) == {(tmp_path / "s" / "metrics.json").as_posix(): ids[:5]}


def test_every_committed_archive_belongs_to_one_study_and_every_study_is_described():
    studies = load_studies(REPO / "conf" / "tracking" / "studies.yaml")
    assert len({s.experiment for s in studies}) == len(studies)
    assert all(s.description for s in studies)
    stages = set(yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"])
    assert {stage for s in studies for stage in s.stages} <= stages
    for path in find_archives(RESULTS):
        folder = path.parent.relative_to(RESULTS).as_posix()
        assert study_of_archive(folder, studies) is not None, folder


@pytest.fixture(scope="module")
def restored(project_copy):
    """The store a fresh clone's `tactilegcn restore-runs` makes from the committed archives
    (the session's shared copy: the docs pages read the same), and the restore's error: none,
    or the copy would not exist (restore_results raises on a cited id no archive holds)."""
    return mlflow.MlflowClient(f"sqlite:///{project_copy(('store',))}/mlflow.db"), None


@pytest.mark.slow
def test_every_run_id_cited_in_results_is_restored(restored):
    client, error = restored
    assert error is None, error
    runs = {
        r.info.run_id
        for e in client.search_experiments()
        for r in client.search_runs([e.experiment_id], max_results=50_000)
    }
    cited = {i for ids in cited_run_ids(RESULTS).values() for i in ids}
    assert cited and cited <= runs, sorted(cited - runs)


@pytest.mark.slow
def test_the_restored_store_is_one_described_experiment_per_study_in_order(restored):
    client, _ = restored
    studies = load_studies(REPO / "conf" / "tracking" / "studies.yaml")
    found = sorted(client.search_experiments(), key=lambda e: int(e.experiment_id))
    assert [(e.experiment_id, e.name) for e in found] == [("0", "Default")] + [
        (str(i), s.experiment) for i, s in enumerate(studies, start=1)
    ]
    for exp in found[1:]:
        assert exp.tags.get("mlflow.note.content"), exp.name
        runs = client.search_runs([exp.experiment_id], max_results=50_000)
        ids = {r.info.run_id for r in runs}
        top = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
        names = collections.Counter(r.info.run_name for r in top)
        assert [n for n, k in names.items() if k > 1] == [], exp.name
        # nested runs stay with their parent
        assert all(r.data.tags["mlflow.parentRunId"] in ids for r in runs if r not in top)
        for run in top:
            if run.data.tags.get("tactilegcn.kind") == "sweep":
                assert "best/acc_final" in run.data.metrics, (exp.name, run.info.run_name)
    budget = client.get_experiment_by_name("tactilegcn-paper-budget")
    names = {r.info.run_name for r in client.search_runs([budget.experiment_id])}
    assert "paper_budget" not in names and {"depth5-k0", "depth1-k0", "depth5-k23"} <= names
    depth = client.get_run("71a622133cbc4aa1a472a70f63329c7f")  # the report's first link
    assert depth.data.params["model.depth"] == "1,2,3,4,5,6,7,8,9,10"
    assert "best/acc_final" in depth.data.metrics


@pytest.mark.slow
def test_every_restored_dirty_run_says_what_its_dirt_means(restored):
    client, _ = restored
    dirty = [
        r
        for e in client.search_experiments()
        for r in client.search_runs(
            [e.experiment_id], "tags.`tactilegcn.git.dirty` = 'true'", max_results=50_000
        )
    ]
    assert dirty
    for run in dirty:
        note = run.data.tags["tactilegcn.git.dirty_note"]
        if "tactilegcn.config_key" in run.data.tags:
            assert "outside the code this run executed" in note, run.info.run_id


def _experiment_of(overrides: list[str]) -> str:
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return str(compose(config_name="config", overrides=overrides).tracking.experiment)


def test_every_stage_logs_into_a_study_that_lists_it():
    """New runs land where restored ones do: each stage's runs go to the experiment of a study
    that lists the stage (a sweep's `tracking.experiment=` in dvc.yaml, an experiment config's
    `tracking.experiment`, the stage functions' stage_tracking), and every experiment config
    names a study."""
    import re

    from stores import sqlite_tracking

    from tactilegcn.tracking.store import stage_tracking

    studies = {s.experiment: s for s in load_studies()}
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    seen = collections.defaultdict(set)
    for stage, spec in stages.items():
        cmds = spec["cmd"] if isinstance(spec["cmd"], list) else [spec["cmd"]]
        for cmd in cmds:
            if "train.py" in cmd:
                named = re.findall(r"\+experiment=(\w+)", cmd)
                override = re.findall(r"\btracking\.experiment=([\w-]+)", cmd)
                if override:
                    got = override[0]
                elif named:
                    got = _experiment_of([f"+experiment={named[0]}"])
                else:  # the default experiment, outside every study
                    got = yaml.safe_load((REPO / "params.yaml").read_text())["tracking"][
                        "experiment"
                    ]
                seen[stage].add(got)
    base = sqlite_tracking(Path("unused"))
    for stage in ("generalization", "baselines"):
        seen[stage].add(stage_tracking(base, stage).experiment)
    for path in sorted((REPO / "conf" / "experiment").glob("[!_]*.yaml")):
        seen[f"+experiment={path.stem}"].add(_experiment_of([f"+experiment={path.stem}"]))
    assert {"sweep_depth", "recipe_search", "generalization", "baselines"} <= set(seen)
    for stage, experiments in seen.items():
        for name in experiments:
            assert name in studies, f"{stage}: logs into {name!r}, no study of studies.yaml"
            if not stage.startswith("+"):
                assert stage in studies[name].stages, f"{stage}: {name!r} does not list it"
