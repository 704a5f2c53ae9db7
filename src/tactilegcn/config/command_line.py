"""``train.py``'s command line checked before Hydra runs it, keys included.

Hydra answers a misspelt key (``model.dept=3``) with "To append to your config use
+model.dept=3", which would add a key that nothing reads. :func:`check_command_line` first runs
the value checks of :func:`~tactilegcn.config.checks.check_overrides` (``a..b`` ranges expanded),
then composes the configuration the command line names as Hydra will (its config path and name,
its group choices such as ``model=gin`` or ``hydra/launcher=joblib``, its ``+``/``++`` additions
and ``~`` deletions; a sweep's first value, and each value of a swept group) and checks that every
plain ``key=value`` names a key there: "unknown key model.dept; did you mean model.depth?".
A group choice that does not exist (``train=fast``) is one line naming the group and its options
(:func:`check_group_choices`), where Hydra prints a multi-line error that also lists the shared
bases (``train/base.yaml``) as if they were choices. Whatever Hydra itself rejects otherwise (bad
syntax) is left for Hydra to report. Hydra and OmegaConf only: nothing here loads torch or MLflow.
"""

from __future__ import annotations

import argparse
import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tactilegcn.config.checks import check_overrides, launchers
from tactilegcn.config.overrides import expand_ranges
from tactilegcn.config.views import ConfigError

# Hydra's flags that print something and exit, or rerun a pickled job: nothing to check
_HYDRA_ONLY = ("help", "hydra_help", "shell_completion", "info", "experimental_rerun")


def check_command_line(argv: Sequence[str], script_dir: str | Path) -> list[str]:
    """``argv`` (without the program name) checked, with ``a..b`` ranges expanded.

    ``script_dir``: the folder of the ``@hydra.main`` script (``--config-path`` is relative to
    it, ``conf/`` by default). Raises :class:`ConfigError` for a bad value or an unknown key.
    """
    script_dir = Path(script_dir)
    args = _hydra_args(argv)
    skip = args is None or args.config_dir is not None or any(getattr(args, a) for a in _HYDRA_ONLY)
    checked = check_overrides(argv, launchers(script_dir / "conf"))
    if not skip:
        from hydra import initialize_config_dir  # lazy: hydra only for train.py

        config_dir = (script_dir / (args.config_path or "conf")).resolve()
        with initialize_config_dir(str(config_dir), version_base="1.3"):
            check_group_choices(expand_ranges(args.overrides))
            check_keys(expand_ranges(args.overrides), args.config_name or "config")
    return checked


#: what a group's options are called in messages (default: option)
GROUP_WORDS = {"train": "profile"}
#: options a group's choices start from (``defaults: [base, _self_]``), not choices of their own:
#: Hydra accepts ``train=base``, but it lists no budget of its own (tests compose it); an option
#: whose name starts with ``_`` (``experiment/_recipe_protocol``) is one too
SHARED_BASES = {"train": ("base",)}


def check_group_choices(overrides: Sequence[str]) -> None:
    """Every group choice of ``overrides`` (``train=ci``, ``-m model=gcn,gin``,
    ``+experiment=x``, ``model@models.gin=gin``) names an option of its group.

    Hydra must be initialised on the config folder. Raises :class:`ConfigError` in one line
    naming the choice, the group and its options, without the shared bases
    (:func:`group_choices`), where Hydra prints a multi-line error listing them all.
    """
    from hydra.core.global_hydra import GlobalHydra  # lazy: hydra only for train.py
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception:  # Hydra's grammar refuses it: Hydra says so in its own words
        return
    lines = [o.input_line for o in parsed if o.key_or_group == "hydra.searchpath"]
    loader = GlobalHydra.instance().config_loader()
    for override in parsed:
        group = override.key_or_group
        if "." in group or override.type == OverrideType.DEL or override.is_interval_sweep():
            continue
        options = loader.get_group_options(group, overrides=lines)
        if not options:
            continue  # a plain key, not a group
        if override.is_sweep_override():
            values = list(override.sweep_string_iterator())
        else:
            values = [override.value()]
        for value in values:
            if isinstance(value, str) and value not in options:
                word = GROUP_WORDS.get(group, "option")
                key = override.input_line.split("=", 1)[0]
                choices = ", ".join(group_choices(group, options))
                raise ConfigError(
                    f"{key}={value}: no such {word}; the {group} {word}s are {choices}"
                )


def group_choices(group: str, options: Sequence[str]) -> list[str]:
    """A group's options less its shared bases (:data:`SHARED_BASES`, a leading ``_``)."""
    bases = SHARED_BASES.get(group, ())
    return [o for o in options if o not in bases and not o.rpartition("/")[2].startswith("_")]


def _hydra_args(argv: Sequence[str]) -> argparse.Namespace | None:
    """Hydra's own reading of argv (its parser), or None where Hydra will refuse it itself."""
    from hydra._internal.utils import get_args_parser  # lazy: hydra only for train.py

    parser = get_args_parser()

    def error(message: str) -> None:
        raise ValueError(message)

    parser.error = error  # type: ignore[method-assign]  # Hydra prints its usage itself
    try:
        return parser.parse_args(list(argv))
    except ValueError:
        return None


def check_keys(overrides: Sequence[str], config_name: str = "config") -> None:
    """Every ``key=value`` of ``overrides`` names a key of the composed ``config_name``.

    Hydra must be initialised on the config folder. Raises :class:`ConfigError` naming each
    unknown key and the composed config's keys closest to it.
    """
    from hydra.core.global_hydra import GlobalHydra  # lazy: hydra only for train.py
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception:  # Hydra's grammar refuses it: Hydra says so in its own words
        return
    # groups on the search path the command line gives (hydra.searchpath); a dotted key is never
    # one, and a group the primary config's own search path adds is in its defaults (below)
    searchpath = [o for o in parsed if o.key_or_group == "hydra.searchpath"]
    lines = [o.input_line for o in searchpath]
    loader = GlobalHydra.instance().config_loader()
    groups = [
        o
        for o in parsed
        if "." not in o.key_or_group and loader.get_group_options(o.key_or_group, overrides=lines)
    ]
    values = [o for o in parsed if o not in groups]
    keys = [o.key_or_group for o in values if o.type == OverrideType.CHANGE]
    if not keys:
        return
    added = [o.key_or_group for o in values if o.type != OverrideType.CHANGE]
    others = searchpath + [o for o in values if o.type != OverrideType.CHANGE]
    try:
        configs = [_compose(config_name, c) for c in _compositions(groups, others)]
    except Exception:  # a group option that does not exist, …: Hydra reports it itself
        return
    chosen = set(configs[0].hydra.runtime.choices)  # the defaults list's groups
    unknown = [
        k
        for k in dict.fromkeys(keys)
        if k not in chosen and not _under(k, added) and not any(_has_key(c, k) for c in configs)
    ]
    if unknown:
        raise ConfigError(_unknown_message(unknown, _all_keys(configs[0])))


def _compose(config_name: str, overrides: list[str]) -> Any:
    from hydra import compose  # lazy: hydra only for train.py

    return compose(config_name, overrides, return_hydra_config=True)


def _values(override: Any) -> list[str]:
    """The override as Hydra lines, one per value of a sweep (none for an interval sweep)."""
    if not override.is_sweep_override():
        return [override.input_line]
    if override.is_interval_sweep():
        return []
    key = override.get_key_element()
    return [f"{key}={v}" for v in override.sweep_string_iterator()]


def _compositions(groups: list[Any], others: list[Any]) -> list[list[str]]:
    """Override lists to compose: each sweep at its first value, then each further choice of a
    swept group in turn (its options may hold other keys)."""
    fixed = [lines[0] for lines in map(_values, others) if lines]
    choices = [_values(o) for o in groups]
    first = [lines[0] for lines in choices if lines]
    out = [first + fixed]
    for i, lines in enumerate(choices):
        out += [[*first[:i], line, *first[i + 1 :], *fixed] for line in lines[1:]]
    return out


def _under(key: str, added: list[str]) -> bool:
    return any(key == a or key.startswith(f"{a}.") for a in added)


def _has_key(cfg: Any, key: str) -> bool:
    """Whether Hydra could override ``key`` in ``cfg`` without ``+``: False only where a
    struct mapping on the way lacks it (a list, an interpolation or an open mapping: True)."""
    from omegaconf import OmegaConf  # lazy: omegaconf only for train.py

    node = cfg
    for part in key.split("."):
        if not OmegaConf.is_dict(node) or not OmegaConf.is_struct(node):
            return True
        if part not in node.keys():  # noqa: SIM118  # `in node` is False for a ??? value
            return False
        node = OmegaConf.select(
            node, part, throw_on_resolution_failure=False, throw_on_missing=False
        )
    return True


def _all_keys(cfg: Any) -> list[str]:
    """Every dotted key of ``cfg``, sections included (``model``, ``model.depth``, …)."""
    from omegaconf import OmegaConf  # lazy: omegaconf only for train.py

    out: list[str] = []

    def walk(node: Any, prefix: str) -> None:
        for name, value in node.items():
            key = f"{prefix}{name}"
            out.append(key)
            if isinstance(value, dict):
                walk(value, f"{key}.")

    walk(OmegaConf.to_container(cfg, resolve=False), "")
    return out


def _closest(key: str, candidates: list[str]) -> tuple[list[str], str, list[str]]:
    """The keys closest to ``key``, the section where it goes astray and that section's names.

    The first part of ``key`` the config lacks is matched against the names of its section
    (``model.dept``: ``dept`` against ``depth``, ``widths``, …; ``modle.depth``: ``modle``
    against ``model``, ``models``, …), with the rest of the key where that names a key.
    """
    known = set(candidates)
    parts = key.split(".")
    i = next(i for i in range(len(parts)) if ".".join(parts[: i + 1]) not in known)
    section = ".".join(parts[:i])
    names = [c.rpartition(".")[2] for c in candidates if c.rpartition(".")[0] == section]
    close = [".".join([*parts[:i], n]) for n in difflib.get_close_matches(parts[i], names, 3, 0.6)]
    whole = [c for c in (".".join([c, *parts[i + 1 :]]) for c in close) if c in known]
    return whole or close, section, names


def _unknown_message(unknown: list[str], candidates: list[str]) -> str:
    """``unknown key K; did you mean A?`` (or the names its section has); several: one line."""
    hints = []
    for key in unknown:
        close, section, names = _closest(key, candidates)
        if close:
            hints.append(f"did you mean {' or '.join(close)}?")
        else:
            hints.append(f"{section or 'the config'} has {', '.join(names) or 'no keys'}")
    if len(unknown) == 1:
        return f"unknown key {unknown[0]}; {hints[0]}"
    return "unknown keys " + ", ".join(f"{k} ({h})" for k, h in zip(unknown, hints, strict=True))
