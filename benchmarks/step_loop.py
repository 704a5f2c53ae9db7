"""train_stacked's step loop on its own: profiler table, phase split, torch.compile, bf16.

The steps are :func:`tactilegcn.training.loop.train_steps`, the function train_stacked takes every
epoch's steps with, over batches drawn by :func:`~tactilegcn.training.loop.batch_schedule` and
gathered by :func:`~tactilegcn.training.loop.gather_batches` up front (the steps are timed, not
the gathers). The variants only change what train_steps is handed: the model or a compiled /
bf16-autocast forward, :class:`~tactilegcn.models.backward.StackedBackprop`, and an optimiser that
stamps the time around its calls (:class:`TimedOptimizer`, for the phase split).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable

import torch
from contenders import LR, SEED, WEIGHT_DECAY, StackSetup, fmt_rate, now
from torch import Tensor

from tactilegcn.models.backward import StackedBackprop
from tactilegcn.training.batches import EpochBatches, batch_schedule, gather_batches
from tactilegcn.training.loop import train_steps


class TimedOptimizer:
    """Wraps an optimiser and adds up the time of the phases of a train_steps step.

    Each phase ends at a synchronised ``perf_counter()``: the forward (with the loss) at
    ``zero_grad`` (autograd only), the backward at the start of ``step``, the optimiser at its
    end, where the next step's forward begins. With ``StackedBackprop`` (no ``zero_grad``) the
    forward and backward are one phase, ``forward_and_backward``.
    """

    def __init__(self, optimizer: torch.optim.Optimizer, device: torch.device, manual: bool):
        self.optimizer, self.device, self.manual = optimizer, device, manual
        self.param_groups = optimizer.param_groups
        self.phases = dict.fromkeys(
            ("forward_and_backward", "optimizer")
            if manual
            else ("forward", "backward", "optimizer"),
            0.0,
        )
        self.last = 0.0

    def start(self) -> None:
        self.phases = dict.fromkeys(self.phases, 0.0)
        self.last = now(self.device)

    def _lap(self, phase: str) -> None:
        t = now(self.device)
        self.phases[phase] += t - self.last
        self.last = t

    def zero_grad(self, set_to_none: bool = True) -> None:
        self._lap("forward")
        self.optimizer.zero_grad(set_to_none=set_to_none)

    def step(self) -> None:
        self._lap("forward_and_backward" if self.manual else "backward")
        self.optimizer.step()
        self._lap("optimizer")


def draw_steps(
    setup: StackSetup, batch_size: int, n: int, node_major: bool
) -> tuple[EpochBatches, Tensor]:
    """The first ``n`` batches of as many epochs as they need, gathered as train_stacked does.

    Returns them and ``adj`` on the device.
    """
    source, offsets, y, adj = setup.device_inputs()
    gen = torch.Generator().manual_seed(SEED + 1)
    parts: list[EpochBatches] = []
    while sum(p.num_steps for p in parts) < n:
        sched = batch_schedule(setup.train_idx, batch_size, gen)
        parts.append(gather_batches(sched, source, y, offsets, node_major=node_major))
    fields = [f.name for f in dataclasses.fields(EpochBatches)]
    return EpochBatches(**{f: torch.cat([getattr(p, f) for p in parts])[:n] for f in fields}), adj


def steps_slice(batches: EpochBatches, start: int, stop: int) -> EpochBatches:
    """Batches ``start:stop`` (views)."""
    fields = [f.name for f in dataclasses.fields(EpochBatches)]
    return EpochBatches(**{f: getattr(batches, f)[start:stop] for f in fields})


def bf16_forward(
    model: torch.nn.Module, device: torch.device
) -> Callable[[Tensor, Tensor], Tensor]:
    """The model's forward under bf16 autocast, its log-probabilities back in fp32."""

    def forward(x: Tensor, adj: Tensor) -> Tensor:
        with torch.autocast(device.type, dtype=torch.bfloat16):
            return model(x, adj).float()

    return forward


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
    """``warmup_steps + steps`` optimiser steps of train_steps; the last ``steps`` timed.

    ``backward`` is train_stacked's: ``manual`` (StackedBackprop, forward and backward in one
    call) or ``autograd`` (the model's forward, then ``loss.backward()``; ``compile_model`` and
    ``bf16`` need it and imply it). With ``breakdown`` the forward (incl. loss), backward and
    optimiser phases are timed separately (with a device synchronisation between them, which
    costs a little on a GPU); for ``manual`` the backward phase is part of the forward one.
    """
    manual = backward == "manual" and not (compile_model or bf16)
    device = setup.device
    model = setup.new_model()
    model.train()
    optimizer: torch.optim.Optimizer = torch.optim.Adam(
        model.parameters(), lr=LR, weight_decay=WEIGHT_DECAY, fused=device.type in ("cpu", "cuda")
    )
    timed = TimedOptimizer(optimizer, device, manual) if breakdown else None
    if manual:
        step_kw: dict = {"backprop": StackedBackprop(model)}
    elif compile_model:
        step_kw = {"forward": torch.compile(model)}
    else:
        step_kw = {"forward": bf16_forward(model, device) if bf16 else model}
    first = 1 if compile_model else 0
    batches, adj = draw_steps(setup, batch_size, first + warmup_steps + steps, manual)
    loss_sum = torch.zeros(setup.num_members, device=device, dtype=batches.x.dtype)

    def run(start: int, stop: int, opt: torch.optim.Optimizer | TimedOptimizer) -> float:
        t0 = now(device)
        train_steps(steps_slice(batches, start, stop), adj, opt, loss_sum, **step_kw)
        return now(device) - t0

    compile_s = run(0, 1, optimizer) if compile_model else None
    run(first, first + warmup_steps, optimizer)
    timed_steps = (first + warmup_steps, first + warmup_steps + steps)
    table = None
    if timed is not None:
        timed.start()
    if profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        activities = [ProfilerActivity.CPU]
        if device.type == "cuda":
            activities.append(ProfilerActivity.CUDA)
        with torch_profile(activities=activities, record_shapes=profile_shapes) as prof:
            elapsed = run(*timed_steps, timed or optimizer)
        sort = "self_cuda_time_total" if device.type == "cuda" else "self_cpu_time_total"
        averages = prof.key_averages(group_by_input_shape=profile_shapes)
        table = averages.table(sort_by=sort, row_limit=profile_rows)
    else:
        elapsed = run(*timed_steps, timed or optimizer)
    samples = int(batches.counts[slice(*timed_steps)].sum())
    out = {
        "members": setup.num_members,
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
    if timed is not None:
        total = sum(timed.phases.values())
        out["phase_seconds"] = dict(timed.phases)
        out["phase_share"] = {k: v / total for k, v in timed.phases.items()}
    return out


#: The step loops whose failure is recorded (``loop_<name>_error``) instead of raised.
FAILURES = {"compiled": "torch.compile", "bf16": "bf16 autocast"}


def run_step_loops(setup: StackSetup, args: argparse.Namespace) -> dict:
    """The step loops the options ask for (``--profile``, ``--compile``, ``--bf16``), by name."""
    loops: dict = {}

    def loop(name: str, steps: int, **kw) -> dict | None:
        try:
            res = stacked_step_loop(setup, args.batch_size, steps, 5, **kw)
        except Exception as exc:  # record, don't fail the benchmark
            if name not in FAILURES:
                raise
            loops[name] = {"error": f"{type(exc).__name__}: {exc}"[:500]}
            print(f"# {FAILURES[name]} failed: {loops[name]['error']}")
            return None
        table = res.pop("profile_table")
        if table is not None:
            print(table)
        loops[name] = res
        return res

    if args.profile:
        print(f"# profiling {args.profile_steps} stacked steps ...", flush=True)
        prof = loop(
            "profiled",
            args.profile_steps,
            profile=True,
            profile_rows=args.profile_rows,
            profile_shapes=args.profile_shapes,
            backward=args.backward,
        )
        print(
            f"# profiled loop: {prof['ms_per_step']:.2f} ms/step, "
            f"{fmt_rate(prof['rate'])} sample-steps/s (profiler overhead included)"
        )
        br = loop("breakdown", args.loop_steps, breakdown=True, backward=args.backward)
        shares = ", ".join(
            f"{k} {1e3 * br['phase_seconds'][k] / br['steps']:.2f} ms ({100 * v:.0f}%)"
            for k, v in br["phase_share"].items()
        )
        print(f"# phases per step: {shares}")
    if args.compile or args.profile or args.bf16:
        eager = loop("eager", args.loop_steps, backward=args.backward)
        print(f"# step loop eager: {eager['ms_per_step']:.2f} ms/step, {fmt_rate(eager['rate'])}/s")
    if args.compile:
        print("# torch.compile of the stacked forward ...", flush=True)
        comp = loop("compiled", args.loop_steps, compile_model=True)
        if comp is not None:
            print(
                f"# step loop compiled: {comp['ms_per_step']:.2f} ms/step, "
                f"{fmt_rate(comp['rate'])}/s "
                f"(first step incl. compile {comp['compile_seconds']:.1f} s)"
            )
    if args.bf16:
        print("# bf16 autocast of the stacked forward (throughput only) ...", flush=True)
        half = loop("bf16", args.loop_steps, bf16=True)
        if half is not None:
            print(
                f"# step loop bf16: {half['ms_per_step']:.2f} ms/step, {fmt_rate(half['rate'])}/s"
            )
    return loops
