"""Typed views of the pipeline configuration (``params.yaml`` / ``conf/``).

Stages read ``params.yaml``; these helpers turn its sections into dataclasses and fail with the
name of the missing or malformed key instead of a bare ``KeyError`` deep inside a stage.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

SPLITS = ("train", "test")
ORIENTATIONS = ("palm_down", "palm_side", "palm_45")
KNN_AXES = ("x", "y", "z")


class ConfigError(ValueError):
    """A configuration value is missing or has the wrong type or value."""


def _get(section: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in section:
        raise ConfigError(f"{where}: missing key '{key}'")
    value = section[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    # bool is an int subclass: a YAML `true` must not pass as a count.
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        names = "/".join(k.__name__ for k in kinds)
        raise ConfigError(f"{where}.{key}: expected {names}, got {type(value).__name__} {value!r}")
    return value


@dataclass(frozen=True)
class DataFile:
    """One CSV of the dataset with its identity (sha256) and the paper's counts for it."""

    name: str
    split: str
    orientation: str
    sha256: str
    rows: int
    stable: int
    slip: int
    objects: int


@dataclass(frozen=True)
class DataConfig:
    base_url: str
    raw_dir: Path
    files: tuple[DataFile, ...]
    retries: int = 4
    backoff_s: float = 1.0
    timeout_s: float = 60.0

    def files_of(self, split: str) -> tuple[DataFile, ...]:
        """Files of one split, in configuration order."""
        if split not in SPLITS:
            raise ConfigError(f"unknown split {split!r}; expected one of {SPLITS}")
        return tuple(f for f in self.files if f.split == split)


@dataclass(frozen=True)
class GraphConfig:
    k: int
    manual_symmetric: bool
    knn_axes: tuple[str, ...]
    cache_ks: tuple[int, ...]
    root: Path


def data_config(params: Mapping[str, Any]) -> DataConfig:
    """Parse the ``data`` section."""
    sec = _get(params, "data", "params", Mapping)
    files = []
    for i, entry in enumerate(_get(sec, "files", "data", list)):
        where = f"data.files[{i}]"
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {entry!r}")
        f = DataFile(
            name=_get(entry, "name", where, str),
            split=_get(entry, "split", where, str),
            orientation=_get(entry, "orientation", where, str),
            sha256=_get(entry, "sha256", where, str).lower(),
            rows=_get(entry, "rows", where, int),
            stable=_get(entry, "stable", where, int),
            slip=_get(entry, "slip", where, int),
            objects=_get(entry, "objects", where, int),
        )
        if f.split not in SPLITS:
            raise ConfigError(f"{where}.split: expected one of {SPLITS}, got {f.split!r}")
        if f.orientation not in ORIENTATIONS:
            raise ConfigError(
                f"{where}.orientation: expected one of {ORIENTATIONS}, got {f.orientation!r}"
            )
        if len(f.sha256) != 64 or any(c not in "0123456789abcdef" for c in f.sha256):
            raise ConfigError(f"{where}.sha256: expected 64 hex digits, got {f.sha256!r}")
        if f.stable + f.slip != f.rows:
            raise ConfigError(f"{where}: stable + slip ({f.stable} + {f.slip}) != rows ({f.rows})")
        files.append(f)
    names = [f.name for f in files]
    if len(set(names)) != len(names):
        raise ConfigError(f"data.files: duplicate file names in {names}")
    return DataConfig(
        base_url=_get(sec, "base_url", "data", str),
        raw_dir=Path(_get(sec, "raw_dir", "data", str)),
        files=tuple(files),
        retries=_get(sec, "retries", "data", int),
        backoff_s=float(_get(sec, "backoff_s", "data", (int, float))),
        timeout_s=float(_get(sec, "timeout_s", "data", (int, float))),
    )


def graph_config(params: Mapping[str, Any]) -> GraphConfig:
    """Parse the ``graph`` section."""
    sec = _get(params, "graph", "params", Mapping)
    axes = tuple(_get(sec, "knn_axes", "graph", list))
    if not axes or len(set(axes)) != len(axes) or any(a not in KNN_AXES for a in axes):
        raise ConfigError(f"graph.knn_axes: expected distinct axes from {KNN_AXES}, got {axes}")
    ks = tuple(_get(sec, "cache_ks", "graph", list))
    for k in (*ks, sec.get("k")):
        if not isinstance(k, int) or isinstance(k, bool) or not 0 <= k <= 23:
            raise ConfigError(f"graph: k values must be integers in 0..23, got {k!r}")
    return GraphConfig(
        k=_get(sec, "k", "graph", int),
        manual_symmetric=_get(sec, "manual_symmetric", "graph", bool),
        knn_axes=axes,
        cache_ks=ks,
        root=Path(_get(sec, "root", "graph", str)),
    )


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    """Read a params file (the composed configuration) as plain Python data."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: params file not found (run from the project root?)")
    with open(path) as fh:
        params = yaml.safe_load(fh)
    if not isinstance(params, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return params
