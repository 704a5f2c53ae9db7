"""The collapse rule on hand-made cases."""

import numpy as np
import pytest

from tactilegcn.training.collapse import collapsed, majority_rate


def test_majority_rate_hand_counts():
    assert majority_rate(np.array([1, 1, 1, 0])) == 0.75
    assert majority_rate(np.array([0, 0, 1, 1, 0])) == 0.6
    with pytest.raises(ValueError):
        majority_rate(np.array([]))


def test_collapse_rule_cases():
    # a fold with 52 % slips (majority 0.52):
    acc = [0.52, 0.54, 0.545, 0.85, 0.86, 0.80]
    pos = [1.00, 0.50, 0.50, 0.96, 0.04, 0.55]
    maj = [0.52] * 6
    got = collapsed(acc, pos, maj).tolist()
    # dead (all slip, at the majority rate); at majority + 0.02 exactly; just above it and
    # balanced; one class predicted 96 % (or 4 % slip) however accurate; healthy
    assert got == [True, True, False, True, True, False]


def test_collapse_rule_shapes():
    with pytest.raises(ValueError, match="shapes differ"):
        collapsed([0.5, 0.6], [0.5], [0.5, 0.5])
