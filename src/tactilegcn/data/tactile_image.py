"""The BioTac SP's 24 electrodes laid out as a small image, for convolutional models.

Zapata-Impata et al. turned each finger's electrode readings into a 12 x 11 tactile image. Their
exact cell assignment is not published with this project's references, so the layout here is our
construction from the published facts: the taxel coordinates of the TactileGCN paper's table
(:func:`~tactilegcn.data.sensor.taxel_coordinates_in`), projected onto the sensor's X-Z plane,
the plane the project's k-NN graphs measure distance in (Y, the depth into the finger, is
dropped). It is not the earlier work's image.

Orientation: X, the sensor's longer extent (0.78 in against 0.57 in along Z), runs down the
``height`` rows (row 0 at the smallest X); Z runs across the ``width`` columns (column 0 at the
smallest Z). Each axis is scaled on its own so the outermost electrodes touch the grid's edges,
and every electrode goes to the cell nearest its scaled position (halves round up). With the
default 12 x 11 grid the centre line Z = 0 falls on column 5 exactly, so the image is mirror
symmetric like the sensor: a horizontal flip swaps taxels 1-10 with 11-20 and 22 with 23.

Collisions: electrodes are placed in taxel order, and one whose nearest cell is already taken
goes to the nearest free cell instead (Euclidean distance from its scaled position in grid
units; ties go to the first cell in row-major order). The 12 x 11 grid has no collisions; on
smaller grids the rule keeps the 24 cells distinct and the result deterministic, though it may
then break the ordering of X and Z that rounding alone preserves.

The image of one finger is ``image_matrix(...) @ readings`` ([height * width] row-major).
"""

from __future__ import annotations

import numpy as np

from tactilegcn.data.sensor import AXES, NUM_TAXELS, taxel_coordinates_in

FILLS = ("none", "nearest")


def scaled_positions(height: int = 12, width: int = 11) -> np.ndarray:
    """Electrode positions in grid units, float64 [24, 2] (row, col): X to ``0..height-1``, Z to
    ``0..width-1``, each axis min-max scaled on its own."""
    if height < 1 or width < 1:
        raise ValueError(f"grid must be at least 1 x 1, got {height} x {width}")
    coords = taxel_coordinates_in()
    out = np.empty((NUM_TAXELS, 2), dtype=np.float64)
    for dim, (axis, cells) in enumerate(((AXES.index("x"), height), (AXES.index("z"), width))):
        values = coords[:, axis]
        span = values.max() - values.min()
        out[:, dim] = (values - values.min()) / span * (cells - 1)
    return out


def grid_layout(height: int = 12, width: int = 11) -> np.ndarray:
    """Each electrode's cell, int64 [24, 2] (row, col), 24 distinct cells of a height x width grid.

    Raises:
        ValueError: if the grid has fewer than 24 cells.
    """
    if height * width < NUM_TAXELS:
        raise ValueError(
            f"a {height} x {width} grid has {height * width} cells, fewer than {NUM_TAXELS}"
        )
    pos = scaled_positions(height, width)
    rows, cols = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    cells = np.stack([rows.ravel(), cols.ravel()], axis=1)  # row-major
    free = np.ones(len(cells), dtype=bool)
    layout = np.empty((NUM_TAXELS, 2), dtype=np.int64)
    for i, p in enumerate(pos):
        wanted = np.floor(p + 0.5).astype(np.int64)
        flat = wanted[0] * width + wanted[1]
        if not free[flat]:
            dist = np.where(free, np.linalg.norm(cells - p, axis=1), np.inf)
            flat = int(np.argmin(dist))  # argmin: the first of equal distances, row-major
        free[flat] = False
        layout[i] = cells[flat]
    return layout


def image_matrix(
    layout: np.ndarray, height: int = 12, width: int = 11, fill: str = "nearest"
) -> np.ndarray:
    """The fixed linear map from readings to an image: float32 [height * width, 24].

    ``image_matrix(...) @ readings`` ([24] -> [height * width], row-major) is one finger's image.

    Args:
        layout: [24, 2] (row, col) cells, distinct, as :func:`grid_layout` gives.
        height, width: the grid.
        fill: ``"none"``: each electrode's value in its own cell, zeros elsewhere. ``"nearest"``:
            every cell takes the value of the electrode whose cell is nearest (Euclidean, grid
            units; ties go to the lower taxel number): a Voronoi image with no empty cells.
            The tie rule makes this image not quite mirror symmetric where ``"none"`` is.
    """
    layout = np.asarray(layout, dtype=np.int64)
    if layout.shape != (NUM_TAXELS, 2):
        raise ValueError(f"layout must have shape ({NUM_TAXELS}, 2), got {layout.shape}")
    inside = (layout >= 0).all() and (layout[:, 0] < height).all() and (layout[:, 1] < width).all()
    if not inside:
        raise ValueError(f"layout has cells outside the {height} x {width} grid")
    flat = layout[:, 0] * width + layout[:, 1]
    if len(set(flat.tolist())) != NUM_TAXELS:
        raise ValueError("layout: two electrodes share a cell")
    out = np.zeros((height * width, NUM_TAXELS), dtype=np.float32)
    if fill == "none":
        out[flat, np.arange(NUM_TAXELS)] = 1.0
    elif fill == "nearest":
        rows, cols = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
        cells = np.stack([rows.ravel(), cols.ravel()], axis=1).astype(np.float64)
        dist = np.linalg.norm(cells[:, None, :] - layout[None, :, :], axis=2)  # [cells, 24]
        out[np.arange(height * width), np.argmin(dist, axis=1)] = 1.0
    else:
        raise ValueError(f"fill must be one of {FILLS}, got {fill!r}")
    return out
