import math

import pytest
import torch
import torch.nn.functional as F
from torch_geometric.data import Batch, Data

from tactilegcn.models.gcn import TactileGCN, normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.batches import batch_schedule, steps_per_epoch
from tactilegcn.training.loop import (
    StackedHistory,
    clip_member_grad_norms_,
    lr_factor,
    train_stacked,
)

NUM_NODES = 24


def ring_graph() -> torch.Tensor:
    # Undirected ring with chords to the node 5 steps ahead, directed edges both ways.
    src, dst = [], []
    for i in range(NUM_NODES):
        for j in ((i + 1) % NUM_NODES, (i + 5) % NUM_NODES):
            src += [i, j]
            dst += [j, i]
    return torch.tensor([src, dst])


def toy_problem(num_samples: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    # Learnable: the label is the sign of the mean of the first feature over the electrodes.
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(num_samples, NUM_NODES, 3, generator=gen)
    y = (x[:, :, 0].mean(dim=1) > 0).long()
    return x, y


def split(num_samples: int, train_sizes: list[int], seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    train_idx, val_idx = [], []
    for n in train_sizes:
        perm = torch.randperm(num_samples, generator=gen)
        train_idx.append(perm[:n])
        val_idx.append(perm[n:])
    return train_idx, val_idx


def pyg_batch(x: torch.Tensor, y: torch.Tensor, edge_index: torch.Tensor) -> Batch:
    return Batch.from_data_list(
        [Data(x=xi, y=yi.view(1), edge_index=edge_index) for xi, yi in zip(x, y, strict=True)]
    )


def train_lone(
    model: TactileGCN,
    x: torch.Tensor,
    y: torch.Tensor,
    edge_index: torch.Tensor,
    epochs_of_batches: list[list[torch.Tensor]],
    lr: float,
    weight_decay: float,
) -> list[float]:
    """Plain PyG training loop; returns the sample-weighted mean loss of each epoch."""
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    model.train()
    epoch_losses = []
    for batches in epochs_of_batches:
        total, count = 0.0, 0
        for idx in batches:
            data = pyg_batch(x[idx], y[idx], edge_index)
            loss = F.nll_loss(model(data.x, data.edge_index, data.batch), data.y)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(idx)
            count += len(idx)
        epoch_losses.append(total / count)
    return epoch_losses


@torch.no_grad()
def accuracy(model: TactileGCN, x, y, edge_index) -> float:
    model.eval()
    data = pyg_batch(x, y, edge_index)
    pred = model(data.x, data.edge_index, data.batch).argmax(dim=1)
    return (pred == data.y).float().mean().item()


def test_batch_schedule_follows_tensor_split() -> None:
    train_idx = [torch.arange(80) + 1000, torch.arange(81), torch.arange(79) * 2]
    gen = torch.Generator().manual_seed(7)
    replay = torch.Generator().set_state(gen.get_state())
    sched = batch_schedule(train_idx, 16, gen)

    num_steps = math.ceil(81 / 16)
    assert steps_per_epoch([80, 81, 79], 16) == num_steps == sched.num_steps
    assert sched.index.shape == sched.mask.shape == (num_steps, 3, math.ceil(81 / num_steps))
    assert torch.equal(sched.counts, sched.mask.sum(dim=2))
    for i, idx in enumerate(train_idx):
        perm = idx[torch.randperm(len(idx), generator=replay)]
        expected = torch.tensor_split(perm, num_steps)
        got = sched.member_batches(i)
        assert len(got) == num_steps
        for a, b in zip(got, expected, strict=True):
            assert torch.equal(a, b)
        sizes = sched.counts[:, i]
        assert sizes.min() >= 1 and sizes.max() - sizes.min() <= 1
        # padding slots hold valid ids of the member itself
        assert torch.isin(sched.index[:, i], idx).all()


def test_batch_schedule_wraps_a_member_smaller_than_the_steps() -> None:
    # 64 samples at batch 16 take 4 steps; a 3-sample member restarts its permutation so that
    # every step still carries one of its samples (the batch-1 case: folds differing by one).
    gen = torch.Generator().manual_seed(3)
    replay = torch.Generator().set_state(gen.get_state())
    sched = batch_schedule([torch.arange(64), torch.arange(3) + 100], 16, gen)
    assert sched.num_steps == 4
    torch.randperm(64, generator=replay)  # member 0's draw
    perm = (torch.arange(3) + 100)[torch.randperm(3, generator=replay)]
    got = sched.member_batches(1)
    assert [b.tolist() for b in got] == [
        [int(perm[0])],
        [int(perm[1])],
        [int(perm[2])],
        [int(perm[0])],
    ]
    assert sched.counts[:, 0].tolist() == [16, 16, 16, 16]


def test_batch_size_one_steps_every_member_once_per_sample() -> None:
    sizes = [10, 9, 10]
    sched = batch_schedule([torch.arange(n) for n in sizes], 1, torch.Generator().manual_seed(0))
    assert sched.num_steps == 10 and sched.index.shape == (10, 3, 1)
    assert sched.counts.eq(1).all()
    for i, n in enumerate(sizes):
        seen = sched.index[:, i, 0].tolist()
        assert sorted(set(seen)) == list(range(n))  # every sample of the member, none foreign
        assert len(seen) == 10  # the 9-sample member sees one of them twice


def test_batch_schedule_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="batch_size"):
        batch_schedule([torch.arange(4)], 0, torch.Generator())
    with pytest.raises(ValueError, match="at least one training sample"):
        batch_schedule([torch.arange(4), torch.arange(0)], 2, torch.Generator())


@pytest.mark.parametrize("use_scale", [False, True])
def test_stacked_member_matches_lone_pyg_training(use_scale: bool) -> None:
    # float64: the dense and the sparse forward agree only up to rounding, and Adam amplifies
    # float32 rounding on near-zero gradient entries (m / (sqrt(v) + eps) is ~±1 whatever the
    # magnitude), so float32 weights drift apart by up to ~1e-3 within a few epochs although the
    # computation is the same. In float64 they agree to ~1e-13, which pins the exact equivalence.
    dtype = torch.float64
    num_samples, train_sizes, epochs, batch_size = 120, [80, 81, 79], 3, 16
    lr, weight_decay = 5e-3, 1e-3
    x, y = toy_problem(num_samples)
    x = x.to(dtype)
    train_idx, val_idx = split(num_samples, train_sizes)
    edge_index = ring_graph()
    adj = normalized_adjacency(edge_index, NUM_NODES, dtype=dtype)

    torch.manual_seed(0)
    lone = [TactileGCN().to(dtype) for _ in train_sizes]  # the paper's depth 5
    stacked = StackedDenseGCN.from_modules(lone)
    if use_scale:
        gen = torch.Generator().manual_seed(3)
        shift = torch.randn(3, 1, 1, 3, generator=gen, dtype=dtype)
        factor = torch.rand(3, 1, 1, 3, generator=gen, dtype=dtype) + 0.5
        scale = (shift, factor)
        member_x = [(x - shift[i]) * factor[i] for i in range(3)]
    else:
        scale = None
        member_x = [x] * 3

    gen = torch.Generator().manual_seed(42)
    replay = torch.Generator().set_state(gen.get_state())
    seen = []
    history = train_stacked(
        stacked, x, y, train_idx, val_idx, adj,
        epochs=epochs, batch_size=batch_size, lr=lr, weight_decay=weight_decay,
        generator=gen, scale=scale,
        on_epoch=lambda st: seen.append(
            (st.epoch, st.train_loss[st.epoch - 1].shape, st.val_acc[st.epoch - 1].shape)
        ),
    )  # fmt: skip
    assert isinstance(history, StackedHistory)
    assert history.train_loss.shape == history.val_acc.shape == (epochs, 3)
    assert history.train_loss.device.type == "cpu" and history.train_loss.is_floating_point()
    assert seen == [(e, (3,), (3,)) for e in range(1, epochs + 1)]

    schedules = [batch_schedule(train_idx, batch_size, replay) for _ in range(epochs)]
    for i, model in enumerate(lone):
        losses = train_lone(
            model, member_x[i], y, edge_index,
            [s.member_batches(i) for s in schedules], lr, weight_decay,
        )  # fmt: skip
        trained = stacked.member(i).state_dict()
        for key, value in model.state_dict().items():
            torch.testing.assert_close(trained[key], value, atol=1e-10, rtol=0, msg=key)
        torch.testing.assert_close(
            history.train_loss[:, i], torch.tensor(losses, dtype=dtype), atol=1e-10, rtol=0
        )
        acc = accuracy(model, member_x[i][val_idx[i]], y[val_idx[i]], edge_index)
        assert history.val_acc[-1, i].item() == pytest.approx(acc, abs=1e-12)


def test_stacked_float32_training_stays_close_to_lone() -> None:
    # The float32 path (what is used in practice) on the same batches: agreement at the level
    # of the first step, where Adam has not yet had a chance to amplify rounding.
    x, y = toy_problem(64)
    train_idx, val_idx = split(64, [48], seed=2)
    edge_index = ring_graph()
    torch.manual_seed(0)
    lone = TactileGCN()
    stacked = StackedDenseGCN.from_modules([lone])
    gen = torch.Generator().manual_seed(5)
    replay = torch.Generator().set_state(gen.get_state())
    train_stacked(
        stacked, x, y, train_idx, val_idx, normalized_adjacency(edge_index, NUM_NODES),
        epochs=1, batch_size=48, lr=1e-3, weight_decay=0.0, generator=gen,
    )  # fmt: skip
    batches = batch_schedule(train_idx, 48, replay).member_batches(0)
    assert len(batches) == 1
    train_lone(lone, x, y, edge_index, [batches], 1e-3, 0.0)
    trained = stacked.member(0).state_dict()
    for key, value in lone.state_dict().items():
        torch.testing.assert_close(trained[key], value, atol=1e-5, rtol=0, msg=key)


def test_training_lowers_loss() -> None:
    num_samples = 400
    x, y = toy_problem(num_samples, seed=1)
    train_idx, val_idx = split(num_samples, [300, 301], seed=1)
    adj = normalized_adjacency(ring_graph(), NUM_NODES)
    stacked = StackedDenseGCN(2, widths=(8, 16))
    stacked.reset_parameters(generator=torch.Generator().manual_seed(0))
    history = train_stacked(
        stacked, x, y, train_idx, val_idx, adj,
        epochs=12, batch_size=32, lr=1e-2, weight_decay=0.0,
        generator=torch.Generator().manual_seed(0),
    )  # fmt: skip
    assert (history.train_loss[-1] < 0.5 * history.train_loss[0]).all()
    assert (history.val_acc[-1] > 0.8).all()
    assert stacked.training


def test_train_stacked_checks_member_count() -> None:
    x, y = toy_problem(10)
    with pytest.raises(ValueError, match="one train and one val"):
        train_stacked(
            StackedDenseGCN(2, widths=(4,)), x, y, [torch.arange(5)], [torch.arange(5, 10)],
            torch.eye(NUM_NODES), epochs=1, batch_size=4, lr=1e-3, weight_decay=0.0,
            generator=torch.Generator(),
        )  # fmt: skip
    with pytest.raises(ValueError, match="scale tensors"):
        train_stacked(
            StackedDenseGCN(2, widths=(4,)), x, y, [torch.arange(5)] * 2, [torch.arange(5, 10)] * 2,
            torch.eye(NUM_NODES), epochs=1, batch_size=4, lr=1e-3, weight_decay=0.0,
            generator=torch.Generator(), scale=(torch.zeros(3, 1, 1, 3), torch.ones(3, 1, 1, 3)),
        )  # fmt: skip


def test_lr_factor_warmup_then_cosine_by_hand() -> None:
    # 4 warm-up steps: 1/4, 2/4, 3/4, 1; then half a cosine over the remaining 8 steps.
    got = [lr_factor(t, 12, "cosine", 4) for t in range(12)]
    assert got[:4] == [0.25, 0.5, 0.75, 1.0]
    assert (
        got[4] == 1.0
        and got[8] == pytest.approx(0.5)
        and got[11] == pytest.approx(0.5 * (1 + math.cos(math.pi * 7 / 8)))
    )
    assert [lr_factor(t, 12, "constant", 2) for t in range(4)] == [0.5, 1.0, 1.0, 1.0]
    assert lr_factor(5, 12, "constant") == 1.0
    with pytest.raises(ValueError, match="train.lr_schedule"):
        lr_factor(0, 12, "linear")


def test_member_clipping_equals_clip_grad_norm_of_each_member_alone() -> None:
    torch.manual_seed(0)
    lone = [TactileGCN(widths=(8, 16)) for _ in range(3)]
    stacked = StackedDenseGCN.from_modules(lone)
    x, y = toy_problem(20)
    adj = normalized_adjacency(ring_graph(), NUM_NODES)
    logp = stacked(x.expand(3, *x.shape), adj)
    (-logp.gather(-1, y.expand(3, -1).unsqueeze(-1)).sum() * 10).backward()
    for model in lone:
        data = pyg_batch(x, y, ring_graph())
        (F.nll_loss(model(data.x, data.edge_index), data.y, reduction="sum") * 10).backward()
    norms = clip_member_grad_norms_(list(stacked.parameters()), 1.0)
    for i, model in enumerate(lone):
        before = torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        assert norms[i].item() == pytest.approx(before.item(), rel=1e-4)
        assert before > 1.0  # the case that clips
        # the stacked member's clipped gradient is the lone model's clipped gradient
        w = stacked.conv_weights[0].grad[i]
        torch.testing.assert_close(w, model.convs[0].lin.weight.grad.t(), atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(
            stacked.lin1_weight.grad[i], model.lin1.weight.grad.t(), atol=1e-5, rtol=1e-4
        )


def train_lone_scheduled(model, x, y, edge_index, epochs_of_batches, lr, wd, warmup, max_norm):
    """Plain PyG loop with torch's own schedulers (linear warm-up, then cosine) and clipping."""
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=wd)
    total = sum(len(b) for b in epochs_of_batches)
    scheduler = torch.optim.lr_scheduler.SequentialLR(
        optimizer,
        [
            torch.optim.lr_scheduler.LinearLR(optimizer, 1 / warmup, 1.0, total_iters=warmup - 1),
            torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=total - warmup),
        ],
        milestones=[warmup],
    )
    model.train()
    for batches in epochs_of_batches:
        for idx in batches:
            data = pyg_batch(x[idx], y[idx], edge_index)
            loss = F.nll_loss(model(data.x, data.edge_index, data.batch), data.y)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), max_norm)
            optimizer.step()
            scheduler.step()


@pytest.mark.parametrize("batch_size", [16, 1])
def test_stacked_schedule_and_clipping_match_torch_schedulers(batch_size: int) -> None:
    # float64 as in the test above. Batch size 1 with unequal members also covers the wrap-around
    # of the smaller members (their schedules replay through member_batches as well).
    dtype = torch.float64
    train_sizes = [30, 29, 28] if batch_size == 1 else [80, 81, 79]
    num_samples, epochs, lr, wd, max_norm = 120, 2, 5e-3, 1e-3, 0.5
    x, y = toy_problem(num_samples)
    x = x.to(dtype)
    train_idx, val_idx = split(num_samples, train_sizes)
    edge_index = ring_graph()
    adj = normalized_adjacency(edge_index, NUM_NODES, dtype=dtype)
    torch.manual_seed(1)
    lone = [TactileGCN(widths=(8, 16)).to(dtype) for _ in train_sizes]
    stacked = StackedDenseGCN.from_modules(lone)
    steps = steps_per_epoch(train_sizes, batch_size)
    warmup = 3
    gen = torch.Generator().manual_seed(7)
    replay = torch.Generator().set_state(gen.get_state())
    history = train_stacked(
        stacked, x, y, train_idx, val_idx, adj,
        epochs=epochs, batch_size=batch_size, lr=lr, weight_decay=wd, generator=gen,
        lr_schedule="cosine", warmup_epochs=warmup / steps, grad_clip=max_norm,
    )  # fmt: skip
    schedules = [batch_schedule(train_idx, batch_size, replay) for _ in range(epochs)]
    for i, model in enumerate(lone):
        train_lone_scheduled(
            model, x, y, edge_index, [s.member_batches(i) for s in schedules],
            lr, wd, warmup, max_norm,
        )  # fmt: skip
        trained = stacked.member(i).state_dict()
        for key, value in model.state_dict().items():
            torch.testing.assert_close(trained[key], value, atol=1e-9, rtol=0, msg=key)
        model.eval()
        with torch.no_grad():
            data = pyg_batch(x[val_idx[i]], y[val_idx[i]], edge_index)
            pred = model(data.x, data.edge_index).argmax(1)
        assert history.val_pos_rate[-1, i].item() == pytest.approx(pred.double().mean().item())


def test_manual_and_autograd_backward_train_the_same_models() -> None:
    # The hand-written backward (the default) against autograd through the model's forward, in
    # float64 with per-member scaling, a head activation, clipping and a cosine schedule.
    dtype = torch.float64
    x, y = toy_problem(90)
    x = x.to(dtype)
    train_idx, val_idx = split(90, [60, 61], seed=4)
    adj = normalized_adjacency(ring_graph(), NUM_NODES, dtype=dtype)
    gen = torch.Generator().manual_seed(9)
    scale = (
        torch.randn(2, 1, 1, 3, generator=gen, dtype=dtype),
        torch.rand(2, 1, 1, 3, generator=gen, dtype=dtype) + 0.5,
    )
    results = {}
    for backward in ("manual", "autograd"):
        model = StackedDenseGCN(2, widths=(8, 16), head_activation="relu").to(dtype)
        model.reset_parameters(generator=torch.Generator().manual_seed(3))
        history = train_stacked(
            model, x, y, train_idx, val_idx, adj,
            epochs=3, batch_size=16, lr=5e-3, weight_decay=1e-3,
            generator=torch.Generator().manual_seed(8), scale=scale,
            lr_schedule="cosine", grad_clip=1.0, backward=backward,
        )  # fmt: skip
        results[backward] = (model.state_dict(), history)
    (manual, h_manual), (auto, h_auto) = results["manual"], results["autograd"]
    for key, value in auto.items():
        torch.testing.assert_close(manual[key], value, atol=1e-11, rtol=0, msg=key)
    torch.testing.assert_close(h_manual.train_loss, h_auto.train_loss, atol=1e-12, rtol=0)
    assert torch.equal(h_manual.val_acc, h_auto.val_acc)
    assert (h_manual.train_loss[-1] < h_manual.train_loss[0]).all()  # it did train


def test_train_stacked_rejects_an_unknown_backward() -> None:
    x, y = toy_problem(10)
    with pytest.raises(ValueError, match="backward: expected one of"):
        train_stacked(
            StackedDenseGCN(1, widths=(4,)), x, y, [torch.arange(5)], [torch.arange(5, 10)],
            torch.eye(NUM_NODES), epochs=1, batch_size=4, lr=1e-3, weight_decay=0.0,
            generator=torch.Generator(), backward="numeric",
        )  # fmt: skip
