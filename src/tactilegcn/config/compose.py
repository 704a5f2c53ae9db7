"""Compose the Hydra configuration in ``conf/`` into plain data (and into ``params.yaml``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from tactilegcn.files import atomic_path

PARAMS_HEADER = (
    "# Generated from conf/ by `tactilegcn export-params`: edit conf/, then regenerate.\n"
    "# This is what `dvc repro` reads; tests/test_config.py checks it equals conf/ composed.\n"
)


def compose_config(
    config_dir: str | Path = "conf", overrides: Sequence[str] = ()
) -> dict[str, Any]:
    """Compose ``config.yaml`` of ``config_dir`` with overrides, resolved, as plain dicts."""
    from hydra import compose, initialize_config_dir  # lazy: hydra only when composing conf/
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def hydra_settings(config_dir: str | Path = "conf") -> dict[str, Any]:
    """The ``hydra:`` section of ``config.yaml``, unresolved."""
    with open(Path(config_dir) / "config.yaml") as fh:
        return yaml.safe_load(fh).get("hydra", {})


class _ParamsDumper(yaml.SafeDumper):
    """Block-style mappings, one-line lists of scalars: params.yaml stays easy to diff."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, dict | list) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_ParamsDumper.add_representer(list, _represent_list)


def write_params(
    config_dir: str | Path, params_path: str | Path, overrides: Sequence[str] = ()
) -> None:
    """Write the composed configuration (with overrides) as a params file (atomically)."""
    params = compose_config(config_dir, overrides)
    # Hydra's own settings (fixed output dirs, the MLflow sweep callback) travel along, so that
    # `train.py --config-path . --config-name params` (the DVC sweep stages) behaves like conf/.
    params["hydra"] = hydra_settings(config_dir)
    text = yaml.dump(params, Dumper=_ParamsDumper, sort_keys=False, width=200)
    with atomic_path(params_path) as tmp:
        tmp.write_text(PARAMS_HEADER + text)
