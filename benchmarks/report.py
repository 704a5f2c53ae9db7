"""The throughput benchmark's table of medians and its final JSON line (see README.md)."""

from __future__ import annotations

import argparse
import datetime as _dt
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from contenders import DEPTH, fmt_rate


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


@dataclass
class Outcome:
    """Everything one benchmark run measured, for :func:`print_table` and :func:`summary`."""

    args: argparse.Namespace
    device: torch.device
    device_name: str
    threads: int
    malloc_tuned: bool
    ks: list[int]
    widths: Sequence[int]
    flop_model: float  # per sample-step, PyG's order (the PyG rows)
    flop_dense: float  # per sample-step, as StackedDenseGCN computes (the stacked rows)
    rounds: list[dict]  # rounds.run_rounds's rows
    stat: dict  # rounds.round_stats: key -> (median, [min, max])
    detail: dict  # the median round's contender results (rounds.median_round)
    stacked_b1: dict | None
    stacked_b1_autograd: dict | None
    step_loops: dict

    @property
    def matmul_gflops(self) -> float:
        return self.stat["matmul_gflops"][0]


def _gflops(rate: float | None, flop: float) -> float | None:
    return None if rate is None else rate * flop / 1e9


def _epoch_seconds(res: dict | None) -> float | None:
    return None if res is None else sum(res["epoch_seconds"]) / len(res["epoch_seconds"])


def print_table(o: Outcome) -> None:
    """The table of medians (ms/step: the median round's) and the notes under it."""
    st, stat = o.detail["stacked"], o.stat
    label = f"stacked S={st['members']} b{st['batch_size']}"
    rows = [
        (f"{label}, training only (headline)", stat["stacked"][0], st["ms_per_step"], o.flop_dense),
        (f"{label}, incl. validation pass", stat["stacked_with_val"][0], None, o.flop_dense),
    ]
    if stat["stacked_autograd"][0] is not None:
        auto = o.detail.get("stacked_autograd", {})
        rows.append(
            (
                f"{label}, backward=autograd",
                stat["stacked_autograd"][0],
                auto.get("ms_per_step"),
                o.flop_dense,
            )
        )
    for res, what in (
        (o.stacked_b1, "training only"),
        (o.stacked_b1_autograd, "backward=autograd"),
    ):
        if res is not None:
            rows.append(
                (
                    f"stacked S={res['members']} b1, {what}",
                    res["rate_train_only"],
                    res["ms_per_step"],
                    o.flop_dense,
                )
            )
    for name, label_pyg in (("pyg_b32", "b32"), ("pyg_b1", "b1")):
        if stat[name][0] is not None:
            ms = o.detail[name]["ms_per_step"]
            rows.append((f"pyg TactileGCN {label_pyg}, one model", stat[name][0], ms, None))
    mm = o.matmul_gflops
    print()
    print(f"# medians over {len(o.rounds)} rounds (ms/step: the median round's)")
    print(f"{'run':<52} {'sample-steps/s':>15} {'ms/step':>8} {'GFLOP/s':>8} {'% mm':>5}")
    for name, rate, ms, flop in rows:
        g = _gflops(rate, flop if flop is not None else o.flop_model)
        print(
            f"{name:<52} {fmt_rate(rate):>15} {'-' if ms is None else f'{ms:.2f}':>8} "
            f"{g:>8.2f} {100 * g / mm:>5.1f}"
        )
    print(
        f"{'matmul fp32 ' + str(o.args.matmul_size) + '^2 (median of rounds)':<52} "
        f"{'':>15} {'':>8} {mm:>8.1f} {100.0:>5.1f}"
    )
    print(
        f"# FLOPs per sample-step (fwd+bwd = 3 x fwd): {o.flop_model / 1e6:.3f} MFLOP with "
        f"propagation at C_out (PyG order, used for the PyG rows), {o.flop_dense / 1e6:.3f} MFLOP "
        "as StackedDenseGCN computes it (propagation at C_in, used for the stacked rows)"
    )
    print(
        f"# stacked: {st['epochs']} timed epochs after {st['warmup_epochs']} warm-up, "
        f"validation {st['val_seconds_per_epoch']:.3f} s/epoch subtracted for the headline "
        f"(batch shuffle+gather, kept in: {st['epoch_prep_seconds']:.3f} s/epoch); "
        f"final mean train loss {st['final_train_loss']:.4f}, val acc {st['final_val_acc']:.4f}"
    )
    st1 = o.stacked_b1
    if st1 is not None:
        epoch_s = _epoch_seconds(st1)
        print(
            f"# stacked b1: {st1['steps'] // st1['epochs']} steps per epoch, {epoch_s:.1f} s per "
            f"epoch incl. validation for {st1['members']} fold-models; the authors' 512 epochs "
            f"would take {512 * epoch_s / 3600:.1f} h here "
            + (
                "per configuration"
                if len(o.ks) == 1
                else f"for all {len(o.ks)} configurations (k = {o.args.ks}) together"
            )
        )

    def med(key: str, scale: float = 1.0, unit: str = "x") -> str:
        mid, span = stat[key]
        if mid is None:
            return "-"
        return f"{scale * mid:.1f}{unit} ({scale * span[0]:.1f}-{scale * span[1]:.1f})"

    print(
        f"# per-round ratios, median (range) over {len(o.rounds)} rounds: stacked / pyg_b32 "
        f"{med('ratio_vs_pyg_b32')}, stacked / pyg_b1 {med('ratio_vs_pyg_b1')}, "
        f"share of the matmul ceiling {med('matmul_share', 100, '%')}, manual / autograd "
        f"backward {med('ratio_manual_vs_autograd')}; PyG threads per round: "
        f"b32 {[row['pyg_b32_threads'] for row in o.rounds]}, "
        f"b1 {[row['pyg_b1_threads'] for row in o.rounds]}"
    )


def summary(o: Outcome) -> dict:
    """The final JSON line's object."""
    st, stat, st1, st1_auto = o.detail["stacked"], o.stat, o.stacked_b1, o.stacked_b1_autograd
    b1 = stat["pyg_b1"][0]
    out = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "torch": torch.__version__,
        "device": str(o.device),
        "device_name": o.device_name,
        "cpu_model": cpu_model(),
        "cpu_flags": cpu_flags(),
        "threads": o.threads,
        "malloc_no_mmap": o.malloc_tuned,
        "depth": DEPTH,
        "widths": list(o.widths),
        "ks": o.ks,
        "members": st["members"],
        "batch_size": st["batch_size"],
        "epochs": st["epochs"],
        "warmup_epochs": st["warmup_epochs"],
        "headline": "stacked_sample_steps_per_s = training only (validation time subtracted); "
        "rates are medians over interleaved rounds, ratios and matmul_share medians of the "
        "per-round values",
        "rounds": len(o.rounds),
        "pyg_threads_tried": [int(t) for t in str(o.args.pyg_threads).split(",") if t.strip()],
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
        "stacked_b1_epoch_seconds": _epoch_seconds(st1),
        "stacked_b1_autograd_sample_steps_per_s": None
        if st1_auto is None
        else st1_auto["rate_train_only"],
        "stacked_b1_autograd_epoch_seconds": _epoch_seconds(st1_auto),
        "ratio_stacked_b1_vs_pyg_b1": None
        if st1 is None or b1 is None
        else st1["rate_train_only"] / b1,  # the b1 stack is timed once, against PyG's median
        "pyg_b32_sample_steps_per_s": stat["pyg_b32"][0],
        "pyg_b32_sample_steps_per_s_range": stat["pyg_b32"][1],
        "pyg_b1_sample_steps_per_s": b1,
        "pyg_b1_sample_steps_per_s_range": stat["pyg_b1"][1],
        "ratio_vs_pyg_b32": stat["ratio_vs_pyg_b32"][0],
        "ratio_vs_pyg_b32_range": stat["ratio_vs_pyg_b32"][1],
        "ratio_vs_pyg_b1": stat["ratio_vs_pyg_b1"][0],
        "ratio_vs_pyg_b1_range": stat["ratio_vs_pyg_b1"][1],
        "matmul_gflops": o.matmul_gflops,
        "matmul_gflops_range": stat["matmul_gflops"][1],
        "matmul_n": o.args.matmul_size,
        "mflop_per_sample_step": o.flop_model / 1e6,
        "dense_impl_mflop_per_sample_step": o.flop_dense / 1e6,
        "stacked_gflops": _gflops(stat["stacked"][0], o.flop_dense),
        "matmul_share": stat["matmul_share"][0],
        "matmul_share_range": stat["matmul_share"][1],
        "per_round": [{k: v for k, v in row.items() if k != "detail"} for row in o.rounds],
    }
    for name, res in o.step_loops.items():
        if "error" in res:
            out[f"loop_{name}_error"] = res["error"]
            continue
        out[f"loop_{name}_sample_steps_per_s"] = res["rate"]
        out[f"loop_{name}_ms_per_step"] = res["ms_per_step"]
        if res.get("compile_seconds") is not None:
            out[f"loop_{name}_compile_seconds"] = res["compile_seconds"]
        if "phase_share" in res:
            out["phase_share"] = res["phase_share"]
            out["phase_ms_per_step"] = {
                k: 1e3 * v / res["steps"] for k, v in res["phase_seconds"].items()
            }
    return out
