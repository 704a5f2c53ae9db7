"""Which project files a piece of code runs: the import closure of an entry script or module.

One answer to "which code made this result", used twice: ``dvc.yaml``'s code dependencies of
every stage are this closure of the stage's entry (``tests/test_dvc_deps.py`` fails when one is
missing), and a training run's config key hashes the closure of ``train.py``
(:func:`tactilegcn.experiments.identity.config_key`), so editing report code neither reruns the
sweeps nor stops ``sweep.reuse`` from finding their runs.

The closure is read from the source (``ast``), nothing is imported: every ``import`` statement
counts, function-level ones included (they run when the function does). Only modules that resolve
to a file of the project (under ``src/`` or the project root) are followed; the standard library
and installed packages are not. A package's ``__init__.py`` counts for each module imported from
it, as Python runs it first.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

SOURCE_DIRS = ("src", ".")  # where project modules live, relative to the project root


def _module_file(name: str, root: Path) -> Path | None:
    parts = name.split(".")
    for base in SOURCE_DIRS:
        stem = root.joinpath(base, *parts)
        for candidate in (stem.with_suffix(".py"), stem / "__init__.py"):
            if candidate.is_file():
                return candidate
    return None


def _package_inits(name: str, root: Path) -> list[Path]:
    parts = name.split(".")
    found = []
    for i in range(1, len(parts)):
        init = _module_file(".".join(parts[:i]), root)
        if init is not None and init.name == "__init__.py":
            found.append(init)
    return found


def _module_name(path: Path, root: Path) -> str | None:
    for base in SOURCE_DIRS:
        try:
            rel = path.resolve().relative_to(root.joinpath(base).resolve())
        except ValueError:
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        return ".".join(parts)
    return None


def imported_modules(path: Path, root: Path) -> set[str]:
    """Names of the modules that ``path`` imports anywhere (absolute names; relative resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _module_name(path, root) or ""
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            names.add(module)
            # `from package import module` imports the submodule too
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def import_closure(entries: Iterable[str], root: str | Path) -> list[Path]:
    """Project files that the entries run, sorted; paths relative to ``root``.

    Args:
        entries: script paths relative to ``root`` (``train.py``, ``pipeline/report.py``) or
            dotted module names (``tactilegcn.experiments.sweep``).
        root: the project root (the folder holding ``src/``).
    """
    root = Path(root)
    todo: list[Path] = []
    for entry in entries:
        path = root / entry if entry.endswith(".py") else _module_file(entry, root)
        if path is None or not path.is_file():
            raise FileNotFoundError(f"{entry}: no such script or project module under {root}")
        todo.append(path)
        if not entry.endswith(".py"):
            todo.extend(_package_inits(entry, root))
    seen: set[Path] = set()
    while todo:
        path = todo.pop().resolve()
        if path in seen:
            continue
        seen.add(path)
        for name in imported_modules(path, root):
            target = _module_file(name, root)
            if target is not None:
                todo.append(target)
                todo.extend(_package_inits(name, root))
    return sorted(p.relative_to(root.resolve()) for p in seen)
