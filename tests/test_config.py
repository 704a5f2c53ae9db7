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


@pytest.mark.parametrize("profile", ["laptop", "paper", "ci", "authors", "base"])
def test_every_profile_composes_with_a_valid_recipe(repo_root, profile):
    from tactilegcn.config.views import train_config
    from tactilegcn.training.folds import CV_METHODS
    from tactilegcn.training.loop import SCHEDULES
    from tactilegcn.training.scaling import METHODS

    # the typed view parses it (every key present, none unknown, choices allowed) ...
    train = train_config(compose_config(repo_root / "conf", [f"train={profile}"])["train"])
    # ... and what it allows is what the implementing modules implement
    assert train.scaling in METHODS and train.lr_schedule in SCHEDULES and train.cv in CV_METHODS
    assert train.batch_size >= 1 and train.epochs >= 1 and train.lr > 0


def test_profiles_share_the_base_recipe_and_differ_in_budget(repo_root):
    from tactilegcn.tracking.trials import RECIPE_KEYS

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
