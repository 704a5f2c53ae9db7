"""params.yaml is conf/ composed; config errors name the key."""

from __future__ import annotations

import pytest
import yaml

from tactilegcn.config import ConfigError, data_config, graph_config
from tactilegcn.hydra_conf import compose_config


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
