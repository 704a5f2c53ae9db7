"""Tactile graphs: edge construction, cache building and loading.

Every reading becomes a graph with 24 nodes (electrodes) and 3 features per node (ff, mf, th).
All graphs of one k share one topology, so a cache stores the readings as one dense tensor plus a
single ``edge_index``; the dataset materialises PyG ``Data`` objects on access (a sequence of
them, as PyG's ``DataLoader`` takes; PyG itself, about 3 s to import, only loaded then: the
training paths read the dense tensors and never do).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tqdm import tqdm

from tactilegcn.config.views import DataConfig, GraphConfig, data_config, graph_config
from tactilegcn.data.schema import read_grasps
from tactilegcn.data.sensor import AXES, NUM_TAXELS, manual_edges, taxel_coordinates_in
from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path, progress_enabled, sha256_file

if TYPE_CHECKING:  # a type only: see the module's docstring
    from torch_geometric.data import Data

log = logging.getLogger(__name__)

CACHE_FORMAT = 2  # 2: the payload carries its content's sha256


# -- edges ------------------------------------------------------------------------------------
def manual_edge_index(symmetric: bool = True) -> torch.Tensor:
    """The hand-made graph (k = 0) as ``edge_index`` [2, E].

    Args:
        symmetric: add the missing reverse of every one-way edge (the paper calls the graph
            undirected); False returns the published list exactly, in its order.
    """
    edges = manual_edges()
    if symmetric:
        pairs = {(int(s), int(t)) for s, t in edges}
        pairs |= {(t, s) for s, t in pairs}
        edges = np.array(sorted(pairs), dtype=np.int64)
    return torch.from_numpy(np.ascontiguousarray(edges.T))


def build_knn_edges(coords: np.ndarray, k: int) -> torch.Tensor:
    """Directed edges from every node to its k nearest other nodes, ``edge_index`` [2, N*k].

    ``edge_index[0]`` is the node, ``edge_index[1]`` its neighbour; no self loops. Ties in distance
    are broken by the lower node index (distances are rounded to 1e-12 so that mathematically
    equal distances of mirrored taxels compare equal despite float rounding).
    """
    coords = np.asarray(coords, dtype=np.float64)
    n = coords.shape[0]
    if not 1 <= k <= n - 1:
        raise ValueError(f"k must be in 1..{n - 1} for {n} nodes, got {k}")
    d2 = ((coords[:, None, :] - coords[None, :, :]) ** 2).sum(-1).round(12)
    np.fill_diagonal(d2, np.inf)
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]  # stable: equal distances keep index order
    src = np.repeat(np.arange(n), k)
    return torch.from_numpy(np.stack([src, order.reshape(-1)]).astype(np.int64))


def edge_index_for(k: int, manual_symmetric: bool = True, knn_axes: Sequence[str] = ("x", "z")):
    """``edge_index`` of the tactile graph for connectivity k (0 = hand-made)."""
    if k == 0:
        return manual_edge_index(manual_symmetric)
    cols = [AXES.index(a) for a in knn_axes]
    return build_knn_edges(taxel_coordinates_in()[:, cols], k)


# -- dataset ----------------------------------------------------------------------------------
class TactileGraphs:
    """Tactile graphs of one split and one k, all sharing a single topology.

    Indexing gives PyG ``Data`` with ``x`` [24, 3] (raw readings; column 0 ff, 1 mf, 2 th),
    ``pos`` [24, 3] (inches), ``edge_index``, ``y`` [1] (1 = slip), ``object`` and ``orientation``.
    The dense views ``readings`` [N, 24, 3], ``labels`` [N], ``objects`` and ``orientations`` serve
    fast training paths without materialising ``Data`` objects.
    """

    def __init__(self, payload: dict[str, Any]):
        self._payload = payload

    @property
    def readings(self) -> torch.Tensor:
        return self._payload["x"]

    @property
    def labels(self) -> torch.Tensor:
        return self._payload["y"]

    @property
    def objects(self) -> list[str]:
        return self._payload["object"]

    @property
    def orientations(self) -> list[str]:
        return self._payload["orientation"]

    @property
    def sessions(self) -> list[str]:
        """The recording session of every grasp: its CSV file, named by its orientation (a
        split holds one file per orientation, recorded on its own)."""
        return self._payload["orientation"]

    @property
    def edge_index(self) -> torch.Tensor:
        return self._payload["edge_index"]

    @property
    def pos(self) -> torch.Tensor:
        return self._payload["pos"]

    @property
    def meta(self) -> dict[str, Any]:
        return self._payload["meta"]

    def __len__(self) -> int:
        return int(self._payload["y"].numel())

    def __getitem__(self, idx: int) -> Data:
        if isinstance(idx, bool) or not isinstance(idx, int | np.integer):
            raise TypeError(f"graphs are indexed by an integer, got {type(idx).__name__}")
        n = len(self)
        if not -n <= idx < n:
            raise IndexError(f"graph {idx} of {n}")
        return self.get(int(idx) % n)

    def get(self, idx: int) -> Data:
        from torch_geometric.data import Data  # lazy: see the module's docstring

        p = self._payload
        return Data(
            x=p["x"][idx],
            pos=p["pos"],
            edge_index=p["edge_index"],
            y=p["y"][idx].view(1),
            object=p["object"][idx],
            orientation=p["orientation"][idx],
        )


def _split_payload(data: DataConfig, split: str) -> dict[str, Any]:
    """Node features, labels and grasp attributes of one split (no edges yet)."""
    readings, labels, objects, orientations, checksums = [], [], [], [], {}
    for spec in data.files_of(split):
        path = data.raw_dir / spec.name
        grasps = read_grasps(path, expected=spec)
        readings.append(grasps.readings)
        labels.append(grasps.labels)
        objects.extend(grasps.objects)
        orientations.extend([spec.orientation] * len(grasps))
        checksums[spec.name] = sha256_file(path)
    return {
        "x": torch.from_numpy(np.concatenate(readings).astype(np.float32)),
        "y": torch.from_numpy(np.concatenate(labels)),
        "object": objects,
        "orientation": orientations,
        "pos": torch.from_numpy(taxel_coordinates_in().astype(np.float32)),
        "sources": checksums,
    }


def cache_meta(graph: GraphConfig, k: int, split: str, checksums: dict[str, str]) -> dict[str, Any]:
    """What a cache was built from; a cache whose meta differs is rebuilt.

    Only the graph params that shape this k are recorded, so changing ``manual_symmetric``
    rebuilds k = 0 alone and changing ``knn_axes`` rebuilds k >= 1 alone.
    """
    shape = (
        {"manual_symmetric": graph.manual_symmetric}
        if k == 0
        else {"knn_axes": list(graph.knn_axes)}
    )
    return {
        "format": CACHE_FORMAT,
        "k": k,
        "split": split,
        "num_nodes": NUM_TAXELS,
        **shape,
        "sources": checksums,
    }


def cache_path(root: str | os.PathLike, k: int, split: str) -> Path:
    return Path(root) / f"k{k}" / f"{split}.pt"


def _serialise(payload: dict[str, Any]) -> bytes:
    # Saving to a buffer, not to the temporary file, keeps the archive's internal name fixed, so
    # the same inputs give byte-identical caches (DVC hashes stay stable across rebuilds).
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


class CacheError(ProjectError, ValueError):
    """A graph cache file that cannot be read (truncated, overwritten, not a cache, modified)."""


_CONTENT_TENSORS = ("x", "y", "pos", "edge_index")
_CONTENT_LISTS = ("object", "orientation")


def content_sha256(payload: dict[str, Any]) -> str:
    """sha256 of what a cache holds: its tensors (dtype, shape, bytes), lists and meta.

    Stored in the cache as ``sha256`` and checked on every load: torch reads a file with a
    flipped bit inside a tensor without complaint, so only this catches a modified cache.
    """
    digest = hashlib.sha256()
    for key in _CONTENT_TENSORS:
        tensor = payload[key].contiguous()
        digest.update(f"{key}:{tensor.dtype}:{tuple(tensor.shape)}:".encode())
        digest.update(tensor.numpy().tobytes())
    for key in _CONTENT_LISTS:
        digest.update(f"{key}:".encode() + json.dumps(list(payload[key])).encode())
    digest.update(json.dumps(payload["meta"], sort_keys=True).encode())
    return digest.hexdigest()


def _read_cache(path: Path) -> dict[str, Any]:
    try:
        payload = torch.load(path, weights_only=True)
    except Exception as exc:  # truncated zip, garbage bytes, a pickle torch refuses
        raise CacheError(
            f"{path}: unreadable graph cache ({type(exc).__name__}); rebuild it with "
            "`dvc repro graphs` (or `tactilegcn graphs`)"
        ) from None
    rebuild = "rebuild it with `dvc repro graphs` (or `tactilegcn graphs`)"
    if not isinstance(payload, dict):
        raise CacheError(f"{path}: not a graph cache; {rebuild}")
    if payload.get("meta", {}).get("format") != CACHE_FORMAT:
        raise CacheError(f"{path}: cache format differs from {CACHE_FORMAT}; {rebuild}")
    try:
        intact = payload.get("sha256") == content_sha256(payload)
    except (KeyError, AttributeError, TypeError):  # a field missing or of another type
        intact = False
    if not intact:
        raise CacheError(f"{path}: content does not match its sha256 (modified); {rebuild}")
    return payload


def _cache_meta(path: Path) -> Any:
    """The recorded inputs of an existing cache; None when it is missing or unreadable."""
    if not path.exists():
        return None
    try:
        return _read_cache(path).get("meta")
    except CacheError as exc:
        log.warning("%s: rebuilding", exc)
        return None


def build_graph_caches(data: DataConfig, graph: GraphConfig, progress: bool = True) -> list[Path]:
    """Write ``{root}/k{K}/{train,test}.pt`` for every k in ``graph.cache_ks``.

    A cache whose recorded inputs (data checksums, k, graph params) already match is kept.
    """
    written = []
    splits = {split: _split_payload(data, split) for split in ("train", "test")}
    for k in tqdm(graph.cache_ks, desc="graph caches", unit="k", disable=not progress):
        edge_index = edge_index_for(k, graph.manual_symmetric, graph.knn_axes)
        for split, base in splits.items():
            path = cache_path(graph.root, k, split)
            payload = {key: value for key, value in base.items() if key != "sources"} | {
                "edge_index": edge_index,
                "meta": cache_meta(graph, k, split, base["sources"]),
            }
            payload["sha256"] = content_sha256(payload)
            if _cache_meta(path) == payload["meta"]:
                log.info("%s: up to date", path)
                continue
            with atomic_path(path) as tmp:
                tmp.write_bytes(_serialise(payload))
            written.append(path)
    log.info("graph caches: %d written under %s", len(written), graph.root)
    return written


def load_graphs(k: int, split: str, root: str | os.PathLike = "data/graphs") -> TactileGraphs:
    """Load the cached tactile graphs of connectivity ``k`` for ``split`` ("train" or "test")."""
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    path = cache_path(root, k, split)
    if not path.is_file():
        raise FileNotFoundError(
            f"no graph cache at {path}: build it with `dvc repro graphs` (or `tactilegcn graphs`)"
        )
    return TactileGraphs(_read_cache(path))


def graphs_stage(params: Mapping[str, Any]) -> list[Path]:
    """The ``graphs`` stage: the caches of every k in ``graph.cache_ks``, from ``data.raw_dir``."""
    return build_graph_caches(
        data_config(params), graph_config(params), progress=progress_enabled()
    )
