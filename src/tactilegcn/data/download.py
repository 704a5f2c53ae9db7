"""Fetch the dataset CSVs: checksum- and schema-verified, retried, written atomically.

The sources are tried in order: the configured base URL (``http(s)://``, ``file://``), then each
local mirror folder of ``data.mirrors`` that exists; the environment variable
``TACTILEGCN_DATA_URL`` (a URL or a folder) replaces them all. A source whose host cannot be
reached (name resolution failed, connection refused, no route) is not retried and asked for no
other file; when no source is left, one message says what to set. The sha256 values in the
config are the data's identity, so the transport never changes what lands in ``raw_dir``.
"""

from __future__ import annotations

import errno
import http.client
import logging
import os
import shutil
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tactilegcn.config.views import DataConfig, DataFile, data_config
from tactilegcn.data.schema import SchemaError, read_grasps
from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path, progress_enabled, sha256_file

log = logging.getLogger(__name__)

SOURCE_ENV = "TACTILEGCN_DATA_URL"
#: Where the manual explains the data sources (named in the message when none can be reached).
DOCS_SECTION = 'docs/reproduce.md, "The data"'
_CHUNK = 1 << 16
# no network at all: retrying will not help (a timeout or a 5xx might pass, and is retried)
_UNREACHABLE_ERRNOS = {errno.ECONNREFUSED, errno.ENETUNREACH, errno.EHOSTUNREACH}


class DownloadError(ProjectError, RuntimeError):
    """A file could not be fetched or did not verify."""


class NoSourceError(DownloadError):
    """No data source can be reached: the fetch stops at once, whatever files remain."""


class _Transient(Exception):
    """A failure worth retrying (5xx, 429, a dropped connection, timeouts)."""


class _Unreachable(Exception):
    """The source cannot be reached at all: not retried, and no other file is asked of it."""


@dataclass(frozen=True)
class FetchResult:
    name: str
    action: str  # "downloaded" or "up to date"


@dataclass
class _Sources:
    """The sources in the order they are tried, and why those dropped were dropped."""

    order: list[str]
    dropped: dict[str, str] = field(default_factory=dict)

    @classmethod
    def of(cls, cfg: DataConfig) -> _Sources:
        """``$TACTILEGCN_DATA_URL`` alone if set; else the base URL, then each mirror folder of
        the config that exists (relative to the working directory, the project root)."""
        env = os.environ.get(SOURCE_ENV)
        if env:
            return cls([env])
        pool = cls([cfg.base_url, *cfg.mirrors])
        pool.dropped.update({m: "no such folder" for m in cfg.mirrors if not Path(m).is_dir()})
        return pool

    @property
    def live(self) -> list[str]:
        return [src for src in self.order if src not in self.dropped]

    def drop(self, source: str, why: str) -> None:
        self.dropped[source] = why
        if self.live:
            log.warning("%s: %s; trying %s", _label(source), why, self.live[0])

    def error(self, n_files: int) -> NoSourceError:
        tried = "; ".join(f"{_label(src)}: {self.dropped[src]}" for src in self.order)
        return NoSourceError(
            f"no data source reachable ({tried}): without network, set {SOURCE_ENV} to a folder "
            f"holding the {n_files} CSVs, or list one in data.mirrors ({DOCS_SECTION})"
        )


def _label(source: str) -> str:
    """A source as a message names it: a URL by its host, a folder by its path."""
    parts = urllib.parse.urlsplit(source)
    return parts.netloc if parts.scheme in ("http", "https") else source


def fetch_dataset(cfg: DataConfig, source: str | None = None) -> list[FetchResult]:
    """Fetch every configured file into ``cfg.raw_dir`` and verify it.

    Files already present with the right checksum are kept. Each file is asked of the sources
    in order (``source`` alone if given, else the configured ones, :meth:`_Sources.of`) until
    one gives it verified. Every file is attempted; failures are collected and raised together,
    so one bad file leaves the others intact. Folders this call created are removed again if
    they are left empty.

    Raises:
        NoSourceError: as soon as no source can be reached (naming ``TACTILEGCN_DATA_URL``).
        DownloadError: listing each file that failed and why.
    """
    pool = _Sources.of(cfg) if source is None else _Sources([source])
    created = [p for p in (cfg.raw_dir, *cfg.raw_dir.parents) if not p.exists()]
    try:
        results, errors = [], []
        for spec in cfg.files:
            try:
                results.append(_fetch_one(spec, pool, cfg))
            except NoSourceError:
                raise
            except (DownloadError, SchemaError) as exc:
                errors.append(str(exc))
    finally:
        for folder in created:  # deepest first: raw_dir, then the parents made for it
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
    if errors:
        listed = errors[0] if len(errors) == 1 else "\n  " + "\n  ".join(errors)
        raise DownloadError(f"{len(errors)} of {len(cfg.files)} file(s) failed: {listed}")
    return results


def _fetch_one(spec: DataFile, pool: _Sources, cfg: DataConfig) -> FetchResult:
    final = cfg.raw_dir / spec.name
    if final.exists():
        if sha256_file(final) == spec.sha256:
            log.info("%s: present, checksum verified", spec.name)
            return FetchResult(spec.name, "up to date")
        log.warning("%s: present but checksum differs; removing it and fetching again", spec.name)
        final.unlink()
    failures = []
    for source in pool.live:
        try:
            _fetch_from(spec, source, final, cfg)
        except _Unreachable as exc:
            pool.drop(source, str(exc))
            continue
        except (DownloadError, SchemaError) as exc:
            failures.append(str(exc))
            continue
        if failures:
            log.warning("%s; fetched from %s instead", "; ".join(failures), _label(source))
        log.info("%s: downloaded from %s and verified", spec.name, _label(source))
        return FetchResult(spec.name, "downloaded")
    if failures:
        raise DownloadError("; ".join(failures))
    raise pool.error(len(cfg.files))


def _fetch_from(spec: DataFile, source: str, final: Path, cfg: DataConfig) -> None:
    with atomic_path(final) as tmp:
        where = _transfer(spec.name, source, tmp, cfg)
        got = sha256_file(tmp)
        if got != spec.sha256:
            raise DownloadError(
                f"{spec.name}: sha256 mismatch: expected {spec.sha256}, got {got} (from {where})"
            )
        read_grasps(tmp, expected=spec)  # schema and the paper's counts


def _transfer(name: str, source: str, dest: Path, cfg: DataConfig) -> str:
    scheme = urllib.parse.urlsplit(source).scheme
    if scheme in ("http", "https"):
        url = source.rstrip("/") + "/" + urllib.parse.quote(name)
        _http_get_with_retries(url, dest, cfg)
        return url
    folder = (
        Path(urllib.request.url2pathname(urllib.parse.urlsplit(source).path))
        if (scheme == "file")
        else Path(source)
    )
    if not folder.is_dir():
        raise _Unreachable("neither an http(s) URL nor a directory")
    src = folder / name
    if not src.is_file():
        raise DownloadError(f"{name}: not found in local mirror {folder}")
    shutil.copyfile(src, dest)
    return str(src)


def _http_get_with_retries(url: str, dest: Path, cfg: DataConfig) -> None:
    name = url.rsplit("/", 1)[-1]
    for attempt in range(cfg.retries + 1):
        try:
            _http_get(url, dest, cfg.timeout_s)
            return
        except _Transient as exc:
            if attempt == cfg.retries:
                raise DownloadError(
                    f"{name}: giving up after {attempt + 1} attempts: {exc}"
                ) from None
            delay = cfg.backoff_s * 2**attempt
            log.warning("%s: %s; retrying in %.1f s", name, exc, delay)
            time.sleep(delay)


def _http_get(url: str, dest: Path, timeout_s: float) -> None:
    fname = url.rsplit("/", 1)[-1]
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp, open(dest, "wb") as out:
            total = resp.headers.get("Content-Length")
            bar = tqdm(
                total=int(total) if total else None,
                unit="B",
                unit_scale=True,
                desc=fname,
                disable=not progress_enabled(),
                leave=False,
            )
            with bar:
                received = 0
                for chunk in iter(lambda: resp.read(_CHUNK), b""):
                    out.write(chunk)
                    received += len(chunk)
                    bar.update(len(chunk))
            if total and received != int(total):
                raise _Transient(f"connection closed after {received} of {total} bytes")
    except urllib.error.HTTPError as exc:
        if exc.code == 429 or exc.code >= 500:
            raise _Transient(f"HTTP {exc.code} {exc.reason}") from None
        raise DownloadError(f"{fname}: HTTP {exc.code} {exc.reason} at {url}") from None
    except (urllib.error.URLError, http.client.HTTPException, ConnectionError, TimeoutError) as exc:
        reason = exc.reason if isinstance(exc, urllib.error.URLError) else exc
        if isinstance(reason, socket.gaierror):
            raise _Unreachable(f"name resolution failed ({reason.strerror})") from None
        if isinstance(reason, OSError) and reason.errno in _UNREACHABLE_ERRNOS:
            raise _Unreachable(f"{type(reason).__name__}: {reason.strerror}") from None
        raise _Transient(f"{type(exc).__name__}: {exc}") from None


def download_stage(params: Mapping[str, Any]) -> list[FetchResult]:
    """The ``download`` stage: fetch and verify each CSV of ``data.files`` into ``data.raw_dir``."""
    results = fetch_dataset(data_config(params))
    fetched = sum(r.action == "downloaded" for r in results)
    log.info("download: %d fetched, %d already verified", fetched, len(results) - fetched)
    return results
