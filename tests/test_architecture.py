"""The package's shape: wings that import only downward, no import cycle, function-level imports
only where they keep a heavy package off a light path, and rooms of a readable size.

The wings and their floors (a module may import its own wing or a lower floor, never higher):
files/errors/closure (0) < config (1) < data (2) < models (3) < training (4) < tracking (5)
< experiments (6) < evaluation (7) < report (8) < runner (9) < cli (10) < stage_deps (11).
tracking is the MLflow adapter; experiments (a configuration's identity, sweeps, stacks, trials)
orchestrates on top of it, so the adapter never imports experiments.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "tactilegcn"
FLOORS = {
    "files": 0,
    "errors": 0,
    "closure": 0,
    "stages": 0,  # the list of stages: names and module paths, nothing imported
    "config": 1,
    "data": 2,
    "models": 3,
    "training": 4,
    "tracking": 5,  # the MLflow adapter
    "experiments": 6,  # orchestration on the adapter: identity, sweeps, stacks, trials
    "evaluation": 7,
    "report": 8,
    "runner": 9,
    "cli": 10,
    "stage_deps": 11,
}
# third-party packages that cost seconds to import (torch ~1.5 s, mlflow ~1 s, ...)
HEAVY = {
    "torch",
    "torch_geometric",
    "mlflow",
    "matplotlib",
    "pandas",
    "sklearn",
    "scipy",
    "hydra",
    "omegaconf",
    "joblib",
    "sqlalchemy",  # MLflow's SQL stores' engine: about 1 s to import here
}
MAX_LINES = 450
# modules allowed past MAX_LINES, and why
LONG = {}
MAX_FUNCTION_LINES = 80  # from `def` to the last line, docstring included


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = modules()


def imports(path: Path) -> list[tuple[str, ast.stmt, bool]]:
    """(imported module, statement, at function level) for every import of ``path``."""
    tree = ast.parse(path.read_text())
    found: list[tuple[str, ast.stmt, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test) == "TYPE_CHECKING":
                continue  # imports for type hints only: never run
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                found.extend((a.name, child, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                found.append((child.module, child, in_function))
                found.extend((f"{child.module}.{a.name}", child, in_function) for a in child.names)
            visit(child, inner)

    visit(tree, False)
    return found


def project_target(name: str) -> str | None:
    """The project module an imported name is (or lies in), or None for other packages."""
    while name:
        if name in MODULES and name != "tactilegcn":
            return name
        name = name.rpartition(".")[0]
    return None


def floor(module: str) -> tuple[int, str]:
    wing = module.split(".")[1]
    return FLOORS[wing], wing


def edges() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for module, path in MODULES.items():
        for name, _, _ in imports(path):
            target = project_target(name)
            if target is not None and target != module:
                graph[module].add(target)
    return graph


def test_every_module_belongs_to_a_wing_with_a_floor():
    unknown = sorted({m.split(".")[1] for m in MODULES if m != "tactilegcn"} - set(FLOORS))
    assert not unknown, f"add these wings to FLOORS: {unknown}"


def test_imports_go_only_downward_or_within_a_wing():
    upward = []
    for module, targets in edges().items():
        if module == "tactilegcn":
            continue
        for target in targets:
            (mine, wing), (theirs, their_wing) = floor(module), floor(target)
            if theirs > mine or (theirs == mine and wing != their_wing):
                upward.append(f"{module} -> {target}")
    assert not upward, "imports that go up a floor:\n" + "\n".join(sorted(upward))


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_no_import_cycle():
    cycle = find_cycle(edges())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_cycles():
    # mutation check of the test above: a -> b -> c -> a is found, a tree is not
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def heavy_at_import(module: str, seen: set[str] | None = None) -> set[str]:
    """Heavy packages that importing ``module`` loads (module-level imports, transitively)."""
    seen = set() if seen is None else seen
    if module in seen:
        return set()
    seen.add(module)
    out: set[str] = set()
    parent = module.rpartition(".")[0]
    if parent in MODULES:
        out |= heavy_at_import(parent, seen)
    for name, _, in_function in imports(MODULES[module]):
        if in_function:
            continue
        target = project_target(name)
        if target is not None:
            out |= heavy_at_import(target, seen)
        elif name.split(".")[0] in HEAVY:
            out.add(name.split(".")[0])
    return out


def lazy_reasons() -> list[str]:
    """Function-level imports that keep nothing heavy off the module's import, or lack the
    ``# lazy`` comment saying why (on the import's line or its block's first line)."""
    bad = []
    for module, path in MODULES.items():
        lines = path.read_text().splitlines()
        loaded = heavy_at_import(module)
        for name, stmt, in_function in imports(path):
            if not in_function:
                continue
            target = project_target(name)
            brings = heavy_at_import(target) if target is not None else {name.split(".")[0]} & HEAVY
            where = f"{path.relative_to(REPO)}:{stmt.lineno}"
            if target is None and not brings and name.split(".")[0] not in HEAVY:
                # a standard-library or light package import: belongs at the top
                if "." not in name or project_target(name.rpartition(".")[0]) is None:
                    bad.append(f"{where}: {name} is light; import it at module level")
                continue
            if not brings - loaded:
                bad.append(f"{where}: {name} loads nothing heavy that {module} lacks")
                continue
            block = range(max(stmt.lineno - 6, 0), stmt.end_lineno)
            if not any("lazy" in lines[i] for i in block):
                bad.append(f"{where}: say why with a '# lazy: ...' comment")
    return sorted(set(bad))


def test_function_level_imports_keep_heavy_packages_off_light_paths():
    bad = lazy_reasons()
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_readable(module):
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES or module in LONG, f"{module}: {lines} lines (> {MAX_LINES})"


def long_functions(path: Path, limit: int) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function or method of ``path`` longer than ``limit``."""
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    lines = child.end_lineno - child.lineno + 1
                    if lines > limit:
                        found.append((name, lines))
                visit(child, f"{name}.")

    visit(ast.parse(path.read_text()), "")
    return found


def test_no_function_is_longer_than_a_screenful():
    too_long = [
        f"{module}.{name}: {lines} lines (> {MAX_FUNCTION_LINES})"
        for module, path in MODULES.items()
        for name, lines in long_functions(path, MAX_FUNCTION_LINES)
    ]
    assert not too_long, "\n".join(too_long)


def test_the_function_length_rule_sees_methods_and_nested_functions(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(5))
    source = tmp_path / "toy.py"
    source.write_text(
        f"def short():\n{body}\n"
        f"class C:\n    def method(self):\n{body.replace('    ', '        ')}"
        f"\ndef outer():\n    def inner():\n{body.replace('    ', '        ')}    return inner\n"
    )
    # counted by hand: each body is 5 lines, a def line on top; outer holds inner and a return
    every = [("short", 6), ("C.method", 6), ("outer", 8), ("outer.inner", 6)]
    assert long_functions(source, 5) == every
    assert long_functions(source, 6) == [("outer", 8)]
    assert long_functions(source, 8) == []


def test_the_console_script_and_train_py_parse_their_arguments_without_torch_or_mlflow():
    """What the lazy imports are for: `tactilegcn --help`, a bad `train.py` override and
    `tactilegcn download` never pay for the heavy packages."""
    import subprocess
    import sys

    probe = (
        "import sys, tactilegcn.cli, tactilegcn.config.checks, tactilegcn.data.download; "
        "print(sorted(m for m in ('torch', 'mlflow', 'matplotlib', 'pandas') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=REPO
    )
    assert out.stdout.strip() == "[]", out.stdout


def layout_wings(page: str) -> list[tuple[list[str], list[str]]]:
    """docs/layout.md's wings table: per row, the wings or top-level modules it names (first
    column, ``config/`` -> ``config``, ``files.py`` -> ``files``) and its "start at" column."""
    table = page.split("## The library's wings", 1)[1].split("| wing |", 1)[1]
    rows = []
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        names = [re.sub(r"(/|\.py)$", "", n) for n in re.findall(r"`([^`]+)`", cells[0])]
        rows.append((names, re.findall(r"`([^`]+)`", cells[-1])))
    return rows


def test_layout_page_names_every_wing_in_floor_order():
    """The manual's layout table names each wing and top-level module once, in the order
    imports run (FLOORS), and each module it says to start at exists in that wing."""
    rows = layout_wings((REPO / "docs" / "layout.md").read_text())
    named = [n for names, _ in rows for n in names]
    assert sorted(named) == sorted(FLOORS), f"docs/layout.md's wings table names {named}"
    floors = [FLOORS[n] for n in named]
    assert floors == sorted(floors), f"docs/layout.md lists wings out of floor order: {named}"
    for names, starts in rows:
        if len(names) == 1 and (PACKAGE / names[0]).is_dir():
            missing = [s for s in starts if f"tactilegcn.{names[0]}.{s.rstrip('/')}" not in MODULES]
            assert not missing, f"docs/layout.md: start at {missing}: not modules of {names[0]}/"


def test_layout_wings_are_read_from_the_table():
    page = (
        "## The library's wings\n\n| wing | what | start at |\n|---|---|---|\n"
        "| `files.py`, `errors.py` | a | – |\n| `config/` | b | `views`, `checks` |\n\nafter\n"
    )
    assert layout_wings(page) == [(["files", "errors"], []), (["config"], ["views", "checks"])]
