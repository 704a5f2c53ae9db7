"""The throughput benchmark's contenders: stacked fold-models, plain PyG, the matmul ceiling.

Every stacked figure comes from the real trainer: :func:`bench_stacked` times whole epochs of
:func:`tactilegcn.training.loop.train_stacked` (the step loops of ``step_loop.py`` call
:func:`~tactilegcn.training.loop.train_steps`, the function train_stacked takes its steps with).
Each contender returns a dict of figures; ``rate`` / ``rate_train_only`` are sample-steps per
second (one training sample through forward + backward + optimiser step, summed over models).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F

from tactilegcn.data.graphs import load_graphs
from tactilegcn.models.gcn import TactileGCN, normalized_adjacency, widths_for_depth
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.batches import (
    batch_schedule,
    gather_batches,
    member_rows,
    pad_indices,
    scaled_source,
)
from tactilegcn.training.folds import cv_folds
from tactilegcn.training.loop import eval_batch_size_for, member_accuracy, train_stacked
from tactilegcn.training.scaling import fit_stacked_scalers

DEPTH = 5
FOLDS = 5
SEED = 0
LR = 0.01
WEIGHT_DECAY = 5e-4
NUM_NODES = 24
IN_CHANNELS = 3
HIDDEN = 128
CLASSES = 2


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def now(device: torch.device) -> float:
    """``perf_counter()`` after the device has finished its queued work."""
    sync(device)
    return time.perf_counter()


def fmt_rate(x: float | None) -> str:
    return "-" if x is None else f"{x:,.0f}"


def flops_per_sample_step(
    widths: Sequence[int], propagate_at: str = "out", nodes: int = NUM_NODES
) -> float:
    """Approximate FLOPs of forward + backward for one sample (backward ~ 2 x forward).

    Forward = 2 x multiply-accumulates of the dense path: per GCN layer the propagation
    ``Â [nodes x nodes]`` times a ``[nodes x C]`` feature matrix and the weight product
    ``[nodes x C_in] @ [C_in x C_out]``, then lin1 and lin2. ``propagate_at="out"`` propagates the
    C_out-wide features (PyG's order, transform then propagate); ``"in"`` the C_in-wide ones, which
    is what :class:`StackedDenseGCN` does (propagate then transform). Biases, ReLU and softmax are
    ignored.
    """
    dims = (IN_CHANNELS, *widths)
    macs = 0
    for c_in, c_out in zip(dims[:-1], dims[1:], strict=True):
        macs += nodes * nodes * (c_out if propagate_at == "out" else c_in)
        macs += nodes * c_in * c_out
    macs += nodes * widths[-1] * HIDDEN + HIDDEN * CLASSES
    return 3.0 * 2.0 * macs


# --------------------------------------------------------------------------------------------
# data


class StackSetup:
    """Everything the stacked trainer needs for ``len(ks) x members`` CV fold-models."""

    def __init__(self, graph_root: str, ks: Sequence[int], members: int, device: torch.device):
        self.ks = list(ks)
        graphs = [load_graphs(k, "train", root=graph_root) for k in self.ks]
        g0 = graphs[0]
        for k, g in zip(self.ks[1:], graphs[1:], strict=True):
            if not (torch.equal(g.readings, g0.readings) and torch.equal(g.labels, g0.labels)):
                raise ValueError(f"k={k} has other readings/labels than k={self.ks[0]}")
        self.graphs = g0
        self.x, self.y = g0.readings, g0.labels
        rounds = math.ceil(members / FOLDS)
        folds = cv_folds(self.y.numpy(), rounds, FOLDS, seed=SEED)[:members]
        self.fold_train = [torch.from_numpy(f.train_idx) for f in folds]
        self.fold_val = [torch.from_numpy(f.val_idx) for f in folds]
        # One block of `members` fold-models per k, each block with its own Â.
        self.train_idx = self.fold_train * len(self.ks)
        self.val_idx = self.fold_val * len(self.ks)
        adjs = [normalized_adjacency(g.edge_index, NUM_NODES) for g in graphs]
        if len(adjs) == 1:
            self.adj = adjs[0]
        else:
            self.adj = torch.stack([a for a in adjs for _ in range(members)])
        self.num_members = len(self.train_idx)
        self.scale = fit_stacked_scalers(self.x, self.train_idx, "zscore")
        self.device = device
        self.widths = widths_for_depth(DEPTH)

    def new_model(self) -> StackedDenseGCN:
        model = StackedDenseGCN(self.num_members, widths=self.widths)
        model.reset_parameters(torch.Generator().manual_seed(SEED))
        return model.to(self.device)

    @property
    def train_sizes(self) -> list[int]:
        return [int(t.numel()) for t in self.train_idx]

    def device_inputs(self) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor, torch.Tensor]:
        """``(source, offsets, y, adj)`` on the device, as train_stacked prepares them."""
        x = self.x.to(self.device)
        source, offsets = scaled_source(x, self.scale, self.num_members)
        return source, offsets, self.y.to(self.device), self.adj.to(self.device)


# --------------------------------------------------------------------------------------------
# stacked training through train_stacked


def validation_seconds(setup: StackSetup, model: StackedDenseGCN, reps: int = 3) -> float:
    """Best time of one validation pass as train_stacked runs it (eval mode, its default chunks).

    The validation inputs are gathered once before timing, as train_stacked does before its
    epoch loop.
    """
    device = setup.device
    source, offsets, y, adj = setup.device_inputs()
    index, mask = pad_indices(setup.val_idx, device)
    x_val, y_val = source[member_rows(index, offsets)], y[index]
    chunk = eval_batch_size_for(setup.num_members, device)
    was_training = model.training
    model.eval()
    best = math.inf
    for _ in range(reps):
        t0 = now(device)
        member_accuracy(model, x_val, y_val, mask, adj, chunk)
        best = min(best, now(device) - t0)
    model.train(was_training)
    return best


def epoch_prep_seconds(
    setup: StackSetup, batch_size: int, node_major: bool = True, reps: int = 3
) -> float:
    """Best time of train_stacked's per-epoch preparation: shuffle and gather the batches."""
    device = setup.device
    source, offsets, y, _ = setup.device_inputs()
    gen = torch.Generator().manual_seed(SEED + 1)
    best = math.inf
    for _ in range(reps):
        t0 = now(device)
        sched = batch_schedule(setup.train_idx, batch_size, gen)
        gather_batches(sched, source, y, offsets, node_major=node_major)
        best = min(best, now(device) - t0)
    return best


def bench_stacked(
    setup: StackSetup, epochs: int, warmup: int, batch_size: int, backward: str = "manual"
) -> dict:
    """``warmup + epochs`` epochs of train_stacked; the last ``epochs`` timed, validation apart."""
    device = setup.device
    model = setup.new_model()
    stamps: list[float] = []

    def on_epoch(state: object) -> None:
        stamps.append(now(device))

    t0 = now(device)
    history = train_stacked(
        model,
        setup.x,
        setup.y,
        setup.train_idx,
        setup.val_idx,
        setup.adj,
        epochs=warmup + epochs,
        batch_size=batch_size,
        lr=LR,
        weight_decay=WEIGHT_DECAY,
        generator=torch.Generator().manual_seed(SEED + 1),
        scale=setup.scale,
        on_epoch=on_epoch,
        backward=backward,
    )
    # Epoch intervals between on_epoch calls: training + one validation pass each. Without a
    # warm-up epoch the first interval also holds train_stacked's one-off setup.
    start = stamps[warmup - 1] if warmup > 0 else t0
    with_val = stamps[-1] - start
    val_s = validation_seconds(setup, model)
    prep_s = epoch_prep_seconds(setup, batch_size, node_major=backward == "manual")
    train_only = with_val - epochs * val_s
    samples = sum(setup.train_sizes) * epochs
    steps = math.ceil(max(setup.train_sizes) / batch_size) * epochs
    return {
        "members": setup.num_members,
        "epochs": epochs,
        "warmup_epochs": warmup,
        "batch_size": batch_size,
        "steps": steps,
        "sample_steps": samples,
        "seconds_with_val": with_val,
        "val_seconds_per_epoch": val_s,
        "epoch_prep_seconds": prep_s,
        "seconds_train_only": train_only,
        "rate_train_only": samples / train_only,
        "rate_with_val": samples / with_val,
        "ms_per_step": 1e3 * train_only / steps,
        "setup_and_warmup_seconds": (stamps[warmup - 1] - t0) if warmup > 0 else None,
        "epoch_seconds": [b - a for a, b in zip([t0, *stamps[:-1]], stamps, strict=True)],
        "final_train_loss": float(history.train_loss[-1].mean()),
        "final_val_acc": float(history.val_acc[-1].mean()),
    }


# --------------------------------------------------------------------------------------------
# plain PyG, one model at a time


def bench_pyg(setup: StackSetup, batch_size: int, steps: int | None, warmup_steps: int) -> dict:
    """TactileGCN + PyG DataLoader + Adam on fold 0's training part (z-scored like fold 0).

    ``steps=None`` times one full epoch. Data loading (collation) is inside the timed loop, as it
    is in a plain PyG training loop.
    """
    from torch_geometric.data import Data
    from torch_geometric.loader import DataLoader

    device = setup.device
    idx = setup.fold_train[0]
    shift, factor = (t[0, 0] for t in setup.scale)  # fold 0's scaler, [1, 3] -> [3]
    x = (setup.x[idx] - shift) * factor
    ei = setup.graphs.edge_index
    data = [Data(x=x[i], edge_index=ei, y=setup.y[j].view(1)) for i, j in enumerate(idx.tolist())]
    loader = DataLoader(data, batch_size=batch_size, shuffle=True)
    torch.manual_seed(SEED)
    model = TactileGCN(widths=setup.widths).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=LR, weight_decay=WEIGHT_DECAY)
    model.train()

    def run(max_steps: int | None) -> tuple[int, int, float]:
        done = graphs = 0
        t0 = now(device)
        while max_steps is None or done < max_steps:
            for batch in loader:
                batch = batch.to(device)
                optimizer.zero_grad()
                out = model(batch.x, batch.edge_index, batch.batch)
                loss = F.nll_loss(out, batch.y)
                loss.backward()
                optimizer.step()
                done += 1
                graphs += batch.num_graphs
                if max_steps is not None and done >= max_steps:
                    break
            if max_steps is None:
                break
        return done, graphs, now(device) - t0

    run(warmup_steps)
    done, graphs, elapsed = run(steps)
    return {
        "batch_size": batch_size,
        "steps": done,
        "sample_steps": graphs,
        "seconds": elapsed,
        "rate": graphs / elapsed,
        "ms_per_step": 1e3 * elapsed / done,
        "train_size": len(data),
    }


def fastest_pyg(
    setup: StackSetup, batch_size: int, steps: int | None, warmup: int, thread_counts: list[int]
) -> dict:
    """The plain PyG loop at each of ``thread_counts``; the fastest run, with its ``threads``.

    PyG's small per-batch ops often run faster on one thread than on several, so each round
    gives PyG the thread count that suits it best; the process's setting is restored after.
    """
    before = torch.get_num_threads()
    best = None
    try:
        for count in thread_counts:
            torch.set_num_threads(count or before)
            res = bench_pyg(setup, batch_size, steps, warmup) | {"threads": count or before}
            if best is None or res["rate"] > best["rate"]:
                best = res
    finally:
        torch.set_num_threads(before)
    return best


# --------------------------------------------------------------------------------------------
# matmul ceiling


def bench_matmul(n: int, reps: int, device: torch.device) -> dict:
    a = torch.randn(n, n, device=device)
    b = torch.randn(n, n, device=device)
    c = a @ b  # warm-up
    best = math.inf
    for _ in range(reps):
        t0 = now(device)
        torch.matmul(a, b, out=c)
        best = min(best, now(device) - t0)
    return {"n": n, "reps": reps, "best_seconds": best, "gflops": 2.0 * n**3 / best / 1e9}


# --------------------------------------------------------------------------------------------


def round_contenders(setup: StackSetup, args: argparse.Namespace) -> dict[str, Callable[[], dict]]:
    """The contenders of every round, by name, in the first round's order (command-line options).

    ``stacked``, ``pyg_b32``, ``pyg_b1``, ``stacked_autograd``, ``matmul``, less the skipped ones.
    """
    threads = [int(t) for t in str(args.pyg_threads).split(",") if t.strip()]
    stacked = (args.epochs, args.warmup_epochs, args.batch_size)
    contenders: dict[str, Callable[[], dict]] = {"stacked": lambda: bench_stacked(setup, *stacked)}
    if not args.skip_pyg:
        contenders["pyg_b32"] = lambda: fastest_pyg(
            setup, 32, args.pyg_b32_steps or None, 10, threads
        )
        if not args.skip_b1:
            contenders["pyg_b1"] = lambda: fastest_pyg(setup, 1, args.pyg_b1_steps, 20, threads)
    if not args.skip_autograd:
        contenders["stacked_autograd"] = lambda: bench_stacked(setup, *stacked, backward="autograd")
    contenders["matmul"] = lambda: bench_matmul(args.matmul_size, args.matmul_reps, setup.device)
    return contenders
