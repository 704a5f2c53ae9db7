"""What each DVC stage depends on is what its code imports, and the config key hashes exactly the
training code: derived from the import closure (tactilegcn.closure), never hand-picked."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from tactilegcn.closure import import_closure
from tactilegcn.experiments.identity import code_digest
from tactilegcn.stage_deps import (
    is_code,
    param_keys,
    rewrite_deps,
    stage_code_deps,
    stage_entries,
)

REPO = Path(__file__).resolve().parents[1]
STAGES = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
PARAMS = yaml.safe_load((REPO / "params.yaml").read_text())


def missing_and_extra(stage: dict) -> tuple[list[str], list[str]]:
    declared = {d for d in stage.get("deps", []) if is_code(d)}
    derived = set(stage_code_deps(stage["cmd"], PARAMS, REPO, param_keys(stage)))
    return sorted(derived - declared), sorted(declared - derived)


@pytest.mark.parametrize("name", sorted(STAGES))
def test_stage_lists_exactly_the_code_it_imports(name):
    missing, extra = missing_and_extra(STAGES[name])
    assert not missing and not extra, (
        f"dvc.yaml stage {name}: missing {missing}, not imported {extra}; "
        "run `python -m tactilegcn.stage_deps --write`"
    )


def test_a_missing_dependency_is_caught():
    # mutation check: drop one module the report stage imports from a copy of its deps
    stage = dict(STAGES["report"])
    stage["deps"] = [d for d in stage["deps"] if d != "src/tactilegcn/report/sections/depth.py"]
    missing, extra = missing_and_extra(stage)
    assert missing == ["src/tactilegcn/report/sections/depth.py"] and not extra


def test_entries_come_from_the_command():
    sweep = stage_entries(STAGES["sweep_depth"]["cmd"], PARAMS)
    # train.py, and the sweep callback Hydra instantiates from params.yaml
    assert sweep == ["train.py", "tactilegcn.experiments.sweep"]
    # a pipeline/ entry runs its stage's function (tactilegcn.stages), whose module no import shows
    assert stage_entries("python -m pipeline.report", PARAMS) == [
        "pipeline/report.py",
        "tactilegcn.report.build",
    ]
    recipe = stage_entries(STAGES["recipe_search"]["cmd"], PARAMS)
    assert "tactilegcn.cli" in recipe  # `$(tactilegcn recipe-winner ...)`
    stacked = stage_entries("python train.py -m hydra/launcher=stacked", PARAMS)
    assert "hydra_plugins.tactilegcn_launcher.stacked_launcher" in stacked
    # a stage module that runs train.py as a subprocess declares it (SUBPROCESSES)
    budget = stage_entries(STAGES["paper_budget"]["cmd"], PARAMS, REPO)
    assert budget == [
        "pipeline/paper_budget.py",
        "tactilegcn.evaluation.paper_budget",
        "train.py",
        "tactilegcn.experiments.sweep",
    ]


def test_closure_follows_function_level_and_from_package_imports(tmp_path):
    pkg = tmp_path / "src" / "toy"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from toy.b import g\n    return g()\n")
    (pkg / "b.py").write_text("from toy.sub import c\nimport json\n")
    (pkg / "sub" / "c.py").write_text("from . import d\n")
    (pkg / "sub" / "d.py").write_text("")
    (pkg / "unused.py").write_text("")
    (tmp_path / "main.py").write_text("import toy.a\n")
    got = [p.as_posix() for p in import_closure(["main.py"], tmp_path)]
    assert got == [
        "main.py",
        "src/toy/__init__.py",
        "src/toy/a.py",
        "src/toy/b.py",
        "src/toy/sub/__init__.py",
        "src/toy/sub/c.py",
        "src/toy/sub/d.py",
    ]


def test_rewrite_replaces_code_deps_and_keeps_the_rest():
    text = (
        "stages:\n  a:\n    cmd: python -m pipeline.a\n    deps:\n      - data/x\n"
        "      - src/old.py\n      - pipeline/a.py\n    # keep me\n    outs:\n      - out\n"
    )
    new = rewrite_deps(text, {"a": ["pipeline/a.py", "src/new.py"]})
    assert yaml.safe_load(new)["stages"]["a"]["deps"] == ["data/x", "pipeline/a.py", "src/new.py"]
    assert "# keep me" in new


def copy_code(tmp_path: Path) -> Path:
    root = tmp_path / "checkout"
    shutil.copytree(REPO / "src", root / "src", ignore=shutil.ignore_patterns("*.egg-info"))
    shutil.copy(REPO / "train.py", root / "train.py")
    return root


def test_config_key_code_is_the_training_closure_only(tmp_path):
    root = copy_code(tmp_path)
    closure = {p.as_posix() for p in import_closure(["train.py"], root)}
    assert "src/tactilegcn/training/cv.py" in closure
    assert not any(p.startswith("src/tactilegcn/report/") for p in closure)
    before = code_digest(root)
    assert before == code_digest(REPO)  # relative paths: where the checkout lies does not count
    with open(root / "src/tactilegcn/report/sections/depth.py", "a") as fh:
        fh.write("\n# a prose fix in the report\n")
    assert code_digest(root) == before  # report edits keep sweep.reuse working
    with open(root / "src/tactilegcn/training/cv.py", "a") as fh:
        fh.write("\n# a change to the trainer\n")
    assert code_digest(root) != before  # mutation check: training edits change the key


def test_a_stage_depends_on_the_model_families_its_params_name():
    """A family is built from `_target_`, which no import statement shows: the stages that read
    the families' config depend on their modules; the GCN-only stages on the GCN's class alone
    (models/dense.py: it declares the stacked twin that trains it)."""
    gcn = "src/tactilegcn/models/dense.py"
    families = {
        "src/tactilegcn/models/gin.py",
        "src/tactilegcn/models/sage.py",
        "src/tactilegcn/models/cheb.py",
        "src/tactilegcn/models/resgcn.py",
        "src/tactilegcn/models/tactile_cnn.py",
        "src/tactilegcn/data/tactile_image.py",
    }
    deps = {
        n: set(stage_code_deps(s["cmd"], PARAMS, REPO, param_keys(s))) for n, s in STAGES.items()
    }
    assert families | {gcn} <= deps["baselines"]
    assert {"src/tactilegcn/models/gin.py", gcn} <= deps["sweep_gin_connectivity"]
    assert not deps["sweep_gin_connectivity"] & (families - {"src/tactilegcn/models/gin.py"})
    for name in ("sweep_depth", "sweep_connectivity", "generalization"):
        assert gcn in deps[name] and not deps[name] & families, name
