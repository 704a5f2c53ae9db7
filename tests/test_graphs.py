"""Tactile graph construction and the graph caches."""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pandas as pd
import pytest
import torch

from tactilegcn.cli import main
from tactilegcn.data.graphs import build_knn_edges, edge_index_for, load_graphs, manual_edge_index
from tactilegcn.data.sensor import taxel_coordinates_in


def reference_edges(reference_dir) -> list[tuple[int, int]]:
    with open(reference_dir / "manual_edges.csv") as fh:
        return [(int(r["source"]) - 1, int(r["target"]) - 1) for r in csv.DictReader(fh)]


def edge_list(edge_index: torch.Tensor) -> list[tuple[int, int]]:
    return [tuple(e) for e in edge_index.t().tolist()]


def paper_taxel_table(shared_dir) -> np.ndarray:
    """The taxel table parsed from the paper's LaTeX source."""
    tex = (shared_dir / "paper" / "tactilegcn.tex").read_text()
    body = tex[tex.index(r"\label{table:taxel_coordinates}") - 2000 :]
    rows = re.findall(
        r"^\s*(\d+)\s*&\s*(-?[\d.]+)\s*&\s*(-?[\d.]+)\s*&\s*(-?[\d.]+)\s*\\\\", body, flags=re.M
    )
    rows = {int(r[0]): [float(v) for v in r[1:]] for r in rows}
    return np.array([rows[t] for t in range(1, 25)])


def test_taxel_coordinates_equal_paper_table(shared_dir, reference_dir):
    coords = taxel_coordinates_in()
    assert coords.shape == (24, 3)
    np.testing.assert_array_equal(coords, paper_taxel_table(shared_dir))
    ref = pd.read_csv(reference_dir / "taxel_coordinates.csv")
    np.testing.assert_array_equal(coords, ref[["x_in", "y_in", "z_in"]].to_numpy())


def test_manual_graph_symmetric_closure(reference_dir):
    ref = reference_edges(reference_dir)
    assert len(ref) == 66
    closure = set(ref) | {(t, s) for s, t in ref}
    edges = edge_list(manual_edge_index(symmetric=True))
    assert len(edges) == len(set(edges)) == len(closure) == 68
    assert set(edges) == closure
    assert all(s != t for s, t in edges)
    # taxel 24 (the centre, node 23) has six neighbours, as the paper says
    assert len({t for s, t in edges if s == 23}) == 6
    assert len({s for s, t in edges if t == 23}) == 6


def test_manual_graph_exact_as_published(reference_dir):
    assert edge_list(manual_edge_index(symmetric=False)) == reference_edges(reference_dir)
    published = set(reference_edges(reference_dir))
    one_way = sorted((s + 1, t + 1) for s, t in published if (t, s) not in published)
    assert one_way == [(23, 14), (24, 15)]


def brute_force_knn(points: list[tuple[float, ...]], k: int) -> set[tuple[int, int]]:
    """k nearest other nodes per node, ties to the lower index (a second implementation)."""
    out = set()
    for i, p in enumerate(points):
        others = sorted(
            (j for j in range(len(points)) if j != i),
            key=lambda j: (round(math.dist(p, points[j]) ** 2, 12), j),
        )
        out |= {(i, j) for j in others[:k]}
    return out


@pytest.mark.parametrize("axes", [("x", "z"), ("x", "y", "z")])
def test_knn_graphs_for_every_k(axes):
    coords = taxel_coordinates_in()[:, ["xyz".index(a) for a in axes]]
    points = [tuple(p) for p in coords]
    for k in range(1, 24):
        ei = edge_index_for(k, knn_axes=axes)
        assert ei.dtype == torch.long and ei.shape == (2, 24 * k)
        assert torch.bincount(ei[0], minlength=24).tolist() == [k] * 24
        assert not bool((ei[0] == ei[1]).any())
        assert set(edge_list(ei)) == brute_force_knn(points, k)
    complete = set(edge_list(edge_index_for(23, knn_axes=axes)))
    assert complete == {(i, j) for i in range(24) for j in range(24) if i != j}


def test_knn_ties_go_to_lower_index():
    # node 0 is equidistant from 1, 2 and 3; k = 2 must pick 1 and 2
    coords = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [5.0, 5.0]])
    ei = build_knn_edges(coords, 2)
    assert ei[1, :2].tolist() == [1, 2]
    with pytest.raises(ValueError, match="k must be in 1..4"):
        build_knn_edges(coords, 5)


@pytest.fixture(scope="module")
def built(raw_dir, tmp_path_factory, project_params):
    """Graph caches for a few k built by the CLI from the session's downloaded data."""
    import yaml

    tmp = tmp_path_factory.mktemp("graphs")
    params = dict(project_params)
    params["data"] = {**project_params["data"], "raw_dir": str(raw_dir)}
    params["graph"] = {
        **project_params["graph"],
        "root": str(tmp / "graphs"),
        "cache_ks": [0, 3, 23],
    }
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump(params))
    assert main(["--params", str(path), "graphs"]) == 0
    return path, tmp / "graphs"


def test_cache_contents(built, raw_dir):
    _, root = built
    train, test = load_graphs(0, "train", root), load_graphs(0, "test", root)
    assert (len(train), len(test)) == (4682, 1149)  # the paper's table: 2328+2354, 560+589
    assert int(train.labels.sum()) == 2354 and int(test.labels.sum()) == 589
    g = train[0]
    assert g.num_nodes == 24 and g.x.shape == (24, 3) and g.x.dtype == torch.float32
    assert g.pos.shape == (24, 3) and g.y.shape == (1,) and g.y.dtype == torch.long
    torch.testing.assert_close(
        g.pos.double(), torch.from_numpy(taxel_coordinates_in()), atol=1e-7, rtol=0
    )
    assert edge_list(g.edge_index) == edge_list(manual_edge_index(True))
    # order: palm_down, palm_side, palm_45 files, rows in file order
    counts = {"palm_down": 1276, "palm_side": 1273, "palm_45": 2133}
    expected_orient = [o for o, n in counts.items() for _ in range(n)]
    assert train.orientations == expected_orient
    frames = [pd.read_csv(raw_dir / f"bts3v2_{o}.csv") for o in counts]
    df = pd.concat(frames, ignore_index=True)
    assert train.objects == df["object"].tolist()
    assert train.labels.tolist() == df["slipped"].tolist()
    for n in (0, 1276, 4681):
        for f, finger in enumerate(("ff", "mf", "th")):
            cols = [f"{finger}_biotac_{t}" for t in range(1, 25)]
            np.testing.assert_array_equal(train[n].x[:, f].numpy(), df.loc[n, cols].to_numpy())
        assert train[n].object == df.loc[n, "object"]
        assert int(train[n].y) == df.loc[n, "slipped"]
    assert test.orientations[0] == "palm_down" and test.orientations[-1] == "palm_45"


def test_cache_per_k_and_loader(built):
    from torch_geometric.loader import DataLoader

    _, root = built
    for k in (3, 23):
        ds = load_graphs(k, "test", root)
        assert ds[5].edge_index.shape == (2, 24 * k)
        assert edge_list(ds.edge_index) == edge_list(edge_index_for(k))
    batch = next(iter(DataLoader(load_graphs(3, "train", root), batch_size=5)))
    assert batch.num_graphs == 5 and batch.x.shape == (120, 3) and batch.y.shape == (5,)
    with pytest.raises(FileNotFoundError, match=r"k7.*dvc repro graphs"):
        load_graphs(7, "train", root)
    with pytest.raises(ValueError, match="split must be"):
        load_graphs(0, "validation", root)


def test_rebuild_only_when_inputs_change(built, tmp_path):
    import shutil

    import yaml

    path, built_root = built
    root = tmp_path / "graphs"
    shutil.copytree(built_root, root)
    params = yaml.safe_load(path.read_text())
    params["graph"]["root"] = str(root)
    same = tmp_path / "same.yaml"
    same.write_text(yaml.safe_dump(params))
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*.pt")}
    assert main(["--params", str(same), "graphs"]) == 0
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*.pt")} == before

    def rebuilt_after(change: dict) -> list[str]:
        start = {p: p.stat().st_mtime_ns for p in root.rglob("*.pt")}
        params["graph"].update(change)
        changed = tmp_path / "changed.yaml"
        changed.write_text(yaml.safe_dump(params))
        assert main(["--params", str(changed), "graphs"]) == 0
        end = {p: p.stat().st_mtime_ns for p in root.rglob("*.pt")}
        return sorted(str(p.relative_to(root)) for p in end if end[p] != start[p])

    assert rebuilt_after({"manual_symmetric": False}) == ["k0/test.pt", "k0/train.pt"]
    assert load_graphs(0, "train", root).edge_index.shape == (2, 66)
    assert rebuilt_after({"knn_axes": ["x", "y", "z"]}) == [
        "k23/test.pt",
        "k23/train.pt",
        "k3/test.pt",
        "k3/train.pt",
    ]
    # loading gives back exactly what was built
    fresh = edge_index_for(3, knn_axes=("x", "y", "z"))
    assert torch.equal(load_graphs(3, "train", root).edge_index, fresh)
    assert torch.equal(
        load_graphs(3, "train", root).readings, load_graphs(0, "train", built_root).readings
    )
