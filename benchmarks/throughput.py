"""Training throughput of the depth-5 TactileGCN: stacked CV members vs plain PyG.

Run from the repository root::

    python benchmarks/throughput.py                      # default run, ~2.5 min on 2 CPU cores
    python benchmarks/throughput.py --device cuda        # on a GPU
    python benchmarks/throughput.py --profile --skip-pyg # where the stacked step spends its time

Throughput is counted in *sample-steps per second*: one training sample going through forward,
backward and the optimiser step, summed over every model trained. For the stacked trainer that is
``sum(train sizes) x epochs / time``; for PyG it is graphs processed per second.

This file is the command line; the contenders are in ``contenders.py`` (every stacked one runs
the real trainer, ``tactilegcn.training.loop``) and ``step_loop.py``, the interleaved rounds in
``rounds.py``, the table and the JSON line in ``report.py``. The last line printed is one JSON
object with all figures (see README.md next to this file).
"""

from __future__ import annotations

from tactilegcn.training.runtime import flush_denormals

flush_denormals()  # before any torch op starts its thread pool (see flush_denormals)

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402

import torch  # noqa: E402
from contenders import (  # noqa: E402
    DEPTH,
    StackSetup,
    bench_stacked,
    flops_per_sample_step,
    round_contenders,
)
from report import Outcome, cpu_model, print_table, summary  # noqa: E402
from rounds import median_round, round_stats, run_rounds  # noqa: E402
from step_loop import run_step_loops  # noqa: E402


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
    flop_dense = flops_per_sample_step(setup.widths, "in")
    print(f"# {args.rounds} interleaved rounds ...", flush=True)
    rounds = run_rounds(round_contenders(setup, args), args.rounds, flop_dense)
    st1 = st1_auto = None
    if not args.skip_stacked_b1:
        # The authors' protocol: batch size 1, every member advances by one grasp per step.
        print("# stacked batch 1 (train_stacked) ...", flush=True)
        st1 = bench_stacked(setup, args.stacked_b1_epochs, 0, 1)
        if not args.skip_autograd:
            print("# stacked batch 1, backward=autograd (train_stacked) ...", flush=True)
            st1_auto = bench_stacked(setup, args.stacked_b1_epochs, 0, 1, backward="autograd")
    outcome = Outcome(
        args=args,
        device=device,
        device_name=dev_name,
        threads=threads,
        malloc_tuned=malloc_tuned,
        ks=ks,
        widths=setup.widths,
        flop_model=flops_per_sample_step(setup.widths, "out"),
        flop_dense=flop_dense,
        rounds=rounds,
        stat=round_stats(rounds),
        # the detailed rows are the median round's (by stacked rate); the headline figures are
        # medians over rounds, each ratio the median of the per-round ratios
        detail=median_round(rounds),
        stacked_b1=st1,
        stacked_b1_autograd=st1_auto,
        step_loops=run_step_loops(setup, args),
    )
    print_table(outcome)
    print(json.dumps(summary(outcome)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
