"""The top-level pipeline/ package: one entry module per DVC stage, and dvc.yaml runs them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tactilegcn.cli import COMMANDS, build_parser
from tactilegcn.stages import STAGES, find_stage, get_stage

DVC_STAGES = yaml.safe_load((Path(__file__).resolve().parents[1] / "dvc.yaml").read_text())[
    "stages"
]


@pytest.mark.parametrize("stage", STAGES, ids=lambda s: s.name)
def test_each_listed_stage_is_one_dvc_stage_entry_module_function_and_subcommand(repo_root, stage):
    """The one list of stages (tactilegcn.stages) and its naming rule: the dvc.yaml stage of that
    name runs pipeline/<name>.py, which runs the module's <name>_stage; the CLI has <name>."""
    dvc = DVC_STAGES[stage.name]
    commands = dvc["cmd"] if isinstance(dvc["cmd"], list) else [dvc["cmd"]]
    assert f"python -m pipeline.{stage.name}" in commands, commands  # paper_protocol: 3 commands
    entry = repo_root / "pipeline" / f"{stage.name}.py"
    assert f'run("{stage.name}")' in entry.read_text()
    # a stage's own entry module is a dependency: editing it reruns the stage
    assert f"pipeline/{stage.name}.py" in dvc["deps"]
    function = stage.load()
    assert function.__name__ == f"{stage.name}_stage" and function.__module__ == stage.module
    assert COMMANDS[stage.name][1] == stage.help
    args = build_parser().parse_args([stage.name])
    assert args.command == stage.name
    for alias in stage.aliases:  # the older names still run the same stage
        assert find_stage(alias) is stage
        assert build_parser().parse_args([alias]).func is args.func


def test_every_entry_module_and_python_stage_is_listed(repo_root):
    """Nothing beside the list: every pipeline/<name>.py and every dvc.yaml stage that runs
    ``python -m pipeline.<name>`` is a stage of tactilegcn.stages, and no name is used twice."""
    entries = {p.stem for p in (repo_root / "pipeline").glob("*.py")} - {"__init__"}
    runs_entry = {name for name, s in DVC_STAGES.items() if "python -m pipeline." in str(s["cmd"])}
    listed = [s.name for s in STAGES]
    assert entries == runs_entry == set(listed)
    names = listed + [a for s in STAGES for a in s.aliases]
    assert len(names) == len(set(names)), names
    assert not set(names) & (set(COMMANDS) - set(listed))  # no tool shadows a stage
    with pytest.raises(KeyError, match="no stage 'sweep_depth'; the stages: download, graphs"):
        get_stage("sweep_depth")  # a train.py stage has no function


def test_entry_module_reports_a_bad_params_file(repo_root, tmp_path):
    bad = tmp_path / "params.yaml"
    bad.write_text("data: {}\n")
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.download", "--params", str(bad)],
        cwd=repo_root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    assert "tactilegcn download: error:" in proc.stderr and "data" in proc.stderr
    assert "Traceback" not in proc.stderr
