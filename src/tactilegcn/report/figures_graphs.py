"""The report's drawings of the sensor: the tactile graph in 3-D and sample grasps as graphs.

Every function renders one PNG (:mod:`tactilegcn.report.figures_common`) and returns the labels
of what it drew, so callers and tests can check it. Titles follow the paper's.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from tactilegcn.report.figures_common import FONT, pyplot, save_png

FINGER_NAMES = ("index (ff)", "middle (mf)", "thumb (th)")  # reading columns 0, 1, 2
_PLANE = (  # the sample graphs' subtitle
    "taxels in the X–Z plane of the sensor frame; k = 0 lines, k > 0 arrows to the k nearest"
)


def _undirected_pairs(edge_index: Any, num_nodes: int) -> list[tuple[int, int]]:
    """Distinct node pairs (i < j) of an ``edge_index`` [2, E]; reverse edges and loops dropped."""
    edges = np.asarray(edge_index)
    if edges.ndim != 2 or edges.shape[0] != 2:
        raise ValueError(f"edge_index must have shape [2, E], got {list(edges.shape)}")
    if edges.size and (edges.min() < 0 or edges.max() >= num_nodes):
        raise ValueError(f"edge_index refers to nodes outside 0..{num_nodes - 1}")
    pairs = {(min(s, t), max(s, t)) for s, t in edges.T.tolist() if s != t}
    return sorted(pairs)


def _directed(edge_index: Any, num_nodes: int) -> tuple[list, list]:
    """(pairs connected both ways, one-way edges (i, j)) of an ``edge_index``; loops dropped."""
    edges = {(s, t) for s, t in np.asarray(edge_index).T.tolist() if s != t}
    both = [p for p in _undirected_pairs(edge_index, num_nodes) if p[::-1] in edges and p in edges]
    return both, sorted(e for e in edges if e[::-1] not in edges)


def _draw_edges(ax, xz: np.ndarray, edge_index: Any) -> None:
    """Lines for a symmetric graph; otherwise arrows i -> j (j one of i's nearest), two-headed
    where i and j are each among the other's nearest."""
    from matplotlib.collections import LineCollection  # lazy: matplotlib only when drawing
    from matplotlib.patches import FancyArrowPatch  # lazy: matplotlib only when drawing

    both, one_way = _directed(edge_index, len(xz))
    if not one_way:
        segments = [xz[[i, j]] for i, j in both]
        ax.add_collection(LineCollection(segments, colors="black", linewidths=0.8, zorder=2))
        return
    for style, edges in (("<|-|>", both), ("-|>", one_way)):
        for i, j in edges:
            ax.add_patch(
                FancyArrowPatch(
                    xz[i],
                    xz[j],
                    arrowstyle=style,
                    mutation_scale=7,
                    shrinkA=4,
                    shrinkB=4,
                    color="black",
                    linewidth=0.7,
                    zorder=2,
                )
            )


def shared_value_range(*readings: np.ndarray) -> tuple[float, float]:
    """(min, max) over several grasps' readings: one colour scale for all their figures."""
    values = np.concatenate([np.asarray(r, dtype=np.float64).ravel() for r in readings])
    return float(values.min()), float(values.max())


def _check_coords(coords_in: np.ndarray) -> np.ndarray:
    coords = np.asarray(coords_in, dtype=np.float64)
    if coords.ndim != 2 or coords.shape[1] != 3 or len(coords) == 0:
        raise ValueError(f"coords_in must have shape [N, 3], got {list(coords.shape)}")
    return coords


def plot_tactile_graph_3d(
    coords_in: np.ndarray,
    edge_index: Any,
    path: str | os.PathLike,
    *,
    title: str = "Tactile graph (k = 0)",
) -> list[str]:
    """3-D view of the taxels and the edges between them (the paper's tactile-graph figure).

    Args:
        coords_in: taxel positions [24, 3] (X, Y, Z) in inches; row t is taxel t+1.
        edge_index: [2, E] tensor or array of 0-based node indices; a pair connected both ways
            is drawn once.
        path: the PNG to write.
        title: figure title.

    Returns:
        The legend labels: ``["taxels", "edges"]`` (``["taxels"]`` for a graph without edges).
    """
    plt = pyplot()
    from matplotlib.lines import Line2D  # lazy: matplotlib only when drawing
    from matplotlib.ticker import MaxNLocator  # lazy: matplotlib only when drawing

    coords = _check_coords(coords_in)
    pairs = _undirected_pairs(edge_index, len(coords))
    node_style = {"color": "tab:blue", "markeredgecolor": "navy"}
    edge_style = {"color": "0.2", "linewidth": 1.2}
    handles = [Line2D([], [], marker="o", linestyle="none", **node_style)]
    labels = ["taxels"]
    if pairs:
        handles.append(Line2D([], [], **edge_style))
        labels.append("edges")

    with plt.rc_context(FONT):
        fig = plt.figure(figsize=(7.5, 6.5))
        ax = fig.add_subplot(projection="3d")
        for i, j in pairs:
            ax.plot(*coords[[i, j]].T, **edge_style)
        ax.scatter(*coords.T, s=60, color="tab:blue", edgecolor="navy", depthshade=False)
        # Offset the numbers a little towards +Y (off the sensor surface) so they clear the dots.
        offset = 0.03 * np.ptp(coords, axis=0).max()
        for t, (x, y, z) in enumerate(coords, start=1):
            ax.text(x, y + offset, z, str(t), fontsize=8, ha="center", va="bottom", zorder=5)
        ax.set_title(title)
        ax.set_xlabel("X (in)")
        ax.set_ylabel("Y (in)")
        ax.set_zlabel("Z (in)")
        # Equal scale on the three axes: the sensor's shape must not be distorted. The limits
        # are set (one absolute pad on each axis) so the box's sides equal the axes' spans.
        lo, hi = coords.min(axis=0) - offset, coords.max(axis=0) + offset
        hi = np.maximum(hi, lo + 1e-9)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
        ax.set_box_aspect(hi - lo)
        # Y is the sensor's shallow axis: few ticks, or their labels run into one another.
        ax.yaxis.set_major_locator(MaxNLocator(3, steps=[1, 2, 5, 10]))
        ax.yaxis.labelpad = 8
        ax.view_init(elev=25, azim=-60)
        ax.legend(handles, labels, loc="upper left")
        save_png(fig, path)
    return labels


def _check_readings(readings: np.ndarray, coords: np.ndarray, edge_indices: Mapping) -> np.ndarray:
    """``readings`` as floats [24, 3], after checking them and every ``edge_index``."""
    values = np.asarray(readings, dtype=np.float64)
    if values.shape != (len(coords), len(FINGER_NAMES)):
        raise ValueError(
            f"readings must have shape [{len(coords)}, {len(FINGER_NAMES)}], "
            f"got {list(values.shape)}"
        )
    if not np.isfinite(values).all():
        raise ValueError("readings contain NaN or infinite values")
    if not edge_indices:
        raise ValueError("edge_indices is empty: give at least one k -> edge_index")
    for e in edge_indices.values():
        _undirected_pairs(e, len(coords))  # checks shape and node range
    return values


def _contour_levels(
    values: np.ndarray, value_range: tuple[float, float] | None
) -> tuple[np.ndarray, str]:
    """The contour levels of the colour scale and the contours' ``extend``."""
    from matplotlib.ticker import MaxNLocator  # lazy: matplotlib only when drawing

    vmin, vmax = value_range if value_range is not None else (values.min(), values.max())
    if vmax <= vmin:  # constant readings: widen the scale so contour levels stay increasing
        vmin, vmax = vmin - 1.0, vmax + 1.0
    # Round level boundaries, so the colour bar reads 1000, 1200, ... rather than 947, 1349, ...
    levels = MaxNLocator(nbins=15).tick_values(vmin, vmax)
    if value_range is not None:  # round boundaries inside the range, its ends exact
        inner = levels[(levels > vmin) & (levels < vmax)]
        levels = np.concatenate([[vmin], inner, [vmax]])
    extend = "neither" if values.min() >= levels[0] and values.max() <= levels[-1] else "both"
    return levels, extend


def _circle_sizes(values: np.ndarray) -> np.ndarray:
    """Marker areas growing with ``|reading - median|`` per finger, one scale for all panels."""
    deviation = np.abs(values - np.median(values, axis=0))
    scale = deviation.max()
    return 20.0 + 300.0 * (deviation / scale if scale > 0 else deviation)


def _draw_sample_panel(
    ax,
    tri: Any,
    coords: np.ndarray,
    reading: np.ndarray,
    sizes: np.ndarray,
    edge_index: Any,
    levels: np.ndarray,
    extend: str,
    pad: float,
) -> Any:
    """One panel: a finger's readings as contours, the graph's edges, the taxels; its mappable."""
    x, z = coords[:, 0], coords[:, 2]
    mappable = ax.tricontourf(tri, reading, levels=levels, cmap="YlOrRd", extend=extend)
    _draw_edges(ax, coords[:, [0, 2]], edge_index)
    ax.scatter(
        x,
        z,
        s=sizes,
        color="#1f4fff",
        alpha=0.5,
        edgecolor="navy",
        linewidth=0.6,
        zorder=3,
    )
    ax.set_aspect("equal")
    ax.set_xlim(x.min() - pad, x.max() + pad)
    ax.set_ylim(z.min() - pad, z.max() + pad)
    return mappable


def plot_sample_graphs(
    readings: np.ndarray,
    coords_in: np.ndarray,
    edge_indices: Mapping[int, Any],
    path: str | os.PathLike,
    title: str | None = None,
    *,
    value_range: tuple[float, float] | None = None,
) -> list[str]:
    """One grasp's readings as tactile graphs: one row per k, one column per finger.

    Each panel shows the finger's readings as a contour plot over the X-Z plane of the sensor
    frame (X horizontal, Z vertical, the plane the kNN graphs are built in), the taxels as blue
    semi-transparent circles and the graph's edges in black: a symmetric graph (the hand-made
    k = 0) as lines, a kNN graph as arrows from each taxel to its k nearest (``edge_index[0]``
    to ``edge_index[1]``, the direction messages flow), two-headed where two taxels are each
    among the other's nearest.

    Circle area grows with ``|reading - median|``, the reading's deviation from that finger's
    median over its 24 taxels, on one scale for all panels. The raw value is not used because its
    direction with respect to pressure is not assumed here (BioTac electrode values can fall as
    pressure rises); the deviation highlights the taxels that differ from the rest either way.

    Args:
        readings: [24, 3] raw readings of one grasp; column 0 ff, 1 mf, 2 th.
        coords_in: taxel positions [24, 3] (X, Y, Z) in inches.
        edge_indices: k -> ``edge_index`` [2, E], in the row order wanted (e.g. k = 0, 2, 4, 8).
        path: the PNG to write.
        title: optional figure title.
        value_range: colour scale (vmin, vmax); default the readings' own range. Give the same
            range (:func:`shared_value_range`) to grasps that are to be compared. The paper
            uses (0, 4096), the full ADC range, which leaves little contrast on typical grasps.

    Returns:
        The panel titles, row by row (``len(edge_indices) * 3`` of them), e.g. "k = 2 · index (ff)".
    """
    plt = pyplot()
    from matplotlib.tri import Triangulation  # lazy: matplotlib only when drawing

    coords = _check_coords(coords_in)
    values = _check_readings(readings, coords, edge_indices)
    levels, extend = _contour_levels(values, value_range)
    sizes = _circle_sizes(values)
    # Pad the panels so the circles of the outermost taxels are not cut off.
    pad = 0.08 * np.ptp(coords[:, [0, 2]], axis=0).max()

    tri = Triangulation(coords[:, 0], coords[:, 2])
    n_rows = len(edge_indices)
    titles: list[str] = []
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            n_rows,
            len(FINGER_NAMES),
            figsize=(11.0, 2.75 * n_rows + (0.8 if title else 0.5)),
            squeeze=False,
            sharex=True,
            sharey=True,
            layout="constrained",
        )
        mappable = None
        for row, (k, edge_index) in enumerate(edge_indices.items()):
            for col, finger in enumerate(FINGER_NAMES):
                ax = axes[row, col]
                mappable = _draw_sample_panel(
                    ax, tri, coords, values[:, col], sizes[:, col], edge_index, levels, extend, pad
                )
                panel = f"k = {k} · {finger}"
                titles.append(panel)
                ax.set_title(panel)
                if row == n_rows - 1:
                    ax.set_xlabel("sensor X (in)")
                if col == 0:
                    ax.set_ylabel("sensor Z (in)")
        fig.colorbar(mappable, ax=axes, label="raw electrode reading", shrink=0.9, aspect=30)
        fig.suptitle(f"{title}\n{_PLANE}" if title else _PLANE)
        save_png(fig, path)
    return titles


__all__ = [
    "FINGER_NAMES",
    "plot_sample_graphs",
    "plot_tactile_graph_3d",
    "shared_value_range",
]
