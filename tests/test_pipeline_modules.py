"""The top-level pipeline/ package: one entry module per DVC stage, and dvc.yaml runs them."""

from __future__ import annotations

import os
import subprocess
import sys

import yaml

STAGE_MODULES = {
    "download": "pipeline.download",
    "graphs": "pipeline.graphs",
    "generalization": "pipeline.generalization",
    "baselines": "pipeline.baselines",
    "report": "pipeline.report",
}


def test_dvc_stages_run_their_pipeline_module(repo_root):
    stages = yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"]
    for stage, module in STAGE_MODULES.items():
        assert stages[stage]["cmd"] == f"python -m {module}", (stage, stages[stage]["cmd"])
        assert (repo_root / (module.replace(".", "/") + ".py")).is_file()
        # a stage's own entry module is a dependency: editing it reruns the stage
        assert f"{module.replace('.', '/')}.py" in stages[stage]["deps"], stage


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
