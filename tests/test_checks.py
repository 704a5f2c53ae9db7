"""Bad training parameters stop before anything trains or is logged, in one line."""

from __future__ import annotations

import pytest
from test_failures import start_train

from tactilegcn.config.checks import check_config, check_overrides, check_sweep, launchers
from tactilegcn.config.views import ConfigError

LAUNCHERS = ("basic", "joblib", "slurm")

BAD = [
    # the upper bound is the composed config's len(model.width_schedule): check_sweep's
    ("model.depth=0", "model.depth=0: expected an integer >= 1"),
    ("model.depth=1..3,-2", "model.depth=-2: expected an integer >= 1"),
    ("model.depth=two", "model.depth=two: expected an integer >= 1"),
    ("model.depth=2.5", "model.depth=2.5: expected an integer >= 1"),
    ("graph.k=-1", "graph.k=-1: expected an integer in 0..23"),
    ("graph.k=0,1,24", "graph.k=24: expected an integer in 0..23"),
    (
        "train.scaling=robust",
        "train.scaling=robust: expected one of minmax, zscore, none, per_grasp, "
        "per_session, per_session_grasp, per_session_robust, per_session_grasp_robust",
    ),
    ("train.cv=loso", "train.cv=loso: expected one of random, grouped, session"),
    ("train.init=xavier", "train.init=xavier: expected one of glorot, kaiming"),
    ("train.lr_schedule=step", "train.lr_schedule=step: expected one of constant, cosine"),
    ("train.batch_size=0", "train.batch_size=0: expected an integer >= 1"),
    ("train.epochs=-3", "train.epochs=-3: expected an integer >= 1"),
    ("train.rounds=0", "train.rounds=0: expected an integer >= 1"),
    ("train.folds=1", "train.folds=1: expected an integer >= 2"),
    ("train.checkpoint_every=-1", "train.checkpoint_every=-1: expected an integer >= 0"),
    ("train.lr=0", "train.lr=0: expected a positive number"),
    ("hydra/launcher=ray", "hydra/launcher=ray: expected one of basic, joblib, slurm"),
    (
        "model.depth=5..1",
        "model.depth=5..1: empty range '5..1': the end must not be below the start",
    ),
]


@pytest.mark.parametrize(("arg", "message"), BAD, ids=[a for a, _ in BAD])
def test_each_bad_override_is_one_named_line(arg, message):
    with pytest.raises(ConfigError) as info:
        check_overrides(["-m", "train=ci", arg], LAUNCHERS)
    assert str(info.value) == message


def test_good_overrides_pass_with_ranges_expanded():
    argv = ["-m", "model.depth=1..3", "graph.k=0,23", "train.lr=1e-4", "hydra/launcher=joblib"]
    assert check_overrides([*argv, "train.batch_size=1", "~train.grad_clip"], LAUNCHERS) == [
        "-m",
        "model.depth=1,2,3",
        "graph.k=0,23",
        "train.lr=1e-4",
        "hydra/launcher=joblib",
        "train.batch_size=1",
        "~train.grad_clip",
    ]
    # Hydra's own sweep functions are left to Hydra (each job's config is checked at its start)
    assert check_overrides(["model.depth=range(1,12)"], LAUNCHERS) == ["model.depth=range(1,12)"]


def test_launchers_are_hydra_s_its_plugins_and_the_project_s(repo_root):
    found = launchers(repo_root / "conf")
    assert set(LAUNCHERS) <= set(found)  # basic (Hydra), joblib (plugin), slurm (conf/)
    assert "stacked" in found  # conf/hydra/launcher/stacked.yaml (tactilegcn's own plugin)
    try:
        import hydra_plugins.hydra_submitit_launcher  # noqa: F401
    except ImportError:
        return
    assert {"submitit_local", "submitit_slurm"} <= set(found)


def composed(graph_root, **train):
    return {
        "model": {"depth": 5, "width_schedule": [8, 8, 16, 16, 32]},
        "graph": {"k": 3, "cache_ks": [0, 3], "root": str(graph_root)},
        "train": {"batch_size": 64, "epochs": 2, "scaling": "zscore", **train},
    }


def test_composed_config_is_checked_with_its_caches(graph_root, tmp_path):
    check_config(composed(graph_root))  # k0 and k3 are built in the tests' graph root
    with pytest.raises(ConfigError, match=r"^train.epochs=0: expected an integer >= 1$"):
        check_config(composed(graph_root, epochs=0))
    conf = composed(graph_root)
    conf["model"]["depth"] = 6
    bound = r"model.depth=6: expected an integer in 1..5 \(len\(model.width"
    with pytest.raises(ConfigError, match=bound):
        check_config(conf)
    ten = composed(graph_root)  # the paper's schedule, 10 widths: depth 11 is one too many
    ten["model"]["width_schedule"] = [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
    with pytest.raises(ConfigError, match=r"^model.depth=11: expected an integer in 1..10 \("):
        check_sweep(ten, check_overrides(["-m", "model.depth=1..3,11"], LAUNCHERS)[1:])
    with pytest.raises(ConfigError, match=r"graph.k=5: expected one of graph.cache_ks \(0, 3\)"):
        check_sweep(composed(graph_root), ["graph.k=0,5"])
    empty = composed(tmp_path)
    with pytest.raises(ConfigError, match=f"graph.k=3: no graph cache at {tmp_path}/k3"):
        check_config(empty)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-m", "model.depth=1..11"], "model.depth=11: expected an integer in 1..10"),
        (["-m", "hydra/launcher=ray"], "hydra/launcher=ray: expected one of basic"),
        (["-m", "graph.k=0,5", "graph.cache_ks=[0,3]"], "graph.k=5: expected one of graph.cache"),
        (["graph.k=3", "graph.root=missing"], "graph.k=3: no graph cache at missing/k3"),
    ],
    ids=["range", "launcher", "sweep-cache", "run-cache"],
)
@pytest.mark.slow
def test_train_py_refuses_before_any_run(repo_root, graph_root, tmp_path, args, message):
    proc = start_train(repo_root, graph_root, tmp_path, *args)  # args' graph.root wins
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2, stderr[-2000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"train.py: error: {message}"), stderr[-2000:]
    assert "Traceback" not in stderr
    assert not (tmp_path / "mlflow.db").exists()  # no MLflow run (not even a store)
    assert not (tmp_path / "multirun").exists()
