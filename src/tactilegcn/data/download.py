"""Fetch the dataset CSVs: checksum- and schema-verified, retried, written atomically.

The source is a base URL (``http(s)://``, ``file://``) or a local directory; the environment
variable ``TACTILEGCN_DATA_URL`` replaces the configured one. The sha256 values in the config are
the data's identity, so the transport never changes what lands in ``raw_dir``.
"""

from __future__ import annotations

import http.client
import logging
import os
import shutil
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tactilegcn.config.views import DataConfig, DataFile, data_config
from tactilegcn.data.schema import SchemaError, read_grasps
from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path, progress_enabled, sha256_file

log = logging.getLogger(__name__)

SOURCE_ENV = "TACTILEGCN_DATA_URL"
_CHUNK = 1 << 16


class DownloadError(ProjectError, RuntimeError):
    """A file could not be fetched or did not verify."""


class _Transient(Exception):
    """A failure worth retrying (5xx, 429, connection trouble, timeouts)."""


@dataclass(frozen=True)
class FetchResult:
    name: str
    action: str  # "downloaded" or "up to date"


def resolve_source(configured: str) -> str:
    """The base URL or directory to fetch from: ``$TACTILEGCN_DATA_URL`` if set, else config."""
    return os.environ.get(SOURCE_ENV) or configured


def fetch_dataset(cfg: DataConfig, source: str | None = None) -> list[FetchResult]:
    """Fetch every configured file into ``cfg.raw_dir`` and verify it.

    Files already present with the right checksum are kept. Every file is attempted; failures are
    collected and raised together, so one bad file leaves the others intact.

    Raises:
        DownloadError: listing each file that failed and why.
    """
    source = resolve_source(cfg.base_url) if source is None else source
    cfg.raw_dir.mkdir(parents=True, exist_ok=True)
    results, errors = [], []
    for spec in cfg.files:
        try:
            results.append(_fetch_one(spec, source, cfg))
        except (DownloadError, SchemaError) as exc:
            log.error("%s", exc)
            errors.append(str(exc))
    if errors:
        raise DownloadError(
            f"{len(errors)} of {len(cfg.files)} file(s) failed:\n  " + "\n  ".join(errors)
        )
    return results


def _fetch_one(spec: DataFile, source: str, cfg: DataConfig) -> FetchResult:
    final = cfg.raw_dir / spec.name
    if final.exists():
        if sha256_file(final) == spec.sha256:
            log.info("%s: present, checksum verified", spec.name)
            return FetchResult(spec.name, "up to date")
        log.warning("%s: present but checksum differs; removing it and fetching again", spec.name)
        final.unlink()
    with atomic_path(final) as tmp:
        where = _transfer(spec.name, source, tmp, cfg)
        got = sha256_file(tmp)
        if got != spec.sha256:
            raise DownloadError(
                f"{spec.name}: sha256 mismatch: expected {spec.sha256}, got {got} (from {where})"
            )
        read_grasps(tmp, expected=spec)  # schema and the paper's counts
    log.info("%s: downloaded and verified", spec.name)
    return FetchResult(spec.name, "downloaded")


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
        raise DownloadError(f"{name}: source {source!r} is neither an http(s) URL nor a directory")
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
        raise _Transient(f"{type(exc).__name__}: {exc}") from None


def download_stage(params: Mapping[str, Any]) -> list[FetchResult]:
    """The ``download`` stage: fetch and verify each CSV of ``data.files`` into ``data.raw_dir``."""
    results = fetch_dataset(data_config(params))
    fetched = sum(r.action == "downloaded" for r in results)
    log.info("download: %d fetched, %d already verified", fetched, len(results) - fetched)
    return results
