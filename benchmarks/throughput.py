"""Training throughput of the depth-5 TactileGCN: stacked CV members vs plain PyG.

Run from the repository root::

    python benchmarks/throughput.py                      # default run, ~30 s on 2 CPU cores
    python benchmarks/throughput.py --device cuda        # on a GPU
    python benchmarks/throughput.py --profile --skip-pyg # where the stacked step spends its time

Throughput is counted in *sample-steps per second*: one training sample going through forward,
backward and the optimiser step, summed over every model trained. For the stacked trainer that is
``sum(train sizes) x epochs / time``; for PyG it is graphs processed per second.

The last line printed is one JSON object with all figures (see README.md next to this file).
"""

from __future__ import annotations

import torch

# Must come before any torch op: denormal floats make CPU training ~10x slower after ~12 epochs,
# and the flag only reaches torch's pool threads created after it is set.
torch.set_flush_denormal(True)

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import torch.nn.functional as F  # noqa: E402

from tactilegcn.data.graphs import load_graphs  # noqa: E402
from tactilegcn.models.backward import StackedBackprop
from tactilegcn.models.gcn import TactileGCN, normalized_adjacency, widths_for_depth
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.folds import cv_folds  # noqa: E402
from tactilegcn.training.loop import (  # noqa: E402
    _member_accuracy,
    _pad_indices,
    batch_schedule,
    eval_batch_size_for,
    train_stacked,
)
from tactilegcn.training.scaling import fit_stacked_scalers  # noqa: E402

DEPTH = 5
FOLDS = 5
SEED = 0
LR = 0.01
WEIGHT_DECAY = 5e-4
NUM_NODES = 24
IN_CHANNELS = 3
HIDDEN = 128
CLASSES = 2


# --------------------------------------------------------------------------------------------
# helpers


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def now(device: torch.device) -> float:
    sync(device)
    return time.perf_counter()


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_flags(wanted: Sequence[str] = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")) -> list[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                return [f for f in wanted if f in have]
    except OSError:
        pass
    return []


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


def fmt_rate(x: float | None) -> str:
    return "-" if x is None else f"{x:,.0f}"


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


# --------------------------------------------------------------------------------------------
# 1. stacked training through train_stacked


def validation_seconds(setup: StackSetup, model: StackedDenseGCN, reps: int = 3) -> float:
    """Best time of one validation pass as train_stacked runs it (eval mode, its default chunks).

    The validation inputs are gathered once before timing, as train_stacked does before its
    epoch loop.
    """
    device = setup.device
    index, mask = _pad_indices(setup.val_idx, device)
    shift, factor = (t.to(device) for t in setup.scale)
    x_val = (setup.x.to(device)[index] - shift) * factor
    y_val, adj = setup.y.to(device)[index], setup.adj.to(device)
    chunk = eval_batch_size_for(setup.num_members, device)
    was_training = model.training
    model.eval()
    best = math.inf
    for _ in range(reps):
        t0 = now(device)
        _member_accuracy(model, x_val, y_val, mask, adj, chunk)
        best = min(best, now(device) - t0)
    model.train(was_training)
    return best


def epoch_prep_seconds(setup: StackSetup, batch_size: int, reps: int = 3) -> float:
    """Best time of train_stacked's per-epoch preparation: shuffle and gather the batches."""
    device = setup.device
    shift, factor = (t.to(device) for t in setup.scale)
    x, y = setup.x.to(device), setup.y.to(device)
    s, n = setup.num_members, x.size(0)
    source = ((x.unsqueeze(0) - shift) * factor).reshape(s * n, *x.shape[1:])
    offsets = torch.arange(s, device=device)[:, None] * n
    gen = torch.Generator().manual_seed(SEED + 1)
    best = math.inf
    for _ in range(reps):
        t0 = now(device)
        sched = batch_schedule(setup.train_idx, batch_size, gen)
        index = sched.index.to(device)
        counts = sched.counts.to(device=device, dtype=x.dtype)
        _ = sched.mask.to(device=device, dtype=x.dtype) / counts[..., None]
        _ = source[index + offsets], y[index].unsqueeze(-1)
        best = min(best, now(device) - t0)
    return best


def bench_stacked(
    setup: StackSetup, epochs: int, warmup: int, batch_size: int, backward: str = "manual"
) -> dict:
    device = setup.device
    model = setup.new_model()
    stamps: list[float] = []

    def on_epoch(epoch: int, loss: torch.Tensor, acc: torch.Tensor) -> None:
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
    prep_s = epoch_prep_seconds(setup, batch_size)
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
# step loop: train_stacked's hot loop on its own (profiling, breakdown, torch.compile)


def stacked_step_loop(
    setup: StackSetup,
    batch_size: int,
    steps: int,
    warmup_steps: int,
    *,
    compile_model: bool = False,
    breakdown: bool = False,
    profile: bool = False,
    profile_rows: int = 25,
    profile_shapes: bool = False,
    bf16: bool = False,
    backward: str = "manual",
) -> dict:
    """Run ``warmup_steps + steps`` optimiser steps exactly as train_stacked's inner loop does.

    ``backward`` is train_stacked's: ``manual`` (StackedBackprop, forward and backward in one
    call) or ``autograd`` (the model's forward, then ``loss.backward()``; ``compile_model`` and
    ``bf16`` need it). With ``breakdown`` the forward (incl. loss), backward and optimiser phases
    are timed separately (with a device synchronisation between them, which costs a little on a
    GPU); for ``manual`` the backward phase is part of the forward one.
    """
    manual = backward == "manual" and not (compile_model or bf16)
    device = setup.device
    model = setup.new_model()
    forward: Callable = model
    compile_s = None
    shift, factor = (t.to(device) for t in setup.scale)
    x = setup.x.to(device)
    y = setup.y.to(device)
    adj = setup.adj.to(device)
    s, n = setup.num_members, x.size(0)
    source = ((x.unsqueeze(0) - shift) * factor).reshape(s * n, *x.shape[1:])
    offsets = torch.arange(s, device=device)[:, None] * n
    optimizer = torch.optim.Adam(
        model.parameters(), lr=LR, weight_decay=WEIGHT_DECAY, fused=device.type in ("cpu", "cuda")
    )
    gen = torch.Generator().manual_seed(SEED + 1)
    backprop = StackedBackprop(model) if manual else None

    def batches():
        while True:
            sched = batch_schedule(setup.train_idx, batch_size, gen)
            index = sched.index.to(device)
            counts = sched.counts.to(device=device, dtype=x.dtype)
            weights = sched.mask.to(device=device, dtype=x.dtype) / counts[..., None]
            xb_all, yb_all = source[index + offsets], y[index].unsqueeze(-1)
            if manual:  # train_stacked's layout for StackedBackprop
                xb_all, yb_all = xb_all.transpose(2, 3).contiguous(), yb_all.squeeze(-1)
            for t in range(sched.num_steps):
                yield xb_all[t], yb_all[t], weights[t], int(sched.counts[t].sum())

    phases = {"forward": 0.0, "backward": 0.0, "optimizer": 0.0}

    def step(xb, yb, w) -> None:
        if breakdown:
            t0 = now(device)
        if backprop is not None:
            backprop(xb, yb, w, adj)
            if breakdown:
                t1 = t2 = now(device)
        elif bf16:
            with torch.autocast(device.type, dtype=torch.bfloat16):
                logp = forward(xb, adj).float()
        else:
            logp = forward(xb, adj)
        if backprop is None:
            nll = -logp.gather(-1, yb).squeeze(-1)
            member_loss = (nll * w).sum(dim=1)
            if breakdown:
                t1 = now(device)
            optimizer.zero_grad(set_to_none=True)
            member_loss.sum().backward()
            if breakdown:
                t2 = now(device)
        optimizer.step()
        if breakdown:
            t3 = now(device)
            phases["forward"] += t1 - t0
            phases["backward"] += t2 - t1
            phases["optimizer"] += t3 - t2

    it = batches()
    if compile_model:
        forward = torch.compile(model)
        xb, yb, w, _ = next(it)
        t0 = now(device)
        step(xb, yb, w)
        compile_s = now(device) - t0
    for _ in range(warmup_steps):
        xb, yb, w, _ = next(it)
        step(xb, yb, w)
    data = [next(it) for _ in range(steps)]  # drawn up front: time the steps, not the gathers
    for key in phases:
        phases[key] = 0.0
    table = None
    if profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        activities = [ProfilerActivity.CPU]
        if device.type == "cuda":
            activities.append(ProfilerActivity.CUDA)
        with torch_profile(activities=activities, record_shapes=profile_shapes) as prof:
            t0 = now(device)
            for xb, yb, w, _ in data:
                step(xb, yb, w)
            elapsed = now(device) - t0
        sort = "self_cuda_time_total" if device.type == "cuda" else "self_cpu_time_total"
        averages = prof.key_averages(group_by_input_shape=profile_shapes)
        table = averages.table(sort_by=sort, row_limit=profile_rows)
    else:
        t0 = now(device)
        for xb, yb, w, _ in data:
            step(xb, yb, w)
        elapsed = now(device) - t0
    samples = sum(c for *_, c in data)
    out = {
        "members": s,
        "batch_size": batch_size,
        "steps": steps,
        "compiled": compile_model,
        "bf16_autocast": bf16,
        "backward": "manual" if manual else "autograd",
        "profiled": profile,
        "seconds": elapsed,
        "ms_per_step": 1e3 * elapsed / steps,
        "rate": samples / elapsed,
        "compile_seconds": compile_s,
        "profile_table": table,
    }
    if breakdown:
        if manual:  # one call does both
            phases = {"forward_and_backward": phases["forward"], "optimizer": phases["optimizer"]}
        total = sum(phases.values())
        out["phase_seconds"] = dict(phases)
        out["phase_share"] = {k: v / total for k, v in phases.items()}
    return out


# --------------------------------------------------------------------------------------------
# 2./3. plain PyG, one model at a time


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


# --------------------------------------------------------------------------------------------
# 4. matmul ceiling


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


def malloc_no_mmap() -> bool:
    """Ask glibc to serve large blocks from the heap and keep freed memory (no mmap per block).

    Like starting the process with ``MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=<huge>``.
    Without it, every activation tensor above glibc's mmap threshold (at most 32 MiB) is a fresh
    mmap whose pages are faulted in and zeroed by the kernel on every step.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        m_trim_threshold, m_mmap_max = -1, -4
        ok = libc.mallopt(m_mmap_max, 0) == 1
        return ok and libc.mallopt(m_trim_threshold, -1) == 1  # -1: never trim
    except (OSError, AttributeError):
        return False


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


def median_range(values: Sequence[float | None]) -> tuple[float | None, list[float] | None]:
    """Median and [min, max] of the values that are not None; (None, None) if there are none."""
    import statistics

    got = [v for v in values if v is not None]
    if not got:
        return None, None
    return statistics.median(got), [min(got), max(got)]


def run_rounds(setup: StackSetup, args: argparse.Namespace, flop_dense: float) -> list[dict]:
    """``args.rounds`` rounds of the contenders, interleaved, the order rotated every round.

    Each round's ratios compare figures measured minutes apart at most, so the machine's drift
    (up to 2x on shared hardware) cancels far better than between separate runs.
    """
    device = setup.device
    contenders = ["stacked", "matmul"]
    if not args.skip_autograd:
        contenders[1:1] = ["stacked_autograd"]
    if not args.skip_pyg:
        contenders[1:1] = ["pyg_b32"] + ([] if args.skip_b1 else ["pyg_b1"])
    thread_counts = [int(t) for t in str(args.pyg_threads).split(",") if t.strip()]
    rounds = []
    for r in range(args.rounds):
        order = contenders[r % len(contenders) :] + contenders[: r % len(contenders)]
        res: dict = {}
        for name in order:
            if name == "stacked":
                res[name] = bench_stacked(setup, args.epochs, args.warmup_epochs, args.batch_size)
            elif name == "stacked_autograd":
                res[name] = bench_stacked(
                    setup, args.epochs, args.warmup_epochs, args.batch_size, backward="autograd"
                )
            elif name == "pyg_b32":
                res[name] = fastest_pyg(setup, 32, args.pyg_b32_steps or None, 10, thread_counts)
            elif name == "pyg_b1":
                res[name] = fastest_pyg(setup, 1, args.pyg_b1_steps, 20, thread_counts)
            else:
                res[name] = bench_matmul(args.matmul_size, args.matmul_reps, device)
        stacked = res["stacked"]["rate_train_only"]
        b32 = res.get("pyg_b32", {}).get("rate")
        b1 = res.get("pyg_b1", {}).get("rate")
        mm = res["matmul"]["gflops"]
        autograd = res.get("stacked_autograd", {}).get("rate_train_only")
        row = {
            "order": order,
            "stacked": stacked,
            "stacked_autograd": autograd,
            "ratio_manual_vs_autograd": None if autograd is None else stacked / autograd,
            "stacked_with_val": res["stacked"]["rate_with_val"],
            "pyg_b32": b32,
            "pyg_b32_threads": res.get("pyg_b32", {}).get("threads"),
            "pyg_b1": b1,
            "pyg_b1_threads": res.get("pyg_b1", {}).get("threads"),
            "matmul_gflops": mm,
            "ratio_vs_pyg_b32": None if b32 is None else stacked / b32,
            "ratio_vs_pyg_b1": None if b1 is None else stacked / b1,
            "matmul_share": stacked * flop_dense / 1e9 / mm,
            "detail": res,
        }
        rounds.append(row)
        print(
            f"# round {r + 1}/{args.rounds} ({' '.join(order)}): stacked {fmt_rate(stacked)}, "
            f"stacked autograd {fmt_rate(autograd)}, "
            f"pyg b32 {fmt_rate(b32)} ({row['pyg_b32_threads']} thr), "
            f"pyg b1 {fmt_rate(b1)} ({row['pyg_b1_threads']} thr), matmul {mm:.0f} GFLOP/s; "
            f"ratio b32 {'-' if b32 is None else f'{stacked / b32:.1f}'}x, "
            f"share of matmul {100 * row['matmul_share']:.1f}%",
            flush=True,
        )
    return rounds


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--epochs", type=int, default=3, help="timed stacked epochs (default 3)")
    p.add_argument("--warmup-epochs", type=int, default=1, help="untimed first epochs (1)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    p.add_argument("--graph-root", default="data/graphs")
    p.add_argument(
        "--members",
        type=int,
        default=50,
        help="fold-models per k: the first M folds of ceil(M/5) rounds x 5 folds (50)",
    )
    p.add_argument(
        "--ks",
        default="0",
        help="comma-separated k values stacked together, each with its own Â and --members "
        "fold-models (default 0; the connectivity sweep is 0,1,3,5,...,23)",
    )
    p.add_argument("--batch-size", type=int, default=32, help="stacked batch size (32)")
    p.add_argument("--skip-pyg", action="store_true", help="skip both PyG baselines")
    p.add_argument(
        "--skip-autograd",
        action="store_true",
        help="skip the stacked_autograd row (train_stacked with backward=autograd, the trainer "
        "before the hand-written backward)",
    )
    p.add_argument("--skip-b1", action="store_true", help="skip the PyG batch-size-1 baseline")
    p.add_argument(
        "--skip-stacked-b1",
        action="store_true",
        help="skip the stacked batch-size-1 row (one epoch of the authors' protocol, ~30 s on 2 "
        "CPU cores at 50 members)",
    )
    p.add_argument(
        "--stacked-b1-epochs", type=int, default=1, help="timed stacked batch-1 epochs (1)"
    )
    p.add_argument("--pyg-b32-steps", type=int, default=0, help="0: one full epoch (default)")
    p.add_argument("--pyg-b1-steps", type=int, default=500)
    p.add_argument("--matmul-size", type=int, default=2048)
    p.add_argument("--matmul-reps", type=int, default=5)
    p.add_argument(
        "--profile",
        action="store_true",
        help="also profile train_stacked's step loop (torch.profiler) and time its phases",
    )
    p.add_argument("--profile-steps", type=int, default=30)
    p.add_argument("--profile-rows", type=int, default=25)
    p.add_argument(
        "--profile-shapes",
        action="store_true",
        help="with --profile: record input shapes and group the table by them",
    )
    p.add_argument(
        "--compile",
        action="store_true",
        help="also time the step loop eager vs with torch.compile'd forward",
    )
    p.add_argument(
        "--bf16",
        action="store_true",
        help="also time the step loop with the forward under bf16 autocast (throughput only)",
    )
    p.add_argument(
        "--malloc-no-mmap",
        action="store_true",
        help="glibc: no mmap for large blocks, no trimming (cuts page faults at large S)",
    )
    p.add_argument("--loop-steps", type=int, default=60, help="steps per step-loop timing (60)")
    p.add_argument(
        "--backward",
        choices=("manual", "autograd"),
        default="manual",
        help="train_stacked's backward in the --profile step loops (manual: StackedBackprop, the "
        "default; autograd: the model's forward + loss.backward(), the earlier trainer)",
    )
    p.add_argument(
        "--rounds",
        type=int,
        default=5,
        help="interleaved rounds of the contenders (stacked, PyG b32, PyG b1, matmul; the order "
        "rotates each round); ratios are taken within a round and reported as their median and "
        "range over rounds (5)",
    )
    p.add_argument(
        "--pyg-threads",
        default="1,0",
        help="torch thread counts the PyG rows try in every round (0: the benchmark's own); the "
        "fastest one is the round's PyG figure (default 1,0)",
    )
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    malloc_tuned = malloc_no_mmap() if args.malloc_no_mmap else False
    if args.malloc_no_mmap and not malloc_tuned:
        print("# --malloc-no-mmap: mallopt not available, ignored", file=sys.stderr)
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    if args.device == "auto":
        device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    else:
        device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print("--device cuda: no CUDA device available", file=sys.stderr)
        return 2
    ks = [int(k) for k in args.ks.split(",") if k.strip()]
    setup = StackSetup(args.graph_root, ks, args.members, device)
    threads = torch.get_num_threads()
    dev_name = torch.cuda.get_device_name(device) if device.type == "cuda" else cpu_model()
    print(
        f"# torch {torch.__version__} on {device} ({dev_name}), {threads} threads; "
        f"depth {DEPTH} widths {'-'.join(map(str, setup.widths))}, k={args.ks}, "
        f"{setup.num_members} members",
        flush=True,
    )

    results: dict = {}
    flop_model = flops_per_sample_step(setup.widths, "out")
    flop_dense = flops_per_sample_step(setup.widths, "in")
    print(f"# {args.rounds} interleaved rounds ...", flush=True)
    rounds = run_rounds(setup, args, flop_dense)
    # the detailed rows below are the median round's (by stacked rate); the headline figures
    # are medians over rounds, each ratio the median of the per-round ratios
    by_rate = sorted(rounds, key=lambda row: row["stacked"])
    median_round = by_rate[(len(by_rate) - 1) // 2]["detail"]
    st = median_round["stacked"]
    results["stacked"] = st

    st1 = None
    if not args.skip_stacked_b1:
        # The authors' protocol: batch size 1, every member advances by one grasp per step.
        print("# stacked batch 1 (train_stacked) ...", flush=True)
        st1 = bench_stacked(setup, args.stacked_b1_epochs, 0, 1)
        results["stacked_b1"] = st1
    st1_auto = None
    if not args.skip_stacked_b1 and not args.skip_autograd:
        print("# stacked batch 1, backward=autograd (train_stacked) ...", flush=True)
        st1_auto = bench_stacked(setup, args.stacked_b1_epochs, 0, 1, backward="autograd")
        results["stacked_b1_autograd"] = st1_auto

    step_loops: dict = {}
    if args.profile:
        print(f"# profiling {args.profile_steps} stacked steps ...", flush=True)
        prof = stacked_step_loop(
            setup,
            args.batch_size,
            args.profile_steps,
            5,
            profile=True,
            profile_rows=args.profile_rows,
            profile_shapes=args.profile_shapes,
            backward=args.backward,
        )
        print(prof.pop("profile_table"))
        print(
            f"# profiled loop: {prof['ms_per_step']:.2f} ms/step, "
            f"{fmt_rate(prof['rate'])} sample-steps/s (profiler overhead included)"
        )
        step_loops["profiled"] = prof
        br = stacked_step_loop(
            setup, args.batch_size, args.loop_steps, 5, breakdown=True, backward=args.backward
        )
        br.pop("profile_table")
        shares = ", ".join(
            f"{k} {1e3 * br['phase_seconds'][k] / br['steps']:.2f} ms ({100 * v:.0f}%)"
            for k, v in br["phase_share"].items()
        )
        print(f"# phases per step: {shares}")
        step_loops["breakdown"] = br
    if args.compile or args.profile or args.bf16:
        eager = stacked_step_loop(
            setup, args.batch_size, args.loop_steps, 5, backward=args.backward
        )
        eager.pop("profile_table")
        step_loops["eager"] = eager
        print(f"# step loop eager: {eager['ms_per_step']:.2f} ms/step, {fmt_rate(eager['rate'])}/s")
    if args.compile:
        print("# torch.compile of the stacked forward ...", flush=True)
        try:
            comp = stacked_step_loop(setup, args.batch_size, args.loop_steps, 5, compile_model=True)
            comp.pop("profile_table")
            step_loops["compiled"] = comp
            print(
                f"# step loop compiled: {comp['ms_per_step']:.2f} ms/step, "
                f"{fmt_rate(comp['rate'])}/s "
                f"(first step incl. compile {comp['compile_seconds']:.1f} s)"
            )
        except Exception as exc:  # record, don't fail the benchmark
            step_loops["compiled"] = {"error": f"{type(exc).__name__}: {exc}"[:500]}
            print(f"# torch.compile failed: {step_loops['compiled']['error']}")
    if args.bf16:
        print("# bf16 autocast of the stacked forward (throughput only) ...", flush=True)
        try:
            half = stacked_step_loop(setup, args.batch_size, args.loop_steps, 5, bf16=True)
            half.pop("profile_table")
            step_loops["bf16"] = half
            print(
                f"# step loop bf16: {half['ms_per_step']:.2f} ms/step, {fmt_rate(half['rate'])}/s"
            )
        except Exception as exc:
            step_loops["bf16"] = {"error": f"{type(exc).__name__}: {exc}"[:500]}
            print(f"# bf16 autocast failed: {step_loops['bf16']['error']}")
    if step_loops:
        results["step_loop"] = step_loops

    stat = {
        key: median_range([row[key] for row in rounds])
        for key in (
            "stacked",
            "stacked_with_val",
            "stacked_autograd",
            "ratio_manual_vs_autograd",
            "pyg_b32",
            "pyg_b1",
            "matmul_gflops",
            "ratio_vs_pyg_b32",
            "ratio_vs_pyg_b1",
            "matmul_share",
        )
    }
    mm = {"n": args.matmul_size, "reps": args.matmul_reps, "gflops": stat["matmul_gflops"][0]}
    b32, b1 = stat["pyg_b32"][0], stat["pyg_b1"][0]
    for name in ("pyg_b32", "pyg_b1"):
        if name in median_round:
            results[name] = median_round[name]

    def gflops(rate: float | None, flop: float) -> float | None:
        return None if rate is None else rate * flop / 1e9

    rows = [
        (
            f"stacked S={st['members']} b{st['batch_size']}, training only (headline)",
            stat["stacked"][0],
            st["ms_per_step"],
            flop_dense,
        ),
        (
            f"stacked S={st['members']} b{st['batch_size']}, incl. validation pass",
            stat["stacked_with_val"][0],
            None,
            flop_dense,
        ),
    ]
    if stat["stacked_autograd"][0] is not None:
        auto = median_round.get("stacked_autograd", {})
        rows.append(
            (
                f"stacked S={st['members']} b{st['batch_size']}, backward=autograd",
                stat["stacked_autograd"][0],
                auto.get("ms_per_step"),
                flop_dense,
            )
        )
    for res, label in ((st1, "training only"), (st1_auto, "backward=autograd")):
        if res is not None:
            rows.append(
                (
                    f"stacked S={res['members']} b1, {label}",
                    res["rate_train_only"],
                    res["ms_per_step"],
                    flop_dense,
                )
            )
    if b32 is not None:
        rows.append(("pyg TactileGCN b32, one model", b32, results["pyg_b32"]["ms_per_step"], None))
    if b1 is not None:
        rows.append(("pyg TactileGCN b1, one model", b1, results["pyg_b1"]["ms_per_step"], None))
    print()
    print(f"# medians over {len(rounds)} rounds (ms/step: the median round's)")
    print(f"{'run':<52} {'sample-steps/s':>15} {'ms/step':>8} {'GFLOP/s':>8} {'% mm':>5}")
    for name, rate, ms, flop in rows:
        g = gflops(rate, flop if flop is not None else flop_model)
        print(
            f"{name:<52} {fmt_rate(rate):>15} {'-' if ms is None else f'{ms:.2f}':>8} "
            f"{g:>8.2f} {100 * g / mm['gflops']:>5.1f}"
        )
    print(
        f"{'matmul fp32 ' + str(mm['n']) + '^2 (median of rounds)':<52} "
        f"{'':>15} {'':>8} {mm['gflops']:>8.1f} {100.0:>5.1f}"
    )
    print(
        f"# FLOPs per sample-step (fwd+bwd = 3 x fwd): {flop_model / 1e6:.3f} MFLOP with "
        f"propagation at C_out (PyG order, used for the PyG rows), {flop_dense / 1e6:.3f} MFLOP "
        "as StackedDenseGCN computes it (propagation at C_in, used for the stacked rows)"
    )
    print(
        f"# stacked: {st['epochs']} timed epochs after {st['warmup_epochs']} warm-up, "
        f"validation {st['val_seconds_per_epoch']:.3f} s/epoch subtracted for the headline "
        f"(batch shuffle+gather, kept in: {st['epoch_prep_seconds']:.3f} s/epoch); "
        f"final mean train loss {st['final_train_loss']:.4f}, val acc {st['final_val_acc']:.4f}"
    )
    if st1 is not None:
        epoch_s = sum(st1["epoch_seconds"]) / len(st1["epoch_seconds"])
        print(
            f"# stacked b1: {st1['steps'] // st1['epochs']} steps per epoch, {epoch_s:.1f} s per "
            f"epoch incl. validation for {st1['members']} fold-models; the authors' 512 epochs "
            f"would take {512 * epoch_s / 3600:.1f} h here "
            + (
                "per configuration"
                if len(ks) == 1
                else f"for all {len(ks)} configurations (k = {args.ks}) together"
            )
        )

    def med(key: str, scale: float = 1.0, unit: str = "x") -> str:
        mid, span = stat[key]
        if mid is None:
            return "-"
        return f"{scale * mid:.1f}{unit} ({scale * span[0]:.1f}-{scale * span[1]:.1f})"

    print(
        f"# per-round ratios, median (range) over {len(rounds)} rounds: stacked / pyg_b32 "
        f"{med('ratio_vs_pyg_b32')}, stacked / pyg_b1 {med('ratio_vs_pyg_b1')}, "
        f"share of the matmul ceiling {med('matmul_share', 100, '%')}, manual / autograd "
        f"backward {med('ratio_manual_vs_autograd')}; PyG threads per round: "
        f"b32 {[row['pyg_b32_threads'] for row in rounds]}, "
        f"b1 {[row['pyg_b1_threads'] for row in rounds]}"
    )

    summary = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "torch": torch.__version__,
        "device": str(device),
        "device_name": dev_name,
        "cpu_model": cpu_model(),
        "cpu_flags": cpu_flags(),
        "threads": threads,
        "malloc_no_mmap": malloc_tuned,
        "depth": DEPTH,
        "widths": list(setup.widths),
        "ks": ks,
        "members": st["members"],
        "batch_size": st["batch_size"],
        "epochs": st["epochs"],
        "warmup_epochs": st["warmup_epochs"],
        "headline": "stacked_sample_steps_per_s = training only (validation time subtracted); "
        "rates are medians over interleaved rounds, ratios and matmul_share medians of the "
        "per-round values",
        "rounds": len(rounds),
        "pyg_threads_tried": [int(t) for t in str(args.pyg_threads).split(",") if t.strip()],
        "stacked_sample_steps_per_s": stat["stacked"][0],
        "stacked_sample_steps_per_s_range": stat["stacked"][1],
        "stacked_with_val_sample_steps_per_s": stat["stacked_with_val"][0],
        "stacked_ms_per_step": st["ms_per_step"],
        "stacked_val_seconds_per_epoch": st["val_seconds_per_epoch"],
        "stacked_epoch_prep_seconds": st["epoch_prep_seconds"],
        "stacked_steps_per_epoch": st["steps"] // st["epochs"],
        "stacked_epoch_seconds_incl_val": st["epoch_seconds"],
        "stacked_final_val_acc": st["final_val_acc"],
        "stacked_autograd_sample_steps_per_s": stat["stacked_autograd"][0],
        "stacked_autograd_sample_steps_per_s_range": stat["stacked_autograd"][1],
        "ratio_manual_vs_autograd": stat["ratio_manual_vs_autograd"][0],
        "ratio_manual_vs_autograd_range": stat["ratio_manual_vs_autograd"][1],
        "stacked_b1_sample_steps_per_s": None if st1 is None else st1["rate_train_only"],
        "stacked_b1_ms_per_step": None if st1 is None else st1["ms_per_step"],
        "stacked_b1_members": None if st1 is None else st1["members"],
        "stacked_b1_epoch_seconds": None
        if st1 is None
        else sum(st1["epoch_seconds"]) / len(st1["epoch_seconds"]),
        "stacked_b1_autograd_sample_steps_per_s": None
        if st1_auto is None
        else st1_auto["rate_train_only"],
        "stacked_b1_autograd_epoch_seconds": None
        if st1_auto is None
        else sum(st1_auto["epoch_seconds"]) / len(st1_auto["epoch_seconds"]),
        "ratio_stacked_b1_vs_pyg_b1": None
        if st1 is None or b1 is None
        else st1["rate_train_only"] / b1,  # the b1 stack is timed once, against PyG's median
        "pyg_b32_sample_steps_per_s": b32,
        "pyg_b32_sample_steps_per_s_range": stat["pyg_b32"][1],
        "pyg_b1_sample_steps_per_s": b1,
        "pyg_b1_sample_steps_per_s_range": stat["pyg_b1"][1],
        "ratio_vs_pyg_b32": stat["ratio_vs_pyg_b32"][0],
        "ratio_vs_pyg_b32_range": stat["ratio_vs_pyg_b32"][1],
        "ratio_vs_pyg_b1": stat["ratio_vs_pyg_b1"][0],
        "ratio_vs_pyg_b1_range": stat["ratio_vs_pyg_b1"][1],
        "matmul_gflops": mm["gflops"],
        "matmul_gflops_range": stat["matmul_gflops"][1],
        "matmul_n": mm["n"],
        "mflop_per_sample_step": flop_model / 1e6,
        "dense_impl_mflop_per_sample_step": flop_dense / 1e6,
        "stacked_gflops": gflops(stat["stacked"][0], flop_dense),
        "matmul_share": stat["matmul_share"][0],
        "matmul_share_range": stat["matmul_share"][1],
        "per_round": [{k: v for k, v in row.items() if k != "detail"} for row in rounds],
    }
    for name, res in step_loops.items():
        if "error" in res:
            summary[f"loop_{name}_error"] = res["error"]
            continue
        summary[f"loop_{name}_sample_steps_per_s"] = res["rate"]
        summary[f"loop_{name}_ms_per_step"] = res["ms_per_step"]
        if res.get("compile_seconds") is not None:
            summary[f"loop_{name}_compile_seconds"] = res["compile_seconds"]
        if "phase_share" in res:
            summary["phase_share"] = res["phase_share"]
            summary["phase_ms_per_step"] = {
                k: 1e3 * v / res["steps"] for k, v in res["phase_seconds"].items()
            }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
