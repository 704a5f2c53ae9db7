"""Download stage through a real HTTP server on 127.0.0.1, from a local mirror folder, and with
no network (an unresolvable host, a refused connection): the configured sources in order."""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from tactilegcn.cli import main

FILES = (
    "bts3v2_palm_down.csv",
    "bts3v2_palm_side.csv",
    "bts3v2_palm_45.csv",
    "bts3v2_palm_down_test.csv",
    "bts3v2_palm_side_test.csv",
    "bts3v2_palm_45_test.csv",
)


def sha256sums(mirror: Path) -> dict[str, str]:
    """The mirror's published SHA256SUMS (independent of the project's config)."""
    out = {}
    for line in (mirror / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split()
        out[name.lstrip("*")] = digest
    return out


class Server:
    """A loopback HTTP server over a folder; counts GETs and can fail the first N of a file."""

    def __init__(self, folder: Path, fail_first: dict[str, int] | None = None):
        self.gets: list[str] = []
        self.fail_first = dict(fail_first or {})
        server = self

        class Handler(SimpleHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (http.server API)
                name = self.path.lstrip("/")
                server.gets.append(name)
                if server.fail_first.get(name, 0) > 0:
                    server.fail_first[name] -= 1
                    self.send_error(503, "try again")
                    return
                super().do_GET()

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(Handler, directory=str(folder)))
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> Server:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def served(tmp_path: Path, mirror_dir: Path) -> Path:
    """A writable copy of the mirror to serve (so a test may corrupt or remove a file)."""
    folder = tmp_path / "served"
    shutil.copytree(mirror_dir, folder)
    return folder


def run_download(params: Path, monkeypatch, source: str) -> int:
    monkeypatch.setenv("TACTILEGCN_DATA_URL", source)
    return main(["--params", str(params), "download"])


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_http_download_verifies_and_second_run_fetches_nothing(
    served, make_params, monkeypatch, mirror_dir
):
    params = make_params(data={"backoff_s": 0.01})
    raw = params.parent / "raw"
    with Server(served) as server:
        assert run_download(params, monkeypatch, server.url) == 0
        assert sorted(server.gets) == sorted(FILES)
        expected = sha256sums(mirror_dir)
        assert sorted(p.name for p in raw.iterdir()) == sorted(FILES)
        for name in FILES:
            assert digest(raw / name) == expected[name]
        server.gets.clear()
        assert run_download(params, monkeypatch, server.url) == 0
        assert server.gets == []


def test_corrupted_file_fails_and_leaves_no_final_name(
    served, make_params, monkeypatch, capsys, mirror_dir
):
    bad = "bts3v2_palm_side.csv"
    data = bytearray((served / bad).read_bytes())
    data[-3] = ord("7") if data[-3] != ord("7") else ord("8")  # one reading changed
    (served / bad).write_bytes(bytes(data))
    params = make_params(data={"backoff_s": 0.01})
    raw = params.parent / "raw"
    with Server(served) as server:
        rc = run_download(params, monkeypatch, server.url)
    err = capsys.readouterr().err
    assert rc != 0
    assert bad in err and "sha256 mismatch" in err
    assert sha256sums(mirror_dir)[bad] in err  # names the expected checksum
    assert not (raw / bad).exists()
    assert [p.name for p in raw.iterdir() if p.name.startswith(".")] == []  # no temp leftovers
    expected = sha256sums(mirror_dir)
    for name in FILES:
        if name != bad:
            assert digest(raw / name) == expected[name]


def test_missing_file_404_names_file(served, make_params, monkeypatch, capsys):
    (served / "bts3v2_palm_45_test.csv").unlink()
    params = make_params(data={"backoff_s": 0.01})
    with Server(served) as server:
        rc = run_download(params, monkeypatch, server.url)
        # a 404 is final: asked once, not retried
        assert server.gets.count("bts3v2_palm_45_test.csv") == 1
    err = capsys.readouterr().err
    assert rc != 0
    assert "bts3v2_palm_45_test.csv" in err and "404" in err
    assert not (params.parent / "raw" / "bts3v2_palm_45_test.csv").exists()


def test_transient_errors_are_retried(served, make_params, monkeypatch):
    params = make_params(data={"retries": 3, "backoff_s": 0.01})
    with Server(served, fail_first={"bts3v2_palm_down.csv": 2}) as server:
        assert run_download(params, monkeypatch, server.url) == 0
        assert server.gets.count("bts3v2_palm_down.csv") == 3


def test_persistent_5xx_gives_up_with_message(served, make_params, monkeypatch, capsys):
    params = make_params(data={"retries": 1, "backoff_s": 0.01})
    with Server(served, fail_first={"bts3v2_palm_45.csv": 99}) as server:
        rc = run_download(params, monkeypatch, server.url)
        assert server.gets.count("bts3v2_palm_45.csv") == 2
    err = capsys.readouterr().err
    assert rc != 0 and "bts3v2_palm_45.csv" in err and "503" in err


def test_local_mirror_and_stale_file_replaced(make_params, monkeypatch, mirror_dir, caplog):
    params = make_params()
    raw = params.parent / "raw"
    raw.mkdir()
    (raw / "bts3v2_palm_down.csv").write_text("stale\n")
    assert run_download(params, monkeypatch, str(mirror_dir)) == 0
    assert digest(raw / "bts3v2_palm_down.csv") == sha256sums(mirror_dir)["bts3v2_palm_down.csv"]


def test_unknown_source_is_a_clear_error(make_params, monkeypatch, capsys, tmp_path):
    params = make_params()
    rc = run_download(params, monkeypatch, str(tmp_path / "nowhere"))
    assert rc != 0
    assert "neither an http(s) URL nor a directory" in capsys.readouterr().err


# --- no network: the configured sources, tried in order (no TACTILEGCN_DATA_URL) ---


def closed_port_url() -> str:
    """A loopback URL whose port nothing listens on (connection refused)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def run_configured(params: Path, monkeypatch) -> tuple[int, float]:
    """``tactilegcn download`` with the sources of the config alone: exit code and seconds."""
    monkeypatch.delenv("TACTILEGCN_DATA_URL", raising=False)
    start = time.perf_counter()
    rc = main(["--params", str(params), "download"])
    return rc, time.perf_counter() - start


UNRESOLVABLE = "https://biotacsp-data.invalid/v2"  # RFC 6761: .invalid never resolves


def one_line_error(err: str, why: str, no_mirror: Path) -> str:
    """The one non-empty line of ``err``, checked to be the no-source message."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # no per-file errors, no retry warnings, not printed twice
    line = lines[0]
    assert line.startswith("tactilegcn download: error: no data source reachable"), line
    assert why in line and f"{no_mirror}: no such folder" in line
    assert "TACTILEGCN_DATA_URL" in line and 'docs/reproduce.md, "The data"' in line
    return line


@pytest.mark.parametrize("failure", ["dns", "refused"])
def test_unreachable_source_stops_at_once_with_one_line(
    make_params, monkeypatch, capsys, caplog, tmp_path, failure
):
    base_url, why = {
        "dns": (UNRESOLVABLE, "name resolution failed"),
        "refused": (closed_port_url(), "ConnectionRefusedError"),
    }[failure]
    no_mirror = tmp_path / "no-mirror"
    # a back-off that would take minutes if the failure were retried as transient
    params = make_params(
        data={"base_url": base_url, "mirrors": [str(no_mirror)], "backoff_s": 30.0}
    )
    monkeypatch.chdir(tmp_path)
    rc, seconds = run_configured(params, monkeypatch)
    assert rc == 1 and seconds < 10
    one_line_error(capsys.readouterr().err, why, no_mirror)
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]  # no raw/, empty or not


def test_stage_entry_without_network_or_mirror_exits_in_seconds(make_params, repo_root, tmp_path):
    """What ``bash scripts/repro.sh`` reaches first: ``python -m pipeline.download``, run from
    the project root with no TACTILEGCN_DATA_URL."""
    no_mirror = tmp_path / "no-mirror"
    params = make_params(data={"base_url": UNRESOLVABLE, "mirrors": [str(no_mirror)]})
    env = {k: v for k, v in os.environ.items() if k != "TACTILEGCN_DATA_URL"}
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.download", "--params", str(params)],
        cwd=repo_root,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1 and time.perf_counter() - start < 30
    one_line_error(proc.stderr, "name resolution failed", no_mirror)
    assert proc.stdout == ""
    assert not (tmp_path / "raw").exists()


def test_unreachable_url_falls_back_to_a_conf_mirror(
    make_params, monkeypatch, mirror_dir, tmp_path, caplog
):
    # the mirror as a path relative to the working directory (the project root in a stage)
    monkeypatch.chdir(tmp_path)
    data = {
        "base_url": closed_port_url(),
        "mirrors": ["missing-mirror", os.path.relpath(mirror_dir, tmp_path)],
        "backoff_s": 30.0,
    }
    rc, seconds = run_configured(make_params(data=data), monkeypatch)
    assert rc == 0 and seconds < 10
    expected = sha256sums(mirror_dir)
    raw = tmp_path / "raw"
    assert sorted(p.name for p in raw.iterdir()) == sorted(FILES)
    for name in FILES:
        assert digest(raw / name) == expected[name]
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "ConnectionRefusedError" in warnings[0], warnings


def test_conf_mirror_checksums_are_verified(served, make_params, monkeypatch, tmp_path, capsys):
    bad = "bts3v2_palm_45_test.csv"
    data = bytearray((served / bad).read_bytes())
    data[-3] = ord("7") if data[-3] != ord("7") else ord("8")  # one reading changed
    (served / bad).write_bytes(bytes(data))
    monkeypatch.chdir(tmp_path)
    data = {"base_url": "https://biotacsp-data.invalid/v2", "mirrors": [str(served)]}
    rc, _ = run_configured(make_params(data=data), monkeypatch)
    err = capsys.readouterr().err
    assert rc == 1 and f"{bad}: sha256 mismatch" in err and str(served / bad) in err
    assert not (tmp_path / "raw" / bad).exists()
    assert sorted(p.name for p in (tmp_path / "raw").iterdir()) == sorted(set(FILES) - {bad})
