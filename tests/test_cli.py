"""The ``tactilegcn`` console script: every subcommand with its help, the stages by their
dvc.yaml names, ``--version``, the global options on either side of the subcommand."""

from __future__ import annotations

import re
import tomllib

import pytest
import yaml

from tactilegcn.cli import COMMANDS, build_parser, main
from tactilegcn.data.schema import READING_COLUMNS
from tactilegcn.stages import STAGES


@pytest.fixture(scope="module")
def dvc_stages(repo_root) -> dict:
    return yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"]


def help_text(capsys, *argv: str) -> str:
    """What ``tactilegcn ARGV`` prints and exits 0 with, its whitespace collapsed."""
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    assert info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_top_level_help_lists_every_subcommand_with_its_line_and_no_markup(capsys):
    text = help_text(capsys, "--help")
    for name, (_, line, aliases) in COMMANDS.items():
        listed = f"{name} ({', '.join(aliases)})" if aliases else name
        assert f"{listed} {line}" in text, name
    assert "``" not in text and ":func:" not in text  # the module docstring's RST stays there
    assert text.startswith("usage: tactilegcn [-h] [--version] [--params PARAMS] [-v] COMMAND")
    assert "--params and -v go before or after the subcommand" in text


def test_version_is_the_package_version(capsys, repo_root):
    version = tomllib.loads((repo_root / "pyproject.toml").read_text())["project"]["version"]
    assert help_text(capsys, "--version") == f"tactilegcn {version}"


@pytest.mark.parametrize(
    ("name", "stage"),
    [(n, s) for s in STAGES for n in (s.name, *s.aliases)],
    ids=[n for s in STAGES for n in (s.name, *s.aliases)],
)
def test_each_stage_subcommand_is_named_as_its_dvc_stage_and_says_what_it_runs(
    capsys, dvc_stages, name, stage
):
    assert stage.name in dvc_stages  # the subcommand's own name is the dvc.yaml stage's
    text = help_text(capsys, name, "--help")
    assert text.startswith(f"usage: tactilegcn {stage.name} [-h] [--params PARAMS] [-v]")
    assert f"{stage.help[0].upper()}{stage.help[1:]}." in text
    assert f"runs what python -m pipeline.{stage.name} runs" in text
    also = f" (also called {', '.join(stage.aliases)})" if stage.aliases else ""
    assert f"The DVC stage {stage.name}{also}:" in text


@pytest.mark.parametrize(
    ("argv", "params", "verbose"),
    [
        (["report"], "params.yaml", False),
        (["--params", "p.yaml", "report"], "p.yaml", False),
        (["report", "--params", "p.yaml", "-v"], "p.yaml", True),
        (["-v", "predict", "in.csv", "--params", "p.yaml"], "p.yaml", True),
        (["--params", "a.yaml", "restore-runs", "--params", "b.yaml"], "b.yaml", False),
        (["export-params", "--params", "ci.yaml", "train=ci"], "ci.yaml", False),
    ],
)
def test_global_options_go_before_or_after_the_subcommand(argv, params, verbose):
    args = build_parser().parse_args(argv)
    assert (args.params, args.verbose) == (params, verbose)


def test_predict_help_names_the_store_the_columns_and_the_calibration_rule(capsys, repo_root):
    # the constant's own line, read rather than imported (importing it loads torch)
    scaling = (repo_root / "src" / "tactilegcn" / "training" / "scaling.py").read_text()
    (MIN_SESSION_GRASPS,) = map(int, re.findall(r"^MIN_SESSION_GRASPS = (\d+) ", scaling, re.M))
    text = help_text(capsys, "predict", "--help")
    uri = yaml.safe_load((repo_root / "params.yaml").read_text())["tracking"]["uri"]
    assert (
        "looked up in the MLflow store that MLFLOW_TRACKING_URI names, else in tracking.uri of "
        f"the --params file (params.yaml's: {uri}, the current folder's mlflow.db)" in text
    )
    assert len(READING_COLUMNS) == 72
    ranges = ", ".join(f"{READING_COLUMNS[i]}..{READING_COLUMNS[i + 23]}" for i in (0, 24, 48))
    assert f"Reads the 72 reading columns {ranges} (integers in 0..4095;" in text
    assert "Writes the input's columns plus p_slip (the probability of a slip) and label" in text
    assert (
        f"by the statistics of at least {MIN_SESSION_GRASPS} unlabeled grasps of that session: "
        f"--calibrate SESSION.csv gives them, else the input is taken as one session and must "
        f"hold at least {MIN_SESSION_GRASPS} rows" in text
    )


def test_calibrate_help_says_what_it_writes_for_what(capsys, repo_root):
    scaling = (repo_root / "src" / "tactilegcn" / "training" / "scaling.py").read_text()
    (MIN_SESSION_GRASPS,) = map(int, re.findall(r"^MIN_SESSION_GRASPS = (\d+) ", scaling, re.M))
    text = help_text(capsys, "calibrate", "--help")
    assert text.startswith("usage: tactilegcn calibrate [-h] [--params PARAMS] [-v] [-o OUTPUT]")
    assert 'the JSON object {"session_mean": [...], "session_std": [...]}, 72 values each' in text
    assert "ready to be the params of an MLflow serving request" in text
    assert f"unlabeled grasps (at least {MIN_SESSION_GRASPS} rows;" in text
