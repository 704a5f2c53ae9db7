"""BioTac SP geometry: taxel coordinates and the hand-made electrode graph.

Both are facts published with the paper (taxel table) and the authors' code (edge list), shipped
as package resources with 1-based taxel numbers; functions here return 0-based node indices.
"""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np

NUM_TAXELS = 24
AXES = ("x", "y", "z")


def _read_resource(name: str) -> list[dict[str, str]]:
    with resources.files("tactilegcn.data").joinpath("resources", name).open(newline="") as fh:
        return list(csv.DictReader(fh))


def taxel_coordinates_in() -> np.ndarray:
    """Electrode positions in inches, float64 [24, 3] (X, Y, Z), row t = taxel t+1."""
    rows = _read_resource("taxel_coordinates.csv")
    if [int(r["taxel"]) for r in rows] != list(range(1, NUM_TAXELS + 1)):
        raise ValueError("taxel_coordinates.csv: expected taxels 1..24 in order")
    return np.array([[float(r[f"{a}_in"]) for a in AXES] for r in rows], dtype=np.float64)


def manual_edges() -> np.ndarray:
    """The authors' hand-made edge list, int64 [E, 2] (source, target), 0-based, as published."""
    rows = _read_resource("manual_edges.csv")
    edges = np.array([[int(r["source"]) - 1, int(r["target"]) - 1] for r in rows], dtype=np.int64)
    if edges.min() < 0 or edges.max() >= NUM_TAXELS:
        raise ValueError("manual_edges.csv: taxel numbers must be within 1..24")
    return edges
