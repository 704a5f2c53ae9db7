"""Where training runs and the process settings it needs: device, threads, denormal floats."""

from __future__ import annotations

import torch


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else the CPU; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def flush_denormals() -> None:
    """Flush denormal floats to zero in this thread (and in torch pool threads started later).

    Confident predictions push softmax terms below float32's normal range, and without this CPU
    epochs got ~10x slower after ~12 epochs. The flag is per thread and torch's pool threads copy
    it only when they are created, so entry points (``train.py``, the ``tactilegcn`` stages, the
    benchmarks) call this first thing, before any torch op starts the pool; the trainer calls it
    again for its own thread.
    """
    torch.set_flush_denormal(True)


def use_threads(threads: int) -> None:
    """``train.threads``: torch's intra-op threads (0 keeps torch's default)."""
    if threads > 0:
        torch.set_num_threads(threads)
