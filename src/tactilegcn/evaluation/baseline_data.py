"""What every baseline method is trained and tested on, and the splits they share."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tactilegcn.config.views import ORIENTATIONS
from tactilegcn.data.graphs import load_graphs
from tactilegcn.training.folds import Fold, cv_folds


@dataclass
class Data:
    """What every method is trained and tested on (from the graph caches)."""

    train_readings: torch.Tensor  # [N, 24, 3] raw
    train_labels: np.ndarray
    train_objects: np.ndarray
    train_orientations: np.ndarray
    test_readings: torch.Tensor
    test_labels: np.ndarray
    test_orientations: np.ndarray
    test_objects: np.ndarray


def load_data(graph_root: str | Path) -> Data:
    train, test = load_graphs(0, "train", graph_root), load_graphs(0, "test", graph_root)
    return Data(
        train.readings,
        train.labels.numpy(),
        np.asarray(train.objects),
        np.asarray(train.orientations),
        test.readings,
        test.labels.numpy(),
        np.asarray(test.orientations),
        np.asarray(test.objects),
    )


def folds_of(data: Data, rounds: int, folds: int, seed: int, method: str) -> list[Fold]:
    return cv_folds(
        data.train_labels, rounds, folds, seed, method=method, groups=data.train_objects
    )


def cross_splits(data: Data) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(held-out orientation, its training-grasp complement, its test grasps) per orientation."""
    return [
        (
            o,
            np.flatnonzero(data.train_orientations != o),
            np.flatnonzero(data.test_orientations == o),
        )
        for o in ORIENTATIONS
    ]
