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
    # the minimum is the model's, and the help says where it comes from (no number as a rule)
    assert (
        "by the statistics of that session's unlabeled grasps, at least the model's own minimum "
        "number (min_calibration, saved in the model by the stage that trained it; a registered "
        "version's calibration tag in MLflow's model registry states it; a model saved before "
        f"minimums existed: {MIN_SESSION_GRASPS}): --calibrate SESSION.csv gives them, else the "
        "input is taken as one session and must hold that many rows; too few are refused with "
        "the minimum named" in text
    )
    assert "at least the model's minimum number of rows" in text  # --calibrate's own help
    assert not re.search(r"at least \d+ (rows|grasps)", text), text


def test_calibrate_help_says_what_it_writes_for_what(capsys, repo_root):
    scaling = (repo_root / "src" / "tactilegcn" / "training" / "scaling.py").read_text()
    (MIN_SESSION_GRASPS,) = map(int, re.findall(r"^MIN_SESSION_GRASPS = (\d+) ", scaling, re.M))
    text = help_text(capsys, "calibrate", "--help")
    assert text.startswith("usage: tactilegcn calibrate [-h] [--params PARAMS] [-v] [-o OUTPUT]")
    assert 'the JSON object {"session_mean": [...], "session_std": [...]}, 72 values each' in text
    assert "ready to be the params of an MLflow serving request" in text
    # the model: --model, else the registered champion, found as predict finds it
    assert (
        "The model: --model URI, else the registered champion "
        "models:/tactilegcn-stability@champion (looked up as predict looks it up: in the MLflow "
        "store of MLFLOW_TRACKING_URI, else of tracking.uri of the --params file)" in text
    )
    assert f"a model saved before minimums existed: {MIN_SESSION_GRASPS})" in text
    assert "unlabeled grasps (at least the model's minimum number of rows;" in text
    assert not re.search(r"at least \d+ (rows|grasps)", text), text
    assert "(default: the registered champion, models:/tactilegcn-stability@champion)" in text


def test_the_serving_port_is_not_the_mlflow_uis(capsys):
    """`mlflow ui` (and the tracking server) take 5000: the project serves a model on another
    port, and calibrate's help names it in the serve command and the invocation URL."""
    from tactilegcn.cli import SERVING_PORT

    assert SERVING_PORT != 5000
    text = help_text(capsys, "calibrate", "--help")
    assert f"mlflow models serve -m URI -p {SERVING_PORT}:" in text
    assert f"POST http://127.0.0.1:{SERVING_PORT}/invocations" in text


def test_the_cli_defaults_are_the_serving_modules():
    """The literals the CLI keeps (importing serving loads mlflow; scaling, torch) are theirs."""
    from tactilegcn.cli import DEFAULT_MINIMUM, DEFAULT_MODEL
    from tactilegcn.tracking.serving import CHAMPION_URI
    from tactilegcn.training.scaling import MIN_SESSION_GRASPS

    assert DEFAULT_MODEL == CHAMPION_URI
    assert DEFAULT_MINIMUM == MIN_SESSION_GRASPS
