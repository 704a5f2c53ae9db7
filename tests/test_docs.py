"""README.md and the manual (docs/): the site builds with ``mkdocs build --strict`` and every code
block runs as written (tests/docblocks.py says how a block is marked)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from docblocks import Block, DocError, Page, commands, doc_pages, parse_page
from filelock import FileLock
from projects import VENV, project_env

REPO = Path(__file__).resolve().parents[1]
CI_SCRIPTS = (".ci/run", "scripts/ci-pipeline.sh")
UI_URL = "http://127.0.0.1:5000/"  # where `mlflow ui` serves: the `ui` need and docs/mlflow.md
BLOCK_TIMEOUT_S = 600
PAGES = [parse_page(REPO / p) for p in doc_pages(REPO)]


def _page_param(page: Page):
    name = str(page.path.relative_to(REPO))
    return pytest.param(page, id=name, marks=[pytest.mark.slow] if page.slow else [])


def test_pages_parse():
    """Every page's directives are known and complete (a DocError names the line)."""
    for path in doc_pages(REPO):
        parse_page(REPO / path)
    assert len(PAGES) > 5, "the manual has pages"


@pytest.mark.parametrize(
    "text, message",
    [
        ("<!-- test: skip -->\n```bash\nls\n```\n", "needs a reason"),
        ("<!-- test: sometimes -->\n```bash\nls\n```\n", "unknown test directive"),
        ("```bash\nls\n", "never closed"),
        ("<!-- test: output -->\n```text\nx\n```\n", "follows no block"),
        ("<!-- test-page: gpu -->\n", "test-page needs .'gpu'."),
    ],
)
def test_bad_directives_are_named(text, message):
    with pytest.raises(DocError, match=message):
        parse_page(Path("page.md"), text)


def test_blocks_and_directives_are_read():
    text = (
        "<!-- test-page: store -->\n# t\n<!-- test: skip needs a robot hand -->\n```bash\n"
        "grasp\n```\n\n```python\nprint(1)\n```\n<!-- test: output -->\n```text\n1\n```\n"
        "```yaml\na: 1\n```\n"
    )
    page = parse_page(Path("p.md"), text)
    assert page.needs == ("store",) and page.slow
    assert [(b.lang, b.key, b.line) for b in page.blocks] == [
        ("bash", "skip", 4),
        ("python", None, 8),
        ("text", "output", 12),
        ("yaml", None, 15),
    ]
    assert [b.lang for b in page.runnable] == ["python"]
    assert commands("a \\\n  b  # c\n# d\n\nsource x\n") == ["a b", "source x"]
    nested = parse_page(
        Path("p.md"), "```python\nif x:\n    y()\n```\n- item\n\n  ```bash\n  a\n    b\n  ```\n"
    )
    assert [b.code for b in nested.blocks] == ["if x:\n    y()\n", "a\n  b\n"]


def test_ci_blocks_are_what_ci_runs():
    """A block marked `ci` is not run here because CI runs it: each of its commands must appear
    in .ci/run or scripts/ci-pipeline.sh (`source .venv/bin/activate` needs the venv those make)."""
    ci = "\n".join((REPO / s).read_text() for s in CI_SCRIPTS)
    marked = [b for page in PAGES for b in page.blocks if b.key == "ci"]
    assert marked, "README's two commands are marked `ci`"
    for block in marked:
        for cmd in commands(block.code):
            if cmd == "source .venv/bin/activate":
                continue
            assert cmd in ci, f"{block.where}: `{cmd}` is in no CI script ({', '.join(CI_SCRIPTS)})"


def test_readme_is_a_front_door():
    text = (REPO / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 200, f"README.md is {len(lines)} lines (at most 200: the rest is docs/)"
    first_screen = "\n".join(lines[:25])
    for word in ("TactileGCN", "grasp", "slip", "DVC", "MLflow"):
        assert word in first_screen, f"README's first screen does not say {word!r}"
    two = [b for b in PAGES[0].blocks if b.key == "ci"]
    assert two and "source .venv/bin/activate" in commands(two[0].code), (
        "README's two-commands block activates the venv"
    )


def test_mkdocs_build_strict(tmp_path):
    """The manual builds with every link, page and include in place (warnings fail)."""
    done = subprocess.run(
        [str(VENV / "bin" / "mkdocs"), "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},  # material 9.8 announces MkDocs 2
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "site" / "index.html").is_file()


# --- running the blocks -----------------------------------------------------------------------


def _fail(block: Block, message: str, out: str = "") -> None:
    pytest.fail(
        f"{block.where}: {message}\n--- block ---\n{block.code}--- output ---\n{out[-4000:]}",
        pytrace=False,
    )


def _answers(url: str) -> bool:
    try:
        urllib.request.urlopen(url, timeout=2)
    except urllib.error.HTTPError:
        return True
    except OSError:
        return False
    return True


def _start(block: Block, script: Path, cwd: Path, env: dict, log: Path) -> subprocess.Popen:
    if _answers(block.arg):  # another server holds the page's port: its answers are not ours
        _fail(block, f"{block.arg} answers before the block starts its server: free the port")
    proc = subprocess.Popen(
        ["bash", "-euo", "pipefail", str(script)],
        cwd=cwd,
        env=env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    deadline = time.time() + 180
    while not _answers(block.arg):
        if proc.poll() is not None or time.time() > deadline:
            _stop(proc, block.arg)
            _fail(block, "the server never answered at " + block.arg, log.read_text())
        time.sleep(0.5)
    return proc


def _stop(proc: subprocess.Popen, url: str) -> None:
    """The server's whole process group (its workers outlive the shell), until ``url`` is
    silent: the next page may take the same port."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        deadline = time.time() + 30
        while (proc.poll() is None or _answers(url)) and time.time() < deadline:
            time.sleep(0.5)
        if proc.poll() is not None and not _answers(url):
            return


@pytest.mark.parametrize("page", [_page_param(p) for p in PAGES])
def test_page_blocks_run(page: Page, project_copy, mirror_dir, tmp_path):
    if not page.runnable:
        pytest.skip(f"{page.path.name}: no block to run")
    project = tmp_path / "project"
    shutil.copytree(project_copy(page.needs), project, symlinks=True)
    env = project_env(project, mirror_dir)
    servers: list[tuple[subprocess.Popen, str]] = []
    # pages that start servers take turns: their ports are the ones users type, not free ones
    serves = "ui" in page.needs or any(b.key == "background" for b in page.blocks)
    lock = FileLock(str(tmp_path.parent.parent / "docs-servers.lock"))
    with lock if serves else contextlib.nullcontext():
        if "ui" in page.needs:
            ui = Block(page.path, 1, "bash", "mlflow ui --port 5000\n", "background", UI_URL)
            (tmp_path / "ui.sh").write_text(ui.code)
            servers.append(
                (_start(ui, tmp_path / "ui.sh", project, env, tmp_path / "ui.log"), UI_URL)
            )
        _run_blocks(page, project, env, servers, tmp_path)


def _run_blocks(
    page: Page,
    project: Path,
    env: dict,
    servers: list[tuple[subprocess.Popen, str]],
    tmp_path: Path,
) -> None:
    last_out = ""
    try:
        for n, block in enumerate(page.blocks):
            if block.key == "output":
                want = [ln.rstrip() for ln in block.code.rstrip().splitlines()]
                got = [ln.rstrip() for ln in last_out.rstrip().splitlines()]
                if got != want:
                    _fail(block, "the block before it printed something else", last_out)
                continue
            if not block.runs:
                continue
            script = tmp_path / f"block{n}.{'sh' if block.lang == 'bash' else 'py'}"
            script.write_text(block.code)
            if block.key == "background":
                log = tmp_path / f"block{n}.log"
                servers.append((_start(block, script, project, env, log), block.arg))
                continue
            cmd = (
                ["bash", "-euo", "pipefail", str(script)]
                if block.lang == "bash"
                else [sys.executable, str(script)]
            )
            try:
                done = subprocess.run(
                    cmd,
                    cwd=project,
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=BLOCK_TIMEOUT_S,
                    stdin=subprocess.DEVNULL,
                )
            except subprocess.TimeoutExpired as exc:
                _fail(block, f"still running after {BLOCK_TIMEOUT_S} s", str(exc.stdout or ""))
            if done.returncode != 0:
                _fail(block, f"exit {done.returncode}", done.stdout + done.stderr)
            last_out = done.stdout
    finally:
        for proc, url in servers:
            _stop(proc, url)


def test_readme_headline_is_the_reports():
    """README's headline table is the report's claims table (python -m tactilegcn.report.readme
    rewrites it): the numbers are never typed."""
    from tactilegcn.report.readme import headline_table, readme_block

    report = (REPO / "reports" / "README.md").read_text()
    assert readme_block((REPO / "README.md").read_text()) == headline_table(report)
