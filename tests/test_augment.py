"""The authors' noise augmentation (train.augment=noise): the noise's distribution, where it enters
(raw readings, before the sample-wise scaling), and that every batch is trained clean then noisy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_checkpoints import Stop
from test_stacked import ring_graph, split, toy_problem

from tactilegcn.config.checks import check_overrides
from tactilegcn.config.views import ConfigError, train_config
from tactilegcn.evaluation.champion import Candidate, candidates_of
from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.augment import NoiseAugment, draw_noise
from tactilegcn.training.batches import EpochBatches, interleave_noisy
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.loop import train_stacked
from tactilegcn.training.scaling import fit_stacked_scalers, grasp_features

AUTHORS = (287, 197, 236)  # index, middle, thumb (the authors' AddNoise defaults)


def test_noise_is_uniform_on_the_integers_within_each_fingers_amplitude():
    noise = draw_noise((200_000, 3), AUTHORS, torch.Generator().manual_seed(0)).double()
    assert torch.equal(noise, noise.round())
    for c, a in enumerate(AUTHORS):
        col = noise[:, c]
        assert (col.min(), col.max()) == (-a, a)
        # the discrete uniform on {-a..a}: mean 0, variance ((2a + 1)^2 - 1) / 12
        sd = np.sqrt(((2 * a + 1) ** 2 - 1) / 12)
        assert abs(float(col.mean())) < 4 * sd / np.sqrt(len(col))
        assert float(col.std()) == pytest.approx(sd, rel=0.01)


def test_noise_needs_one_amplitude_per_channel():
    with pytest.raises(ValueError, match="2 noise amplitudes for 3 channels"):
        draw_noise((4, 3), (1, 2), torch.Generator())


def readings_and_sessions(n: int = 60, seed: int = 0):
    """Raw-looking readings (counts around 2000, session-specific offsets) and three sessions."""
    gen = torch.Generator().manual_seed(seed)
    sessions = np.array(["a", "b", "c"])[torch.randint(0, 3, (n,), generator=gen).numpy()]
    offset = {"a": 0.0, "b": 150.0, "c": -80.0}
    x = 2000 + 100 * torch.randn(n, 24, 3, generator=gen)
    x += torch.tensor([offset[s] for s in sessions])[:, None, None]
    return x.round(), sessions


def schedule_index(n: int, steps: int, members: int, length: int, seed: int = 1):
    return torch.randint(
        0, n, (steps, members, length), generator=torch.Generator().manual_seed(seed)
    )


@pytest.mark.parametrize("method", ["zscore", "per_grasp", "per_session", "per_session_grasp"])
def test_without_noise_the_inputs_are_the_clean_scaled_features(method):
    readings, sessions = readings_and_sessions()
    members = [torch.arange(0, 40), torch.arange(20, 60)]
    features = grasp_features(readings, method, sessions)
    shift, factor = fit_stacked_scalers(features, members, method)
    aug = NoiseAugment.build(readings, method, (0, 0, 0), sessions, seeds=[3], blocks=[2])
    index = schedule_index(60, steps=4, members=2, length=5)
    got = aug.features(index, (shift, factor))
    for i in range(2):
        want = (features[index[:, i]] - shift[i]) * factor[i]
        torch.testing.assert_close(got[:, i], want, rtol=1e-5, atol=1e-5)


def test_zscore_inputs_are_the_readings_plus_the_drawn_noise():
    readings, sessions = readings_and_sessions()
    aug = NoiseAugment.build(readings, "zscore", AUTHORS, sessions, seeds=[3], blocks=[2])
    index = schedule_index(60, steps=4, members=2, length=5)
    noise = draw_noise((4, 2, 5, 24, 3), AUTHORS, torch.Generator().manual_seed(3))
    assert torch.equal(aug.features(index, None), readings[index] + noise)


def test_the_noise_enters_before_the_session_scaling_whose_statistics_are_the_clean_sessions():
    readings, sessions = readings_and_sessions()
    aug = NoiseAugment.build(readings, "per_session", AUTHORS, sessions, seeds=[3], blocks=[1])
    index = schedule_index(60, steps=2, members=1, length=7)
    noise = draw_noise((2, 1, 7, 24, 3), AUTHORS, torch.Generator().manual_seed(3)).numpy()
    raw = readings.numpy()
    want = np.empty(index.shape + (24, 3))
    for pos in np.ndindex(*index.shape):
        row = int(index[pos])
        same = raw[sessions == sessions[row]]  # the clean grasps of this grasp's session
        mean, sd = same.mean(0), np.maximum(same.std(0), 1.0)
        want[pos] = (raw[row] + noise[pos] - mean) / sd
    np.testing.assert_allclose(aug.features(index, None).numpy(), want, rtol=1e-4, atol=1e-4)


def test_each_block_draws_the_noise_it_would_draw_alone():
    readings, sessions = readings_and_sessions()
    index = schedule_index(60, steps=3, members=3, length=4)
    both = NoiseAugment.build(readings, "zscore", AUTHORS, sessions, seeds=[5, 7], blocks=[2, 1])
    alone = NoiseAugment.build(readings, "zscore", AUTHORS, sessions, seeds=[7], blocks=[1])
    assert torch.equal(both.features(index, None)[:, 2:], alone.features(index[:, 2:], None))


def test_interleaving_puts_each_noisy_batch_right_after_its_clean_one():
    steps, members, length = 3, 2, 4
    clean = EpochBatches(
        x=torch.randn(steps, members, length, 24, 3),
        y=torch.randint(0, 2, (steps, members, length)),
        weights=torch.rand(steps, members, length),
        counts=torch.full((steps, members), 4.0),
    )
    noisy = torch.randn(steps, members, length, 24, 3)
    out = interleave_noisy(clean, noisy, node_major=False)
    assert out.num_steps == 2 * steps
    for t in range(steps):
        assert torch.equal(out.x[2 * t], clean.x[t]) and torch.equal(out.x[2 * t + 1], noisy[t])
        for field in ("y", "weights", "counts"):
            mine, theirs = getattr(out, field), getattr(clean, field)
            assert torch.equal(mine[2 * t], theirs[t]) and torch.equal(mine[2 * t + 1], theirs[t])
    major = interleave_noisy(
        EpochBatches(clean.x.transpose(2, 3), clean.y, clean.weights, clean.counts),
        noisy,
        node_major=True,
    )
    assert torch.equal(major.x, out.x.transpose(2, 3))


def train(epochs, augment=None, batch_size=200, checkpoint=None, stop_after=None, **kw):
    x, y = toy_problem(240)
    train_idx, val_idx = split(240, [150, 151])
    model = StackedDenseGCN(2, in_channels=3, widths=(8, 16), num_nodes=24)
    model.reset_parameters(torch.Generator().manual_seed(0))

    def on_epoch(state):
        if stop_after is not None and state.epoch == stop_after:
            raise Stop

    history = train_stacked(
        model,
        x,
        y,
        train_idx,
        val_idx,
        normalized_adjacency(ring_graph(), 24),
        epochs=epochs,
        batch_size=batch_size,
        lr=0.01,
        weight_decay=5e-4,
        generator=torch.Generator().manual_seed(1),
        lr_schedule="cosine",
        augment=augment(x) if augment else None,
        checkpoint=checkpoint,
        on_epoch=on_epoch,
        **kw,
    )
    return model, history


def test_augmented_training_takes_each_batch_twice_on_one_learning_rate_schedule():
    # Full batches (one step per epoch) without noise: each augmented epoch is two identical
    # steps, so 3 augmented epochs are 6 plain ones, the cosine schedule and warm-up included.
    def silent(x):
        return NoiseAugment.build(x, "zscore", (0, 0, 0), None, seeds=[4], blocks=[2])

    plain, _ = train(6, warmup_epochs=2)
    augmented, history = train(3, augment=silent, warmup_epochs=1)
    assert history.val_acc.shape == (3, 2)
    for (name, p), q in zip(
        plain.state_dict().items(), augmented.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)


def test_noise_changes_what_is_learned():
    def noisy(x):
        return NoiseAugment.build(x, "zscore", (2, 2, 2), None, seeds=[4], blocks=[2])

    def silent(x):
        return NoiseAugment.build(x, "zscore", (0, 0, 0), None, seeds=[4], blocks=[2])

    a, _ = train(2, augment=noisy, batch_size=32)
    b, _ = train(2, augment=silent, batch_size=32)
    assert any(not torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters(), strict=True))


def test_a_resumed_augmented_run_draws_the_noise_an_uninterrupted_one_draws(tmp_path):
    def noisy(x):
        return NoiseAugment.build(x, "zscore", (1, 1, 1), None, seeds=[4], blocks=[2])

    whole = train(5, augment=noisy, batch_size=32)
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        train(5, augment=noisy, batch_size=32, checkpoint=Checkpoint(path, 2, "k"), stop_after=3)
    resumed = train(5, augment=noisy, batch_size=32, checkpoint=Checkpoint(path, 2, "k"))
    for p, q in zip(whole[0].state_dict().values(), resumed[0].state_dict().values(), strict=True):
        assert torch.equal(p, q)
    assert torch.equal(whole[1].train_loss, resumed[1].train_loss)


def test_train_augment_and_noise_counts_are_checked(project_params):
    with pytest.raises(ConfigError, match="train.augment=jitter: expected one of none, noise"):
        check_overrides(["train.augment=jitter"], ["basic"])
    section = dict(project_params["train"])
    assert (section["augment"], section["noise_counts"]) == ("none", list(AUTHORS))
    for bad in ([287, 197], [287, -1, 236], [287.5, 197, 236]):
        with pytest.raises(ConfigError, match="train.noise_counts: expected 3 integers"):
            train_config({**section, "noise_counts": bad})
    assert train_config({**section, "augment": "noise"}).augment == "noise"


def test_the_champion_candidates_cross_augmentation_with_scaling_graph_and_epochs():
    spec = {"scaling": ["zscore", "per_session"], "augment": ["none", "noise"], "k": [0, 1],
            "epochs_share": [0.25, 1.0]}  # fmt: skip
    got = candidates_of(spec, epochs=64)
    assert len(got) == 2 * 2 * 2 * 2
    assert got[:5] == [
        Candidate("zscore", 0, 16, "none"),
        Candidate("zscore", 0, 64, "none"),
        Candidate("zscore", 1, 16, "none"),
        Candidate("zscore", 1, 64, "none"),
        Candidate("zscore", 0, 16, "noise"),
    ]
    assert (
        got[4].name == "zscore + noise k=0 16 epochs" and got[4].slug == "zscore-noise/k0/epochs16"
    )
    with pytest.raises(
        ConfigError, match=r"candidates.augment: expected some of \['none', 'noise'\]"
    ):
        candidates_of({**spec, "augment": ["jitter"]}, epochs=64)
