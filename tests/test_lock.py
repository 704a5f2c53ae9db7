"""The install cannot drift: what is installed is requirements.lock, and the lock covers
pyproject.toml's dependencies."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata

import pytest

# installed by venv itself / the project: not pinned by the lock
NOT_LOCKED = {"pip", "setuptools", "wheel", "tactilegcn"}


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_pins(repo_root) -> dict[str, str]:
    pins = {}
    for line in (repo_root / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line)
        assert match, f"requirements.lock: not a pin: {line!r}"
        pins[canonical(match[1])] = match[2]
    return pins


def test_the_installed_packages_are_exactly_the_lock(repo_root):
    pins = lock_pins(repo_root)
    installed = {canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    wrong = {n: (v, installed.get(n)) for n, v in pins.items() if installed.get(n) != v}
    assert not wrong, f"installed versions differ from requirements.lock (lock, installed): {wrong}"
    extra = sorted(set(installed) - set(pins) - NOT_LOCKED)
    assert not extra, f"installed but not in requirements.lock: {extra}"


def test_the_lock_pins_every_dependency_pyproject_declares(repo_root):
    project = tomllib.loads((repo_root / "pyproject.toml").read_text())["project"]
    declared = project["dependencies"] + project["optional-dependencies"]["dev"]
    names = {canonical(re.match(r"[A-Za-z0-9._-]+", req)[0]) for req in declared}
    missing = sorted(names - set(lock_pins(repo_root)))
    assert not missing, f"pyproject.toml declares {missing}, requirements.lock lacks them"


def test_the_lock_holds_the_cpu_torch_of_constraints_txt(repo_root):
    want = re.search(r"^torch==(\S+)", (repo_root / "constraints.txt").read_text(), re.M)[1]
    assert lock_pins(repo_root)["torch"].split("+")[0] == want


@pytest.mark.parametrize("bad", ["torch>=2", "-e ."])
def test_a_lock_line_that_is_not_a_pin_is_refused(repo_root, tmp_path, bad):
    (tmp_path / "requirements.lock").write_text(f"numpy==2.0\n{bad}\n")
    with pytest.raises(AssertionError, match="not a pin"):
        lock_pins(tmp_path)
