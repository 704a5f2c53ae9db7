"""Training parameters checked before anything trains or is logged.

Two places call this: ``train.py`` on its command line (every value of a sweep list, the
``a..b`` ranges, the launcher name) before Hydra starts, and :func:`check_config` on the
composed configuration before a run or a sweep's parent run is created. A bad value is one
:class:`~tactilegcn.config.views.ConfigError` line naming the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tactilegcn.config.choices import AUGMENTS, CV_METHODS, INITS, LR_SCHEDULES, SCALINGS
from tactilegcn.config.overrides import expand_ranges
from tactilegcn.config.views import ConfigError

K_MAX = 23  # 24 electrodes: k = 23 is the complete graph
BUILTIN_LAUNCHERS = ("basic", "joblib")  # Hydra's own and hydra-joblib-launcher

_OVERRIDE = re.compile(r"^([+~]{0,2})([\w./@-]+)=(.*)$")


def _int_in(lo: int, hi: int | None) -> Callable[[Any], str | None]:
    allowed = f"an integer in {lo}..{hi}" if hi is not None else f"an integer >= {lo}"

    def check(value: Any) -> str | None:
        try:
            number = int(str(value))
        except ValueError:
            return allowed
        if isinstance(value, float) and value != number:
            return allowed
        if number < lo or (hi is not None and number > hi):
            return allowed
        return None

    return check


def _positive_number(value: Any) -> str | None:
    try:
        number = float(str(value))
    except ValueError:
        return "a positive number"
    return None if number > 0 else "a positive number"


def _one_of(names: Sequence[str]) -> Callable[[Any], str | None]:
    """A check against ``names``, read when it runs (a registry: what is registered by then)."""

    def check(value: Any) -> str | None:
        return None if str(value) in names else f"one of {', '.join(names)}"

    return check


def rules() -> dict[str, Callable[[Any], str | None]]:
    """Field -> check (None when the value is allowed, else what is allowed)."""
    return {
        "model.depth": _int_in(1, None),  # at most the composed width schedule's length
        "graph.k": _int_in(0, K_MAX),
        "train.batch_size": _int_in(1, None),
        "train.epochs": _int_in(1, None),
        "train.rounds": _int_in(1, None),
        "train.folds": _int_in(2, None),
        "train.checkpoint_every": _int_in(0, None),
        "train.lr": _positive_number,
        "train.scaling": _one_of(SCALINGS),
        "train.cv": _one_of(CV_METHODS),
        "train.augment": _one_of(AUGMENTS),
        "train.init": _one_of(INITS),
        "train.lr_schedule": _one_of(LR_SCHEDULES),
    }


def _fail(key: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{key}={value}: expected {allowed}")


def launchers(config_dir: str | Path) -> tuple[str, ...]:
    """Launcher names ``hydra/launcher=`` accepts: what Hydra finds (its own, the installed
    launcher plugins: joblib, submitit_local, …) and the project's in ``conf/hydra/launcher``."""
    found = [p.stem for p in (Path(config_dir) / "hydra" / "launcher").glob("*.yaml")]
    try:
        from hydra import initialize_config_dir  # lazy: hydra only when composing conf/
        from hydra.core.global_hydra import GlobalHydra

        if not GlobalHydra.instance().is_initialized():
            with initialize_config_dir(str(Path(config_dir).resolve()), version_base="1.3"):
                loader = GlobalHydra.instance().config_loader()
                found += loader.get_group_options("hydra/launcher")
    except Exception:  # Hydra cannot list them here: the built-in names and conf/ only
        found += list(BUILTIN_LAUNCHERS)
    return tuple(sorted(set(found)))


def check_overrides(argv: Iterable[str], launcher_names: Sequence[str]) -> list[str]:
    """Check ``key=value[,value…]`` overrides of the fields above; ``argv`` with ranges expanded.

    Values that are Hydra functions (``range(…)``, ``choice(…)``) or interpolations pass through
    to Hydra; the composed config is checked again (:func:`check_config`).
    """
    checks = rules()
    out = []
    for arg in argv:
        try:
            (arg,) = expand_ranges([arg])
        except ValueError as exc:
            raise ConfigError(f"{arg}: {exc}") from None
        out.append(arg)
        match = _OVERRIDE.match(arg)
        if not match or match.group(1) == "~":
            continue
        key, value = match.group(2), match.group(3)
        if key == "hydra/launcher":
            if value not in launcher_names:
                raise _fail(key, value, f"one of {', '.join(launcher_names)}")
            continue
        if key not in checks or any(c in value for c in "()[]{}$'\""):
            continue
        for item in value.split(","):
            allowed = checks[key](item.strip())
            if allowed:
                raise _fail(key, item.strip(), allowed)
    return out


def check_config(conf: Mapping[str, Any]) -> None:
    """Check the composed config's fields, and that the graph cache of its k exists."""
    for key, check in rules().items():
        section, name = key.split(".")
        if name not in conf.get(section, {}):
            continue
        value = conf[section][name]
        allowed = check(value)
        if allowed:
            raise _fail(key, value, allowed)
    schedule = conf.get("model", {}).get("width_schedule")
    depth = conf.get("model", {}).get("depth")
    if schedule is not None and depth is not None and int(depth) > len(schedule):
        raise _fail(
            "model.depth", depth, f"an integer in 1..{len(schedule)} (len(model.width_schedule))"
        )
    graph = conf.get("graph", {})
    if "k" in graph and "root" in graph:
        k = int(graph["k"])
        cached = [int(v) for v in graph.get("cache_ks", [])]
        if cached and k not in cached:
            raise _fail("graph.k", k, f"one of graph.cache_ks ({', '.join(map(str, cached))})")
        path = Path(str(graph["root"])) / f"k{k}"
        if not path.is_dir():
            raise ConfigError(
                f"graph.k={k}: no graph cache at {path}; build it with `dvc repro graphs`"
            )


def check_sweep(conf: Mapping[str, Any], overrides: Iterable[str]) -> None:
    """:func:`check_config` for the base config and for every value a sweep override lists."""
    check_config(conf)
    checked = rules()
    for arg in overrides:
        match = _OVERRIDE.match(arg)
        if not match or match.group(2) not in checked or "," not in match.group(3):
            continue
        if any(c in match.group(3) for c in "()[]{}$'\""):
            continue  # Hydra's sweep functions: each job's config is checked when it starts
        section, name = match.group(2).split(".", 1)
        if section not in conf:
            continue
        for value in match.group(3).split(","):
            trial = copy.deepcopy(dict(conf))
            trial[section] = {**trial[section], name: _scalar(value.strip())}
            check_config(trial)


def _scalar(value: str) -> Any:
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value
