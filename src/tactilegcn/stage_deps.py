"""The code each DVC stage depends on, derived from its command (never hand-picked).

A stage's entries are what its ``cmd`` runs (``python -m pipeline.<stage>``, ``python train.py``
with its Hydra callbacks and launcher, ``tactilegcn <subcommand>``); its code is their import
closure (:mod:`tactilegcn.closure`). ``tests/test_dvc_deps.py`` checks that every stage of
``dvc.yaml`` lists exactly these; ``python -m tactilegcn.stage_deps [STAGE...]`` prints them.
"""

from __future__ import annotations

import ast
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from tactilegcn.closure import import_closure, imported_modules
from tactilegcn.stages import find_stage

CODE_ROOTS = ("src/", "pipeline/", "train.py")  # what counts as code among a stage's deps
_PYTHON_M = re.compile(r"\bpython\s+-m\s+([\w.]+)")
_PYTHON_SCRIPT = re.compile(r"\bpython\s+([\w./-]+\.py)\b")
_CONSOLE = re.compile(r"\btactilegcn\s+([a-z][\w-]*)")


def launched_scripts(path: Path) -> list[str]:
    """The scripts a stage module runs as subprocesses, which no import shows: its top-level
    ``SUBPROCESSES = ("train.py", ...)`` (string constants), read without importing it."""
    if not path.is_file():
        return []
    for node in ast.parse(path.read_text()).body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "SUBPROCESSES" for t in node.targets)
            and isinstance(node.value, ast.Tuple | ast.List)
        ):
            return [str(e.value) for e in node.value.elts if isinstance(e, ast.Constant)]
    return []


def stage_entries(
    cmd: str | Sequence[str], params: Mapping[str, Any], root: str | Path = "."
) -> list[str]:
    """What a stage's command runs: scripts, ``-m`` modules (and for a ``pipeline/`` entry the
    scripts it declares it launches, :func:`launched_scripts`, and its stage's module of
    :data:`tactilegcn.stages.STAGES`), ``tactilegcn`` subcommands (the cli and, for a stage
    subcommand, its module), and for ``train.py`` the Hydra callbacks
    (``hydra.callbacks.*._target_`` in ``params``) and, with ``hydra/launcher=stacked``, the
    project's launcher plugin."""
    text = " ".join([cmd] if isinstance(cmd, str) else cmd)
    entries = [
        m.replace(".", "/") + ".py" if m.startswith("pipeline") else m
        for m in _PYTHON_M.findall(text)
    ]
    scripts = _PYTHON_SCRIPT.findall(text)
    for entry in [e for e in entries if e.startswith("pipeline/")]:
        scripts += launched_scripts(Path(root) / entry)
        stage = find_stage(Path(entry).stem)  # the entry runs its stage's function
        if stage is not None:
            entries.append(stage.module)
    entries += scripts
    for command in _CONSOLE.findall(text):
        entries.append("tactilegcn.cli")
        stage = find_stage(command)
        if stage is not None:
            entries.append(stage.module)
    if "train.py" in scripts:
        for callback in ((params.get("hydra") or {}).get("callbacks") or {}).values():
            entries.append(str(callback["_target_"]).rpartition(".")[0])
        if "hydra/launcher=stacked" in text:
            entries.append("hydra_plugins.tactilegcn_launcher.stacked_launcher")
    return list(dict.fromkeys(entries))


def package_resources(files: Iterable[Path], root: Path) -> list[Path]:
    """The ``resources/`` folder beside each module in ``files`` that reads package data through
    ``importlib.resources`` (data no import statement shows)."""
    found = set()
    for rel in files:
        folder = (root / rel).parent / "resources"
        if folder.is_dir() and "importlib.resources" in imported_modules(root / rel, root):
            found.add(folder.relative_to(root))
    return sorted(found)


def config_targets(params: Mapping[str, Any], keys: Iterable[str]) -> list[str]:
    """The modules named by ``_target_`` in the params sections ``keys`` (a stage's ``params:``,
    dotted): the model classes a stage builds from config (the paper's GCN among them: its class
    declares the stack that trains it), which no import statement shows."""
    found: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, Mapping):
            if "_target_" in node:
                found.append(str(node["_target_"]).rpartition(".")[0])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    for key in keys:
        node: Any = params
        for part in str(key).split("."):
            node = node[part] if isinstance(node, Mapping) and part in node else None
        walk(node)
    return list(dict.fromkeys(found))


def param_keys(stage: Mapping[str, Any]) -> list[str]:
    """The params a ``dvc.yaml`` stage declares (none for the frozen stages)."""
    if "params" not in stage:
        return []
    return [str(key) for key in stage["params"]]


def stage_code_deps(
    cmd: str | Sequence[str],
    params: Mapping[str, Any],
    root: str | Path,
    param_keys: Iterable[str] = (),
) -> list[str]:
    """The code a stage depends on: the import closure of its entries, of the classes its params
    name in ``_target_`` (:func:`config_targets`), and their resources, as the POSIX paths
    ``dvc.yaml`` lists."""
    root = Path(root)
    entries = stage_entries(cmd, params, root) + config_targets(params, param_keys)
    files = import_closure(list(dict.fromkeys(entries)), root)
    return [p.as_posix() for p in [*files, *package_resources(files, root)]]


def is_code(dep: str) -> bool:
    """Whether a ``dvc.yaml`` dependency is project code (as opposed to data, config, results)."""
    return dep.startswith(CODE_ROOTS)


def rewrite_deps(text: str, derived: Mapping[str, Sequence[str]]) -> str:
    """``dvc.yaml``'s text with each stage's code deps replaced by ``derived[stage]`` (in place of
    the first code dep, or appended to the stage's deps); other lines and comments kept."""
    out: list[str] = []
    stage, in_deps, written = None, False, False
    lines = text.splitlines(keepends=True)

    def flush() -> None:
        nonlocal written
        if stage in derived and in_deps and not written:
            out.extend(f"      - {dep}\n" for dep in derived[stage])
            written = True

    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if indent == 2 and stripped.endswith(":") and not stripped.startswith("#"):
            flush()
            stage, in_deps, written = stripped[:-1], False, False
        elif indent == 4 and stripped.endswith(":"):
            flush()
            in_deps = stripped == "deps:"
        elif in_deps and stripped.startswith("- ") and is_code(stripped[2:]):
            flush()
            continue
        out.append(line)
    flush()
    return "".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tactilegcn.stage_deps [--write] [STAGE...]``: each stage's derived code deps
    (``--write``: put them into ``dvc.yaml``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    write = "--write" in args
    names = [a for a in args if a != "--write"]
    root = Path.cwd()
    text = (root / "dvc.yaml").read_text()
    stages = yaml.safe_load(text)["stages"]
    params = yaml.safe_load((root / "params.yaml").read_text())
    derived = {
        name: stage_code_deps(stage["cmd"], params, root, param_keys(stage))
        for name, stage in stages.items()
        if not names or name in names
    }
    if write:
        (root / "dvc.yaml").write_text(rewrite_deps(text, derived))
        return 0
    for name, deps in derived.items():
        print(f"{name}:")
        for dep in deps:
            print(f"      - {dep}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
