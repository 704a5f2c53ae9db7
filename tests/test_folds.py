"""The cross-validation folds and the per-fold feature scaling."""

import numpy as np
import pytest
import torch

from tactilegcn.folds import cv_folds
from tactilegcn.scaling import fit_scaler, fit_stacked_scalers


@pytest.fixture
def labels():
    rng = np.random.default_rng(3)
    return rng.permutation(np.r_[np.zeros(233, int), np.ones(267, int)])


def test_folds_stratified_disjoint_covering(labels):
    folds = cv_folds(labels, rounds=3, folds=5, seed=7)
    assert [(f.round, f.fold) for f in folds] == [(r, k) for r in range(3) for k in range(5)]
    rate = labels.mean()
    for r in range(3):
        vals = [f.val_idx for f in folds if f.round == r]
        assert sorted(np.concatenate(vals).tolist()) == list(range(len(labels)))  # covering
        for f in (f for f in folds if f.round == r):
            assert not set(f.train_idx) & set(f.val_idx)  # disjoint
            assert len(f.train_idx) + len(f.val_idx) == len(labels)
            # stratified: each class split as evenly as possible over the 5 folds
            n_pos = labels[f.val_idx].sum()
            assert abs(n_pos - 267 / 5) <= 1 and abs(len(f.val_idx) - 100) <= 1
            assert abs(labels[f.train_idx].mean() - rate) < 0.01


def test_folds_reproducible_and_seed_dependent(labels):
    a, b = cv_folds(labels, 2, 5, seed=1), cv_folds(labels, 2, 5, seed=1)
    assert all(np.array_equal(x.val_idx, y.val_idx) for x, y in zip(a, b, strict=True))
    c = cv_folds(labels, 2, 5, seed=2)
    assert not all(np.array_equal(x.val_idx, y.val_idx) for x, y in zip(a, c, strict=True))
    # rounds of one seed differ from each other
    assert not np.array_equal(a[0].val_idx, a[5].val_idx)


def test_bad_fold_counts(labels):
    with pytest.raises(ValueError, match="folds >= 2"):
        cv_folds(labels, 1, 1, seed=0)


def test_scalers_use_training_samples_only():
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(40, 24, 3, generator=gen) * 4000
    train = [torch.arange(0, 30), torch.arange(10, 40)]
    shift, factor = fit_stacked_scalers(x, train, "minmax")
    assert shift.shape == factor.shape == (2, 1, 1, 3)
    poisoned = x.clone()
    poisoned[30:] = 1e6  # held-out samples of member 0 must not move its statistics
    shift_p, factor_p = fit_stacked_scalers(poisoned, train[:1], "minmax")
    torch.testing.assert_close(shift_p[0], shift[0])
    torch.testing.assert_close(factor_p[0], factor[0])
    # against numpy: per finger over all samples and taxels of the training part
    part = x[train[1]].reshape(-1, 3).double().numpy()
    np.testing.assert_allclose(shift[1, 0, 0].numpy(), part.min(0), rtol=1e-6)
    np.testing.assert_allclose(factor[1, 0, 0].numpy(), 1 / (part.max(0) - part.min(0)), rtol=1e-5)
    mu, inv_sd = fit_scaler(x[train[0]], "zscore")
    part0 = x[train[0]].reshape(-1, 3).double().numpy()
    np.testing.assert_allclose(mu.numpy(), part0.mean(0), rtol=1e-5)
    np.testing.assert_allclose(inv_sd.numpy(), 1 / part0.std(0, ddof=1), rtol=1e-5)
    with pytest.raises(ValueError, match="train.scaling"):
        fit_scaler(x, "robust")
