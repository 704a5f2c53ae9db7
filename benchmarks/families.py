"""Training throughput of every model family against the plain PyG loop.

Run from the repository root::

    python benchmarks/families.py                       # every family of params.yaml's `models`
    python benchmarks/families.py --families gin,tactile_cnn --rounds 5

Each family trains its ``--members`` CV fold-models (k = 0, z-scored, batch ``--batch-size``)
through the real trainer (:func:`tactilegcn.training.loop.train_stacked`): the paper's GCN by its
hand-written stacked path (``gcn``), and every family, the GCN included (``gcn_vmap``), as a
``torch.func`` ensemble (:class:`tactilegcn.models.ensemble.MemberEnsemble`, autograd). The
reference is the plain PyG loop (``TactileGCN`` + DataLoader + Adam, one model, batch 32,
``contenders.fastest_pyg``). Contenders run in interleaved rounds (the order rotates each round)
and the figures are medians over rounds, each ratio the median of the per-round ratios, since
this machine's speed drifts by 2x within minutes.

Rates are sample-steps per second: one training sample through forward, backward and the
optimiser step, summed over the members; a family's epochs include their validation pass (so its
rate is a lower bound), PyG's do not. The last line printed is one JSON object.
"""

from __future__ import annotations

from tactilegcn.training.runtime import flush_denormals

flush_denormals()  # before any torch op starts its thread pool

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402

import torch  # noqa: E402
import yaml  # noqa: E402
from contenders import LR, SEED, WEIGHT_DECAY, StackSetup, bench_stacked, fastest_pyg, now  # noqa: E402
from rounds import rotated  # noqa: E402

from tactilegcn.config.views import model_config  # noqa: E402
from tactilegcn.models.ensemble import MemberEnsemble  # noqa: E402
from tactilegcn.training.loop import train_stacked  # noqa: E402
from tactilegcn.training.members import build_members, graph_operator  # noqa: E402

GCN_VMAP = {
    "_target_": "tactilegcn.models.dense.DenseGCN",
    "depth": 5,
    "width_schedule": [8, 8, 16, 16, 32],
    "hidden_channels": 128,
    "head_activation": None,
}


def bench_family(setup: StackSetup, node: dict, epochs: int, batch_size: int) -> dict:
    """One family's members trained ``1 + epochs`` epochs; the last ``epochs`` timed."""
    cfg = model_config(node)
    members = build_members(cfg, setup.num_members, SEED, "kaiming", 3, 24)
    model = MemberEnsemble(members).to(setup.device)
    op = graph_operator(cfg, setup.graphs.edge_index, 24)
    stamps: list[float] = []
    torch.manual_seed(SEED + 3)  # a family's augmentation draws from the global generator
    train_stacked(
        model,
        setup.x,
        setup.y,
        setup.train_idx,
        setup.val_idx,
        op,
        epochs=1 + epochs,
        batch_size=batch_size,
        lr=LR,
        weight_decay=WEIGHT_DECAY,
        generator=torch.Generator().manual_seed(SEED + 1),
        scale=setup.scale,
        on_epoch=lambda *_: stamps.append(now(setup.device)),
        backward="autograd",
    )
    seconds = stamps[-1] - stamps[0]  # after the untimed first epoch
    samples = sum(setup.train_sizes) * epochs
    return {"rate": samples / seconds, "seconds": seconds, "members": setup.num_members}


def contenders(setup: StackSetup, args: argparse.Namespace) -> dict[str, Callable[[], dict]]:
    with open(args.params) as fh:
        families = yaml.safe_load(fh)["models"]
    names = [n for n in args.families.split(",") if n] if args.families else list(families)
    unknown = sorted(set(names) - set(families))
    if unknown:
        raise SystemExit(f"--families: {unknown} not in {args.params}'s models ({list(families)})")
    out: dict[str, Callable[[], dict]] = {
        "pyg_b32": lambda: fastest_pyg(setup, 32, args.pyg_steps, 10, [1, 0]),
        # the hand-written stacked path, with its validation pass like the families
        "gcn": lambda: {
            "rate": bench_stacked(setup, args.epochs, 1, args.batch_size)["rate_with_val"]
        },
        "gcn_vmap": lambda: bench_family(setup, GCN_VMAP, args.epochs, args.batch_size),
    }
    for name in names:
        out[name] = lambda node=families[name]: bench_family(
            setup, node, args.epochs, args.batch_size
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--params", default="params.yaml")
    p.add_argument("--families", default="", help="comma-separated names of `models` (all)")
    p.add_argument("--graph-root", default="data/graphs")
    p.add_argument("--members", type=int, default=10, help="fold-models per family (10)")
    p.add_argument("--epochs", type=int, default=2, help="timed epochs per family (2)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--pyg-steps", type=int, default=200, help="timed PyG steps (200)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=0)
    args = p.parse_args(argv)
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    setup = StackSetup(args.graph_root, [0], args.members, device)
    bench = contenders(setup, args)
    print(f"# torch {torch.__version__} on {device}, {torch.get_num_threads()} threads, "
          f"{setup.num_members} members, batch {args.batch_size}", flush=True)  # fmt: skip
    rows = []
    for r in range(args.rounds):
        row = {}
        for name in rotated(list(bench), r):
            row[name] = rate = bench[name]()["rate"]
            print(
                f"round {r + 1}/{args.rounds} {name:>12}: {rate:10.0f} sample-steps/s", flush=True
            )
        rows.append(row)
    medians = {n: statistics.median(row[n] for row in rows) for n in bench}
    ratios = {
        n: statistics.median(row[n] / row["pyg_b32"] for row in rows)
        for n in bench
        if n != "pyg_b32"
    }
    print(f"{'model':>12} {'sample-steps/s':>15} {'x PyG b32':>10}")
    for n in bench:
        print(f"{n:>12} {medians[n]:15.0f} {ratios.get(n, 1.0):10.1f}")
    summary = {
        "device": device.type,
        "threads": torch.get_num_threads(),
        "members": setup.num_members,
        "batch_size": args.batch_size,
        "rounds": args.rounds,
        "rate_median": medians,
        "ratio_to_pyg_b32_median": ratios,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
