"""params.yaml is conf/ composed; config errors name the key."""

from __future__ import annotations

import pytest
import yaml

from tactilegcn.config.compose import compose_config
from tactilegcn.config.views import ConfigError, data_config, graph_config


def test_params_yaml_equals_composed_conf(repo_root, project_params):
    params = dict(project_params)
    hydra_section = params.pop("hydra")
    assert compose_config(repo_root / "conf") == params
    conf = yaml.safe_load((repo_root / "conf" / "config.yaml").read_text())
    assert hydra_section == conf["hydra"]
    assert hydra_section["callbacks"]["mlflow_sweep"]["_target_"].endswith("MlflowSweepCallback")


def test_data_checksums_equal_mirror_sha256sums(mirror_dir, project_params):
    sums = dict(
        reversed(line.split()) for line in (mirror_dir / "SHA256SUMS").read_text().splitlines()
    )
    assert {f.name: f.sha256 for f in data_config(project_params).files} == sums


def test_config_errors_name_the_key(project_params):
    import copy

    bad = copy.deepcopy(project_params)
    del bad["data"]["files"][2]["sha256"]
    with pytest.raises(ConfigError, match=r"data\.files\[2\]: missing key 'sha256'"):
        data_config(bad)
    bad = copy.deepcopy(project_params)
    bad["data"]["files"][0]["rows"] = True
    with pytest.raises(ConfigError, match=r"data\.files\[0\]\.rows: expected int"):
        data_config(bad)
    bad = copy.deepcopy(project_params)
    bad["graph"]["knn_axes"] = ["x", "w"]
    with pytest.raises(ConfigError, match="graph.knn_axes"):
        graph_config(bad)
    bad["graph"]["knn_axes"] = ["x", "z"]
    bad["graph"]["cache_ks"] = [0, 24]
    with pytest.raises(ConfigError, match="0..23, got 24"):
        graph_config(bad)


def test_data_mirrors_must_be_a_list_of_folders(project_params):
    import copy

    bad = copy.deepcopy(project_params)
    bad["data"]["mirrors"] = "../shared/biotacsp-stability-set-v2"  # a string, not a list
    with pytest.raises(ConfigError, match=r"data\.mirrors: expected list, got str"):
        data_config(bad)
    bad["data"]["mirrors"] = ["../shared/biotacsp-stability-set-v2", ""]
    with pytest.raises(ConfigError, match=r"data\.mirrors: expected a list of folder paths"):
        data_config(bad)
    del bad["data"]["mirrors"]
    with pytest.raises(ConfigError, match=r"data: missing key 'mirrors'"):
        data_config(bad)


@pytest.mark.parametrize("profile", ["laptop", "paper", "ci", "authors", "base"])
def test_every_profile_composes_with_a_valid_recipe(repo_root, profile):
    from tactilegcn.config.views import train_config

    # the typed view parses it: every key present, none unknown, choices allowed
    train = train_config(compose_config(repo_root / "conf", [f"train={profile}"])["train"])
    assert train.batch_size >= 1 and train.epochs >= 1 and train.lr > 0


def test_every_allowed_choice_is_implemented():
    """The config's choice lists live in config/views.py; each value must run in the module
    that implements it (a name added there alone fails here)."""
    import numpy as np
    import torch

    from tactilegcn.config.views import CV_METHODS, HEAD_ACTIVATIONS, INITS, LR_SCHEDULES, SCALINGS
    from tactilegcn.models.stacked_gcn import StackedDenseGCN
    from tactilegcn.training.folds import cv_folds
    from tactilegcn.training.loop import lr_factor
    from tactilegcn.training.scaling import apply_scaler, fit_scaler, grasp_features

    readings = torch.randint(0, 4096, (40, 24, 3)).float()
    sessions = ["a"] * 20 + ["b"] * 20
    for method in SCALINGS:
        features = grasp_features(readings, method, sessions)
        assert torch.isfinite(apply_scaler(features, fit_scaler(features, method))).all(), method
    for schedule in LR_SCHEDULES:
        assert 0 < lr_factor(3, 10, schedule, warmup_steps=2) <= 1, schedule
    labels, groups = np.array([0, 1] * 20), np.repeat(np.arange(10), 4)
    for method in CV_METHODS:
        folds = cv_folds(labels, 1, 5, 0, method=method, groups=groups, sessions=sessions)
        assert len(folds) == (2 if method == "session" else 5), method
    for init in INITS:
        StackedDenseGCN(2, widths=(8,)).reset_parameters(
            torch.Generator().manual_seed(0), init=init
        )
    for activation in HEAD_ACTIVATIONS:
        StackedDenseGCN(2, widths=(8,), head_activation=activation)


def test_profiles_share_the_base_recipe_and_differ_in_budget(repo_root):
    from tactilegcn.experiments.trials import RECIPE_KEYS

    base = compose_config(repo_root / "conf", ["train=base"])["train"]
    budgets = {}
    for profile in ("laptop", "paper", "ci"):
        train = compose_config(repo_root / "conf", [f"train={profile}"])["train"]
        assert {k: train[k] for k in RECIPE_KEYS} == {k: base[k] for k in RECIPE_KEYS}
        budgets[profile] = (train["rounds"], train["folds"], train["epochs"])
    assert budgets["paper"] == (10, 5, 512)  # the paper's protocol
    assert budgets["ci"][2] < budgets["laptop"][2] < budgets["paper"][2]


def test_authors_profile_is_their_code(repo_root):
    # ../shared/reference/README.md: batch 1, raw readings, Adam wd 5e-4, 512 epochs,
    # 10 x 5-fold random CV; the paper's lr 0.01 (their code's 1e-4 one override away)
    train = compose_config(repo_root / "conf", ["train=authors"])["train"]
    assert (train["batch_size"], train["scaling"], train["weight_decay"]) == (1, "none", 5e-4)
    assert (train["rounds"], train["folds"], train["epochs"], train["cv"]) == (10, 5, 512, "random")
    assert (train["lr"], train["lr_schedule"], train["warmup_epochs"]) == (0.01, "constant", 0)
    assert train["init"] == "glorot" and train["grad_clip"] is None
    assert (
        compose_config(repo_root / "conf", ["train=authors", "train.lr=1e-4"])["train"]["lr"]
        == 1e-4
    )


@pytest.mark.parametrize(
    "experiment",
    [
        "recipe_search_a",
        "recipe_search_a23",
        "recipe_search_b",
        "recipe_search_b23",
        "recipe_search_b1",
        "recipe_search_b1_23",
        "authors_partial",
    ],
)
def test_experiment_configs_compose_with_their_sweeps(repo_root, experiment):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(repo_root / "conf"), version_base="1.3"):
        cfg = compose(
            config_name="config", overrides=[f"+experiment={experiment}"], return_hydra_config=True
        )
    params = dict(cfg.hydra.sweeper.params)
    assert params and cfg.sweep.summary_format == "trials"
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    if experiment.startswith("recipe_search"):
        # the search's objective: grouped folds with a seed the reported sweeps do not use
        assert cfg.train.cv == "grouped" and cfg.train.seed != 0
        assert "model.depth" in params and cfg.sweep.summary.startswith("results/recipe_search/")
        assert cfg.sweep.summary.endswith("/" + experiment[len("recipe_search_") :])
        assert params.get("graph.k", "0") == ("23" if experiment.endswith("23") else "0")
        assert "train.lr" in params or "train.batch_size" in params
    else:
        assert cfg.train.batch_size == 1 and cfg.train.scaling == "none"
        assert params == {"train.lr": "0.01,0.0001"}


# --- typed views of train, model and tracking: every default in conf/, none in code ---------


def _composed(repo_root, *overrides):
    return compose_config(repo_root / "conf", list(overrides))


def test_typed_views_have_no_defaults_of_their_own():
    import dataclasses

    from tactilegcn.config.views import ModelConfig, TrackingConfig, TrainConfig

    for cls in (TrainConfig, ModelConfig, TrackingConfig):
        defaults = [
            f.name
            for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        ]
        assert not defaults, f"{cls.__name__} invents defaults for {defaults}: they belong in conf/"


@pytest.mark.parametrize(
    "overrides",
    [(), ("train=ci",), ("train=paper",), ("train=authors",), ("tracking=server",)],
)
def test_typed_views_hold_exactly_what_conf_composes(repo_root, overrides):
    import dataclasses

    from tactilegcn.config.views import run_config

    conf = _composed(repo_root, *overrides)
    run = run_config(conf)
    for name in ("train", "model", "tracking"):
        view = dataclasses.asdict(getattr(run, name))
        if name == "model":  # `_target_` and the family's own keys: held as target and options
            view["_target_"] = view.pop("target")
            view.update(dict(view.pop("options")))
        assert set(view) == set(conf[name]), name  # one field per key, both ways
        for key, value in conf[name].items():
            got = view[key]
            assert (list(got) if isinstance(got, tuple) else got) == value, f"{name}.{key}"
    from tactilegcn.training.members import model_widths

    assert model_widths(run.model) == tuple(
        conf["model"]["width_schedule"][: conf["model"]["depth"]]
    )


def test_composed_conf_and_params_yaml_give_the_same_typed_config(repo_root, project_params):
    from tactilegcn.config.views import run_config

    composed, committed = run_config(_composed(repo_root)), run_config(project_params)
    for name in ("train", "model", "tracking", "graph"):
        assert getattr(composed, name) == getattr(committed, name), name


def test_typed_views_refuse_missing_unknown_and_bad_values(project_params):
    from tactilegcn.config.views import model_config, tracking_config, train_config

    train = dict(project_params["train"])
    del train["init"]
    with pytest.raises(ConfigError, match="train: missing key 'init'"):
        train_config(train)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['lrr'\]"):
        train_config({**project_params["train"], "lrr": 0.1})
    with pytest.raises(ConfigError, match="train.scaling: expected one of"):
        train_config({**project_params["train"], "scaling": "robust"})
    with pytest.raises(ConfigError, match="train.folds: expected an integer >= 2"):
        train_config({**project_params["train"], "folds": 1})
    with pytest.raises(ConfigError, match=r"model.depth=11: expected an integer in 1..10"):
        model_config({**project_params["model"], "depth": 11})
    with pytest.raises(ConfigError, match="tracking.log_fold_curves: expected bool"):
        tracking_config({**project_params["tracking"], "log_fold_curves": "yes"})


def test_no_code_falls_back_to_a_default_of_train_model_or_tracking(repo_root, project_params):
    """A ``.get("<key>", <default>)`` (or ``.get(key) or default``) on a train/model/tracking key
    would be a second default beside conf/'s: the code reads the typed views instead."""
    import ast

    keys = {k for s in ("train", "model", "tracking") for k in project_params[s]}

    def key_get(node: ast.AST) -> str | None:
        is_get = (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and node.args[0].value in keys
        )
        return node.args[0].value if is_get else None

    found = []
    for path in sorted((repo_root / "src").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            where = f"{path.relative_to(repo_root)}:{getattr(node, 'lineno', 0)}"
            if (key := key_get(node)) and len(node.args) + len(node.keywords) > 1:
                found.append(f"{where}: .get({key!r}, <default>)")
            elif (
                isinstance(node, ast.BoolOp)
                and isinstance(node.op, ast.Or)
                and (key := key_get(node.values[0]))
            ):
                found.append(f"{where}: .get({key!r}) or <default>")
    assert not found, "\n".join(found)


def test_the_fallback_scan_finds_fallbacks(tmp_path, project_params):
    # mutation check of the scan above, on a file with both kinds of fallback
    src = tmp_path / "src"
    src.mkdir()
    (src / "bad.py").write_text(
        'def f(cfg):\n    return cfg.get("init", "glorot"), cfg.get("warmup_epochs") or 0\n'
    )
    with pytest.raises(AssertionError, match=r"(?s)'init', <default>.*'warmup_epochs'\) or"):
        test_no_code_falls_back_to_a_default_of_train_model_or_tracking(tmp_path, project_params)
