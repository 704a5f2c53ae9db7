"""The numbers the TactileGCN paper (IJCNN 2019) publishes, as data to compare a reproduction with.

Every value is transcribed from the paper's LaTeX source (pgfplots coordinates of the depth/width
and connectivity figures, the generalization table and the dataset table); ``tests/test_paper.py``
re-parses that source and checks each constant against it. Mappings are read-only and keep the
paper's row order.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple


class DepthWidthPoint(NamedTuple):
    """One point of the depth/width figure: a network of ``depth`` GCNConv layers whose last layer
    has ``width`` features reached validation accuracy ``acc``."""

    depth: int
    width: int
    acc: float


class GeneralizationMetrics(NamedTuple):
    """Metrics of the best network on one test split (slip is the positive class)."""

    accuracy: float
    precision: float
    recall: float
    f1: float


class SplitCounts(NamedTuple):
    """Number of grasps per split and label (the paper's "slippery" is our label 1, slip)."""

    train_stable: int
    train_slip: int
    test_stable: int
    test_slip: int


# Figure "Validation Accuracy vs Network Depth (and Width)": one pgfplots series per last-layer
# width, two depths each.
DEPTH_WIDTH: tuple[DepthWidthPoint, ...] = (
    DepthWidthPoint(1, 8, 0.867),
    DepthWidthPoint(2, 8, 0.862),
    DepthWidthPoint(3, 16, 0.871),
    DepthWidthPoint(4, 16, 0.899),
    DepthWidthPoint(5, 32, 0.927),
    DepthWidthPoint(6, 32, 0.882),
    DepthWidthPoint(7, 48, 0.874),
    DepthWidthPoint(8, 48, 0.865),
    DepthWidthPoint(9, 64, 0.851),
    DepthWidthPoint(10, 64, 0.844),
)

# Figure "Validation Accuracy vs Connectivity": k -> validation accuracy of the best network
# (depth 5, 8-8-16-16-32); k = 0 is the hand-made graph, odd k >= 1 are kNN graphs.
CONNECTIVITY: Mapping[int, float] = MappingProxyType(
    {
        0: 0.927,
        1: 0.862,
        3: 0.866,
        5: 0.815,
        7: 0.767,
        9: 0.737,
        11: 0.762,
        13: 0.722,
        15: 0.646,
        17: 0.716,
        19: 0.595,
        21: 0.689,
        23: 0.613,
    }
)

# Table "Results of generalization experiments on the testing splits" (paper row order).
GENERALIZATION: Mapping[str, GeneralizationMetrics] = MappingProxyType(
    {
        "palm_down": GeneralizationMetrics(0.741, 0.741, 0.751, 0.745),
        "palm_45": GeneralizationMetrics(0.774, 0.774, 0.783, 0.778),
        "palm_side": GeneralizationMetrics(0.751, 0.785, 0.709, 0.745),
    }
)

# Table "Summary of the extended BioTacSp dataset": per hand orientation, then "total" (the
# paper's "All" row, which equals the sum of the orientation rows).
DATASET: Mapping[str, SplitCounts] = MappingProxyType(
    {
        "palm_down": SplitCounts(667, 609, 153, 163),
        "palm_side": SplitCounts(603, 670, 157, 165),
        "palm_45": SplitCounts(1058, 1075, 250, 261),
        "total": SplitCounts(2328, 2354, 560, 589),
    }
)

# The headline validation accuracy: depth 5 (width 32) on the hand-made graph (k = 0).
BEST_VALIDATION_ACC: float = 0.927

# Epochs of training per cross-validation split in the paper's protocol (its text).
EPOCHS: int = 512

__all__ = [
    "BEST_VALIDATION_ACC",
    "CONNECTIVITY",
    "DATASET",
    "DEPTH_WIDTH",
    "EPOCHS",
    "GENERALIZATION",
    "DepthWidthPoint",
    "SplitCounts",
    "GeneralizationMetrics",
]
