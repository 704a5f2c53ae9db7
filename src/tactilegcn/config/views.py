"""Typed views of the pipeline configuration (``params.yaml`` / ``conf/``).

Stages read ``params.yaml`` (or Hydra composes ``conf/``); these helpers turn its sections into
frozen dataclasses and fail with the name of the missing, unknown or malformed key instead of a
bare ``KeyError`` deep inside a stage. Every default lives in ``conf/``: the views have no
defaults of their own, so a key that ``conf/`` lacks is an error, never a silent fallback.

The allowed values of the other choice fields are here too (the floor every wing imports from);
the five that pick an implementation by name (scaling, augment, cv, lr_schedule, init) are the
registries of :mod:`tactilegcn.config.choices`, checked here and in :mod:`.checks`, nowhere
else.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tactilegcn.config.choices import AUGMENTS, CV_METHODS, INITS, LR_SCHEDULES, SCALINGS, Choices
from tactilegcn.errors import ConfigError

SPLITS = ("train", "test")
HEAD_ACTIVATIONS = ("relu", "elu", "tanh")
ORIENTATIONS = ("palm_down", "palm_side", "palm_45")
TEST_GROUPS = ORIENTATIONS + ("all",)  # the test sets scored: each orientation, and all grasps
KNN_AXES = ("x", "y", "z")


def _get(section: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    """``section[key]`` if it has one of the types ``kind`` (``type(None)`` allows null)."""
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
    mirrors: tuple[str, ...]  # local folders tried after base_url, relative to the project root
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
    mirrors = _get(sec, "mirrors", "data", list)
    if any(not isinstance(m, str) or not m for m in mirrors):
        raise ConfigError(f"data.mirrors: expected a list of folder paths, got {mirrors!r}")
    return DataConfig(
        base_url=_get(sec, "base_url", "data", str),
        raw_dir=Path(_get(sec, "raw_dir", "data", str)),
        files=tuple(files),
        mirrors=tuple(mirrors),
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


# ---------------------------------------------------------------------------------------------
# train, model, tracking: what training and logging read, one field per key of conf/


def _number(section: Mapping[str, Any], key: str, where: str) -> float:
    return float(_get(section, key, where, (int, float)))


def _optional_number(section: Mapping[str, Any], key: str, where: str) -> float | None:
    value = _get(section, key, where, (int, float, type(None)))
    return None if value is None else float(value)


def _choice(section: Mapping[str, Any], key: str, where: str, allowed: Choices) -> str:
    return allowed.check(_get(section, key, where, str), f"{where}.{key}")


def _exact_keys(section: Mapping[str, Any], where: str, fields: tuple[str, ...]) -> None:
    """Unknown keys are refused: a typo must not leave the real key at a default."""
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected {', '.join(fields)}")


@dataclass(frozen=True)
class TrainConfig:
    """The ``train`` section: protocol, recipe and where/how to run (``conf/train/``)."""

    profile: str
    rounds: int
    folds: int
    epochs: int
    cv: str
    batch_size: int
    lr: float
    lr_schedule: str
    warmup_epochs: float
    grad_clip: float | None
    weight_decay: float
    init: str
    scaling: str
    augment: str
    noise_counts: tuple[int, ...]
    seed: int
    checkpoint_every: int
    checkpoint_dir: str
    device: str
    threads: int


#: The keys every model section has (the paper's architecture: depth, widths, head); a family's
#: own constructor arguments come on top (``ModelConfig.options``).
MODEL_KEYS = ("_target_", "depth", "width_schedule", "hidden_channels", "head_activation")


@dataclass(frozen=True)
class ModelConfig:
    """The ``model`` section (``conf/model/<name>.yaml``): the class of one member (``_target_``),
    the shared architecture keys, and the family's own constructor arguments (``options``)."""

    depth: int
    width_schedule: tuple[int, ...]
    hidden_channels: int
    head_activation: str | None
    target: str
    options: tuple[tuple[str, Any], ...]

    @property
    def family(self) -> str:
        """The member class's name, lower case (``densegcn``, ``gin``, ``tactilecnn``, ...)."""
        return self.target.rsplit(".", 1)[-1].lower()

    def kwargs(self) -> dict[str, Any]:
        """The member class's constructor arguments (the trainer adds the data's shape)."""
        return {
            "depth": self.depth,
            "width_schedule": list(self.width_schedule),
            "hidden_channels": self.hidden_channels,
            "head_activation": self.head_activation,
            **{key: copy.deepcopy(value) for key, value in self.options},
        }


@dataclass(frozen=True)
class TrackingConfig:
    """The ``tracking`` section: the MLflow store and experiment (``conf/tracking/``)."""

    uri: str
    experiment: str
    artifact_root: str | None
    log_fold_curves: bool
    http_retries: int
    http_backoff_factor: float
    http_timeout_s: float


def _fields(cls: type) -> tuple[str, ...]:
    return tuple(cls.__dataclass_fields__)


def train_config(section: Mapping[str, Any], where: str = "train") -> TrainConfig:
    """Parse a ``train`` section (every key required, none unknown)."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {section!r}")
    _exact_keys(section, where, _fields(TrainConfig))

    def count(key: str, low: int) -> int:
        value = _get(section, key, where, int)
        if value < low:
            raise ConfigError(f"{where}.{key}: expected an integer >= {low}, got {value}")
        return value

    lr = _number(section, "lr", where)
    if not lr > 0:
        raise ConfigError(f"{where}.lr: expected a positive number, got {lr}")
    noise = tuple(_get(section, "noise_counts", where, (list, tuple)))
    if len(noise) != 3 or any(
        not isinstance(a, int) or isinstance(a, bool) or a < 0 for a in noise
    ):
        raise ConfigError(
            f"{where}.noise_counts: expected 3 integers >= 0 (index, middle, thumb), got "
            f"{list(noise)}"
        )
    return TrainConfig(
        profile=_get(section, "profile", where, str),
        rounds=count("rounds", 1),
        folds=count("folds", 2),
        epochs=count("epochs", 1),
        cv=_choice(section, "cv", where, CV_METHODS),
        batch_size=count("batch_size", 1),
        lr=lr,
        lr_schedule=_choice(section, "lr_schedule", where, LR_SCHEDULES),
        warmup_epochs=_number(section, "warmup_epochs", where),
        grad_clip=_optional_number(section, "grad_clip", where),
        weight_decay=_number(section, "weight_decay", where),
        init=_choice(section, "init", where, INITS),
        scaling=_choice(section, "scaling", where, SCALINGS),
        augment=_choice(section, "augment", where, AUGMENTS),
        noise_counts=noise,
        seed=_get(section, "seed", where, int),
        checkpoint_every=count("checkpoint_every", 0),
        checkpoint_dir=_get(section, "checkpoint_dir", where, str),
        device=_get(section, "device", where, str),
        threads=count("threads", 0),
    )


def model_config(section: Mapping[str, Any], where: str = "model") -> ModelConfig:
    """Parse a ``model`` section: the keys of :data:`MODEL_KEYS` required; other keys are the
    family's own, which the member class checks when it is built
    (:func:`tactilegcn.training.members.check_model`)."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {section!r}")
    target = _get(section, "_target_", where, str)
    schedule = tuple(_get(section, "width_schedule", where, (list, tuple)))
    if not schedule or any(
        not isinstance(w, int) or isinstance(w, bool) or w < 1 for w in schedule
    ):
        raise ConfigError(f"{where}.width_schedule: expected positive integers, got {schedule}")
    depth = _get(section, "depth", where, int)
    if not 1 <= depth <= len(schedule):
        raise ConfigError(
            f"{where}.depth={depth}: expected an integer in 1..{len(schedule)} "
            "(len(model.width_schedule))"
        )
    activation = _get(section, "head_activation", where, (str, type(None)))
    if activation is not None and activation not in HEAD_ACTIVATIONS:
        raise ConfigError(
            f"{where}.head_activation: expected null or one of {', '.join(HEAD_ACTIVATIONS)}, "
            f"got {activation!r}"
        )
    options = tuple((key, _frozen(section[key])) for key in section if key not in MODEL_KEYS)
    return ModelConfig(
        depth=depth,
        width_schedule=schedule,
        hidden_channels=_get(section, "hidden_channels", where, int),
        head_activation=activation,
        target=target,
        options=options,
    )


def _frozen(value: Any) -> Any:
    """A config value as an immutable one (lists as tuples), so a ModelConfig stays hashable."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, Mapping):
        return tuple((k, _frozen(v)) for k, v in value.items())
    return value


def tracking_config(section: Mapping[str, Any], where: str = "tracking") -> TrackingConfig:
    """Parse a ``tracking`` section (every key required, none unknown)."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {section!r}")
    _exact_keys(section, where, _fields(TrackingConfig))
    return TrackingConfig(
        uri=_get(section, "uri", where, str),
        experiment=_get(section, "experiment", where, str),
        artifact_root=_get(section, "artifact_root", where, (str, type(None))),
        log_fold_curves=_get(section, "log_fold_curves", where, bool),
        http_retries=_get(section, "http_retries", where, int),
        http_backoff_factor=_number(section, "http_backoff_factor", where),
        http_timeout_s=_number(section, "http_timeout_s", where),
    )


@dataclass(frozen=True)
class RunConfig:
    """A composed, resolved configuration: the plain mapping (logged as params, hashed into the
    config key) and the typed views of what training reads, parsed from it once."""

    conf: dict[str, Any]
    train: TrainConfig
    model: ModelConfig
    graph: GraphConfig
    tracking: TrackingConfig


def resolve(cfg: Any) -> dict[str, Any]:
    """A Hydra/OmegaConf config (or a mapping) as plain, resolved Python data (a copy)."""
    from omegaconf import OmegaConf  # lazy: only callers that hold a Hydra config pay for it

    if OmegaConf.is_config(cfg):
        return OmegaConf.to_container(cfg, resolve=True)
    return copy.deepcopy(dict(cfg))


def run_config(conf: Mapping[str, Any]) -> RunConfig:
    """Parse the train, model, graph and tracking sections of a resolved config."""
    return RunConfig(
        conf=dict(conf),
        train=train_config(_get(conf, "train", "params", Mapping)),
        model=model_config(_get(conf, "model", "params", Mapping)),
        graph=graph_config(conf),
        tracking=tracking_config(_get(conf, "tracking", "params", Mapping)),
    )
