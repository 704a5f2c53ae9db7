"""Interleaved rounds of the contenders, the per-round figures, medians and ranges over rounds.

The machine's speed drifts (up to 2x within minutes on shared hardware), so a ratio of two
figures is taken within one round, where they are measured minutes apart at most; the order
rotates by one every round, so every contender opens one round.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence

from contenders import fmt_rate

#: The per-round figures that get a median and a [min, max] range over the rounds.
STAT_KEYS = (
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


def rotated(names: Sequence[str], r: int) -> list[str]:
    """Round ``r``'s order: ``names`` rotated left by ``r``."""
    k = r % len(names)
    return [*names[k:], *names[:k]]


def round_row(order: list[str], res: dict, flop_dense: float) -> dict:
    """One round's figures from its contenders' results ``res`` (by name); ``detail``: ``res``."""
    stacked = res["stacked"]["rate_train_only"]
    b32 = res.get("pyg_b32", {}).get("rate")
    b1 = res.get("pyg_b1", {}).get("rate")
    mm = res["matmul"]["gflops"]
    autograd = res.get("stacked_autograd", {}).get("rate_train_only")
    return {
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


def print_round(r: int, rounds: int, row: dict) -> None:
    b32 = row["pyg_b32"]
    ratio = "-" if b32 is None else f"{row['stacked'] / b32:.1f}"
    print(
        f"# round {r + 1}/{rounds} ({' '.join(row['order'])}): stacked {fmt_rate(row['stacked'])}, "
        f"stacked autograd {fmt_rate(row['stacked_autograd'])}, "
        f"pyg b32 {fmt_rate(b32)} ({row['pyg_b32_threads']} thr), "
        f"pyg b1 {fmt_rate(row['pyg_b1'])} ({row['pyg_b1_threads']} thr), "
        f"matmul {row['matmul_gflops']:.0f} GFLOP/s; "
        f"ratio b32 {ratio}x, "
        f"share of matmul {100 * row['matmul_share']:.1f}%",
        flush=True,
    )


def run_rounds(
    contenders: dict[str, Callable[[], dict]], rounds: int, flop_dense: float
) -> list[dict]:
    """``rounds`` rounds of ``contenders`` (by name, first round's order), interleaved.

    Round ``r`` runs them in the order rotated by ``r``; each round's row is :func:`round_row`'s.
    ``contenders`` must hold ``stacked`` and ``matmul``.
    """
    names = list(contenders)
    rows = []
    for r in range(rounds):
        order = rotated(names, r)
        res = {name: contenders[name]() for name in order}
        rows.append(round_row(order, res, flop_dense))
        print_round(r, rounds, rows[-1])
    return rows


def median_range(values: Sequence[float | None]) -> tuple[float | None, list[float] | None]:
    """Median and [min, max] of the values that are not None; (None, None) if there are none."""
    got = [v for v in values if v is not None]
    if not got:
        return None, None
    return statistics.median(got), [min(got), max(got)]


def round_stats(rows: Sequence[dict]) -> dict[str, tuple[float | None, list[float] | None]]:
    """:func:`median_range` over the rounds of every figure in :data:`STAT_KEYS`."""
    return {key: median_range([row[key] for row in rows]) for key in STAT_KEYS}


def median_round(rows: Sequence[dict]) -> dict:
    """The contenders' results (``detail``) of the round with the median stacked rate (lower)."""
    by_rate = sorted(rows, key=lambda row: row["stacked"])
    return by_rate[(len(by_rate) - 1) // 2]["detail"]
