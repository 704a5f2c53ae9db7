"""The cross-validation folds and the per-fold feature scaling."""

import numpy as np
import pytest
import torch

from tactilegcn.training.folds import cv_folds
from tactilegcn.training.scaling import fit_scaler, fit_stacked_scalers, grasp_features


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


def test_grouped_folds_keep_each_object_in_one_validation_fold(labels):
    rng = np.random.default_rng(5)
    objects = np.array([f"obj{i}" for i in rng.integers(0, 25, len(labels))])
    folds = cv_folds(labels, rounds=2, folds=5, seed=3, method="grouped", groups=objects)
    assert len(folds) == 10
    for r in range(2):
        round_folds = [f for f in folds if f.round == r]
        vals = np.concatenate([f.val_idx for f in round_folds])
        assert sorted(vals.tolist()) == list(range(len(labels)))  # covering
        for f in round_folds:
            assert not set(objects[f.train_idx]) & set(objects[f.val_idx])  # grouped
            assert abs(labels[f.val_idx].mean() - labels.mean()) < 0.1  # roughly stratified
    again = cv_folds(labels, rounds=2, folds=5, seed=3, method="grouped", groups=objects)
    assert all(np.array_equal(a.val_idx, b.val_idx) for a, b in zip(folds, again, strict=True))
    # random folds do put objects on both sides (which is what grouping prevents)
    rand = cv_folds(labels, 1, 5, seed=3)
    assert set(objects[rand[0].train_idx]) & set(objects[rand[0].val_idx])


def test_grouped_folds_need_groups(labels):
    with pytest.raises(ValueError, match="one group"):
        cv_folds(labels, 1, 5, seed=0, method="grouped")
    with pytest.raises(ValueError, match="2 object"):
        cv_folds(labels, 1, 5, 0, method="grouped", groups=np.array(["a", "b"] * 250))
    with pytest.raises(ValueError, match="train.cv"):
        cv_folds(labels, 1, 5, seed=0, method="loo")


def test_per_grasp_features_by_hand():
    # one grasp, finger columns 0..2: each column standardised over its 24 electrodes
    col = torch.arange(24, dtype=torch.float64) * 10 + 2000
    grasp = torch.stack([col, 2 * col, torch.full((24,), 3000.0)], dim=1)[None]
    feats = grasp_features(grasp, "per_grasp").double()
    expected = (col - col.mean()) / col.std(correction=0)
    torch.testing.assert_close(feats[0, :, 0], expected, atol=1e-6, rtol=0)
    torch.testing.assert_close(feats[0, :, 1], expected, atol=1e-6, rtol=0)  # scale-free
    assert feats[0, :, 2].abs().max() == 0  # a flat finger (std floored at 1 count) is all 0
    # a baseline offset of one finger (the sensor's session drift) changes nothing
    shifted = grasp.clone()
    shifted[..., 1] += 350
    torch.testing.assert_close(grasp_features(shifted, "per_grasp"), feats.float())
    # other methods pass readings through unchanged
    assert torch.equal(grasp_features(grasp, "zscore"), grasp.float())


def test_per_grasp_scaler_is_zscore_of_the_features():
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(50, 24, 3, generator=gen) * 1000 + 1500
    feats = grasp_features(x, "per_grasp")
    shift, factor = fit_scaler(feats[:30], "per_grasp")
    z = (feats[:30] - shift) * factor
    flat = z.reshape(-1, 3).double()
    torch.testing.assert_close(flat.mean(0), torch.zeros(3, dtype=torch.float64), atol=1e-5, rtol=0)
    torch.testing.assert_close(flat.std(0), torch.ones(3, dtype=torch.float64), atol=1e-4, rtol=0)
