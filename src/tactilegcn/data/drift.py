"""Sensor baseline drift between recording sessions: a training file against its test file."""

from __future__ import annotations

from tactilegcn.config.views import DataConfig
from tactilegcn.data.schema import read_grasps


def baseline_drift(data: DataConfig) -> dict[str, float]:
    """Per finger: the largest |mean reading of a training file - that of its test file| (counts).

    The sensor's baseline (its mean reading) shifts between recording sessions; this is how far
    each orientation's test session sits from its training session, per finger.
    """
    means = {}
    for f in (*data.files_of("train"), *data.files_of("test")):
        readings = read_grasps(data.raw_dir / f.name).readings  # [N, 24, 3]
        means[(f.split, f.orientation)] = readings.reshape(-1, 3).astype(float).mean(0)
    out = {}
    for i, finger in enumerate(("index", "middle", "thumb")):
        out[finger] = float(
            max(
                abs(means[("train", o)][i] - means[("test", o)][i])
                for (split, o) in means
                if split == "train" and ("test", o) in means
            )
        )
    return out
