"""Shared fixtures: the project root, the dataset mirror, params files in tmp dirs."""

from __future__ import annotations

import copy
import os
import shutil
from pathlib import Path

import pytest
import yaml
from filelock import FileLock
from projects import NEEDS, prepare

from tactilegcn.config.views import data_config
from tactilegcn.data.download import fetch_dataset

REPO = Path(__file__).resolve().parents[1]


def pytest_configure(config):
    """Under pytest-xdist (``-n N``), one torch thread per worker and per process it starts
    (torch reads OMP_NUM_THREADS when it loads): N workers with torch's default of one thread per
    core would oversubscribe the cores, and the suite ran slower with two workers than with one."""
    if getattr(config.option, "numprocesses", None):
        os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True)
def _mlflow_uri_per_test():
    """Undo MLFLOW_TRACKING_URI changes: mlflow.set_tracking_uri exports it, and a store of one
    test would otherwise receive the runs of every later test that leaves it unset."""
    before = os.environ.get("MLFLOW_TRACKING_URI")
    yield
    if before is None:
        os.environ.pop("MLFLOW_TRACKING_URI", None)
    else:
        os.environ["MLFLOW_TRACKING_URI"] = before


def _mirror() -> Path | None:
    env = os.environ.get("TACTILEGCN_TEST_MIRROR") or os.environ.get("TACTILEGCN_DATA_URL")
    for cand in (env, REPO.parent / "shared" / "biotacsp-stability-set-v2"):
        if cand and Path(cand).is_dir() and (Path(cand) / "SHA256SUMS").is_file():
            return Path(cand)
    return None


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    mirror = _mirror()
    if mirror is None:
        if os.environ.get("CI"):
            pytest.fail("dataset mirror ../shared/biotacsp-stability-set-v2 missing in CI")
        pytest.skip("dataset mirror not available (set TACTILEGCN_TEST_MIRROR)")
    return mirror.parent


@pytest.fixture(scope="session")
def mirror_dir(shared_dir: Path) -> Path:
    return shared_dir / "biotacsp-stability-set-v2"


@pytest.fixture(scope="session")
def reference_dir(shared_dir: Path) -> Path:
    return shared_dir / "reference"


@pytest.fixture(scope="session")
def project_params() -> dict:
    with open(REPO / "params.yaml") as fh:
        return yaml.safe_load(fh)


@pytest.fixture
def make_params(tmp_path: Path, project_params: dict):
    """Write a params file whose output folders live in tmp_path; returns its path."""

    def make(**sections) -> Path:
        params = copy.deepcopy(project_params)
        params["data"]["raw_dir"] = str(tmp_path / "raw")
        params["graph"]["root"] = str(tmp_path / "graphs")
        for name, values in sections.items():
            params[name].update(values)
        path = tmp_path / "params.yaml"
        path.write_text(yaml.safe_dump(params, sort_keys=False))
        return path

    return make


@pytest.fixture(scope="session")
def raw_dir(tmp_path_factory, mirror_dir: Path, project_params: dict) -> Path:
    """The six CSVs fetched (and verified) once per session from the local mirror."""
    params = copy.deepcopy(project_params)
    dest = tmp_path_factory.mktemp("raw")
    params["data"]["raw_dir"] = str(dest)
    fetch_dataset(data_config(params), source=str(mirror_dir))
    return dest


@pytest.fixture(scope="session")
def graph_root(raw_dir: Path, tmp_path_factory, project_params: dict) -> Path:
    """Graph caches for k = 0 and k = 3 built once per session from the downloaded data."""
    from tactilegcn.config.views import graph_config
    from tactilegcn.data.graphs import build_graph_caches

    params = copy.deepcopy(project_params)
    params["data"]["raw_dir"] = str(raw_dir)
    root = tmp_path_factory.mktemp("graphs")
    params["graph"].update(root=str(root), cache_ks=[0, 3])
    build_graph_caches(data_config(params), graph_config(params), progress=False)
    return root


@pytest.fixture(scope="session")
def project_copy(tmp_path_factory, mirror_dir):
    """A factory: the project copy for a tuple of needs (``projects.NEEDS``), made once for all
    workers of the session (a file lock); a failed one fails every later ask with its message.
    Treat it as read-only: copy it to change it."""
    base = tmp_path_factory.getbasetemp()  # this session's; under xdist, its workers' parent
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "projects"
    shared.mkdir(exist_ok=True)

    def get(needs: tuple[str, ...]) -> Path:
        # one full copy serves every test that needs the data or the store (made once)
        needs = NEEDS if set(needs) & set(NEEDS) else ()
        name = "-".join(sorted(needs)) or "plain"
        dest = shared / name
        with FileLock(str(shared / f"{name}.lock")):
            failed = shared / f"{name}.failed"
            if failed.is_file():  # another test's try: fail fast with its message
                pytest.fail(failed.read_text(), pytrace=False)
            if not (dest / ".prepared").is_file():
                shutil.rmtree(dest, ignore_errors=True)
                dest.mkdir()
                try:
                    prepare(dest, needs, mirror_dir)
                except BaseException as exc:
                    failed.write_text(f"preparing the project copy ({name}) failed: {exc}")
                    raise
                (dest / ".prepared").write_text("ok\n")
        return dest

    return get
