"""train.py's command line: a misspelt key gets the project's answer before Hydra's, and every
form of command line the project itself runs (dvc.yaml, benchmarks/gpu.sh, README) passes."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

import pytest
import yaml

from tactilegcn.config.command_line import check_command_line
from tactilegcn.config.views import ConfigError
from tactilegcn.experiments.trials import winner_overrides

UNKNOWN = [
    (["model.dept=3"], "unknown key model.dept; did you mean model.depth?"),
    # a sweep's key and the a..b sugar: the same answer
    (["-m", "model.dept=1..10", "graph.k=0,1"], "unknown key model.dept; did you mean model.depth"),
    # a misspelt section: matched as a section, the rest of the key kept
    (["modle.depth=3"], "unknown key modle.depth; did you mean model.depth?"),
    # nothing close: the names the section has
    (
        ["model.foo=1"],
        "unknown key model.foo; model has _target_, depth, width_schedule, hidden_channels, "
        "head_activation",
    ),
    # a key of another group option: GIN has model.train_eps, the GCN does not
    (["model.train_eps=true"], "unknown key model.train_eps; model has _target_, depth,"),
    # Hydra's launcher keys exist once the launcher is chosen (basic has none but _target_)
    (["-m", "hydra.launcher.n_jobs=2"], "unknown key hydra.launcher.n_jobs; hydra.launcher has"),
    (
        ["train=ci", "graph.kk=3", "train.epoch=2"],
        "unknown keys graph.kk (did you mean graph.k?), train.epoch (did you mean train.epochs?)",
    ),
]


@pytest.mark.parametrize(("argv", "message"), UNKNOWN, ids=[" ".join(a) for a, _ in UNKNOWN])
def test_an_unknown_key_is_named_with_the_closest_keys(repo_root, argv, message):
    with pytest.raises(ConfigError) as info:
        check_command_line(argv, repo_root)
    assert str(info.value).startswith(message)


GROUP_CHOICES = [
    # a profile that does not exist: the group and its profiles, not the shared base
    (["train=fast"], "train=fast: no such profile; the train profiles are authors, ci, laptop, "
                     "paper"),
    # in a sweep, any value of the list
    (["-m", "train=ci,fast"], "train=fast: no such profile; the train profiles are authors, ci,"),
    (["model=gnc"], "model=gnc: no such option; the model options are cheb, gcn, gin, resgcn, "
                    "sage, tactile_cnn"),
    # a group at another package, an addition: its options, without the _-prefixed base
    (["model@models.gin=gim"], "model@models.gin=gim: no such option; the model options are cheb,"),
    (["+experiment=paper"], "+experiment=paper: no such option; the experiment options are "
                            "authors_partial, paper_budget,"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "message"), GROUP_CHOICES, ids=[" ".join(a) for a, _ in GROUP_CHOICES]
)
def test_a_group_choice_that_does_not_exist_is_one_line_naming_the_options(
    repo_root, argv, message
):
    with pytest.raises(ConfigError) as info:
        check_command_line(argv, repo_root)
    text = str(info.value)
    assert text.startswith(message) and "\n" not in text
    assert "base" not in text.split("; ", 1)[1].split(", ") and "_recipe_protocol" not in text


def test_the_listed_profiles_are_the_files_of_conf_train_but_the_shared_base(repo_root):
    """What the message lists comes from conf/: every train/*.yaml but base.yaml, which the
    profiles start from (`defaults: [base, ...]`)."""
    with pytest.raises(ConfigError) as info:
        check_command_line(["train=fast"], repo_root)
    listed = str(info.value).rsplit(" are ", 1)[1].split(", ")
    files = sorted(p.stem for p in (repo_root / "conf" / "train").glob("*.yaml"))
    assert listed == [f for f in files if f != "base"]
    profiles = [
        yaml.safe_load((repo_root / "conf" / "train" / f"{f}.yaml").read_text()) for f in listed
    ]
    assert any("base" in (cfg.get("defaults") or []) for cfg in profiles)
    # the base itself stays composable (tests compose it), and a good choice passes
    assert check_command_line(["train=base"], repo_root) == ["train=base"]
    assert check_command_line(["-m", "model=gcn,gin", "train=ci"], repo_root)


def test_train_py_refuses_a_profile_that_does_not_exist_in_one_line(repo_root):
    proc = subprocess.run(
        [sys.executable, "train.py", "train=fast"],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == (
        "train.py: error: train=fast: no such profile; the train profiles are authors, ci, "
        "laptop, paper\n"
    )


def dvc_train_commands(repo_root) -> list[list[str]]:
    """Every ``train.py`` command of dvc.yaml as DVC runs it: ``${…}`` from params.yaml,
    ``\\${…}`` kept literal, ``$(tactilegcn recipe-winner …)`` as its output, split as a shell."""
    stages = yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((repo_root / "params.yaml").read_text())

    def param(match: re.Match) -> str:
        node = params
        for part in match.group(1).split("."):
            node = node[part]
        return str(node).lower() if isinstance(node, bool) else str(node)

    def winner(match: re.Match) -> str:
        dirs, keys = match.group(1).split(" --keys ")
        return " ".join(winner_overrides([repo_root / d for d in dirs.split()], keys.split()))

    out = []
    for stage in stages.values():
        for cmd in stage["cmd"] if isinstance(stage["cmd"], list) else [stage["cmd"]]:
            if "train.py" not in cmd:
                continue
            cmd = re.sub(r"(?<!\\)\$\{([\w.]+)\}", param, cmd).replace("\\${", "${")
            cmd = re.sub(r"\$\(tactilegcn recipe-winner ([^)]*)\)", winner, cmd)
            argv = shlex.split(cmd)
            out.append(argv[argv.index("train.py") + 1 :])
    return out


# benchmarks/gpu.sh's four train.py commands (its variables filled in as its CPU run does)
WORK = "/tmp/gpu-work"
STORE = [f"tracking.uri=sqlite:///{WORK}/mlflow.db", f"tracking.artifact_root={WORK}/mlruns"]
GPU_SH = [
    ["train=paper", "train.epochs=2", "train.device=cpu", "train.checkpoint_every=0",
     "graph.root=data/graphs", *STORE, f"hydra.run.dir={WORK}/run"],
    *(
        ["-m", f"hydra/launcher={launcher}", "train=ci", "train.epochs=1", "graph.k=0,3",
         "train.device=cpu", "train.checkpoint_every=0", "graph.root=data/graphs", *STORE,
         f"hydra.sweep.dir={WORK}/multirun-{launcher}"]
        for launcher in ("basic", "stacked")
    ),
    ["-m", "+experiment=paper_protocol_ours", "train.epochs=2", "train.rounds=1",
     "train.device=cpu", "train.checkpoint_every=0", "graph.root=data/graphs", *STORE,
     f"sweep.summary={WORK}/pp-ours", f"hydra.sweep.dir={WORK}/multirun-pp-ours"],
]  # fmt: skip
# README's forms: Hydra's +, ++ and ~, group choices (a swept one: a key of any of its options),
# hydra.* keys, Hydra's own sweep functions, an experiment, Hydra's flags
README = [
    [],
    ["-m", "train=ci", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "train.threads=1",
     "model.depth=1..10", "graph.k=0,1,3", "+train.note=x", "++train.lr=0.01", "~train.grad_clip"],
    ["-m", "model=gcn,gin", "model.train_eps=false", "model.depth=range(1,4)", "graph.k=0,1"],
    # the paper_budget stage's command for a point (tactilegcn.evaluation.paper_budget)
    ["-m", "+experiment=paper_budget", "model.depth=3", "graph.k=0",
     "sweep.summary=results/paper_budget/depth3-k0"],
    ["--cfg", "job", "train.cv=grouped", "hydra.job.chdir=false", "hydra.verbose=true",
     "hydra.run.dir=outputs/x", "sweep.reuse=true"],
]  # fmt: skip
SOURCES = {
    "dvc.yaml": dvc_train_commands,
    "gpu.sh": lambda _: GPU_SH,
    "README": lambda _: README,
}


@pytest.mark.parametrize("source", SOURCES)
def test_every_command_line_the_project_runs_passes(repo_root, source):
    forms = SOURCES[source](repo_root)
    if source == "dvc.yaml":  # the sweeps (GIN's by interpolation), the frozen searches
        assert len(forms) == 12
        assert [a for c in forms for a in c if a.startswith("model=")] == ["model=${models.gin}"]
        assert sum("train.lr=0.003" in c for c in forms) == 2  # the recipe winner's
    for argv in forms:
        expanded = check_command_line(argv, repo_root)
        assert len(expanded) == len(argv), argv  # only a..b values rewritten, nothing dropped


def test_train_py_answers_a_misspelt_key_itself_and_logs_nothing(repo_root, tmp_path):
    env = os.environ | {"MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path}/mlflow.db", "CI": "true"}
    proc = subprocess.run(
        [sys.executable, str(repo_root / "train.py"), "model.dept=3"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr == "train.py: error: unknown key model.dept; did you mean model.depth?\n"
    assert list(tmp_path.iterdir()) == []  # no MLflow store, no Hydra output folder
