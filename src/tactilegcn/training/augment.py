"""The authors' noise augmentation (``train.augment=noise``): every batch trained clean and noisy.

Each training step's batch is used twice, first as it is and then with uniform integer noise in
``[-a, a]`` added to every raw electrode reading independently, ``a`` one amplitude per finger
(``train.noise_counts``; the authors' 287 / 197 / 236 counts for index / middle / thumb). The
noise is added to the *raw* readings, so the sample-wise part of the scaling is computed after it
(a per-grasp standardisation sees the noisy grasp; a per-session one uses the session's
statistics of its clean grasps, which is what a calibrated sensor would provide), then the
member's z-score fitted on its clean training part.

The noise has its own generator per block of members (:class:`NoiseAugment`), so turning the
augmentation on leaves the shuffles as they were and a block draws the noise it would alone.

Each ``train.augment`` is registered in :data:`tactilegcn.config.choices.AUGMENTS` as a builder
with :meth:`NoiseAugment.build`'s arguments: ``none`` builds nothing, ``noise`` the noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tactilegcn.config.choices import AUGMENTS
from tactilegcn.training.scaling import Scaler, scaling_method


def draw_noise(
    shape: Sequence[int], amplitude: Sequence[int], generator: torch.Generator
) -> Tensor:
    """Integer noise uniform in ``[-amplitude[c], amplitude[c]]`` for channel ``c`` (last axis).

    Returns a float32 tensor of ``shape`` (its last entry equal to ``len(amplitude)``) on the
    generator's device; channels are drawn in order, one ``torch.randint`` each.
    """
    *lead, channels = (int(n) for n in shape)
    if channels != len(amplitude):
        raise ValueError(f"{len(amplitude)} noise amplitudes for {channels} channels")
    device = generator.device
    parts = [
        torch.randint(-int(a), int(a) + 1, lead, generator=generator, device=device)
        for a in amplitude
    ]
    return torch.stack(parts, dim=-1).float()


@dataclass
class NoiseAugment:
    """What :func:`~tactilegcn.training.loop.train_stacked` needs to build the noisy copies.

    Attributes:
        readings: [N, nodes, C] raw readings of all samples (the rows training indices refer to).
        method: the scaling (``train.scaling``) whose sample-wise part follows the noise.
        amplitude: C noise amplitudes, in counts.
        generators: one per block of members (``blocks``), drawing that block's noise.
        blocks: member counts of the consecutive blocks.
        stats: each sample's session mean and SD [N, nodes, C] for session scalings, else None.
    """

    readings: Tensor
    method: str
    amplitude: tuple[int, ...]
    generators: list[torch.Generator]
    blocks: list[int]
    stats: tuple[Tensor, Tensor] | None = None

    @classmethod
    def build(
        cls,
        readings: Tensor,
        method: str,
        amplitude: Sequence[int],
        sessions: Sequence[str] | np.ndarray | None,
        seeds: Sequence[int],
        blocks: Sequence[int],
    ) -> NoiseAugment:
        """One generator per block seeded by ``seeds``; session statistics from clean readings."""
        if len(seeds) != len(blocks):
            raise ValueError(f"{len(seeds)} noise seeds for {len(blocks)} blocks")
        return cls(
            readings=torch.as_tensor(readings),
            method=method,
            amplitude=tuple(int(a) for a in amplitude),
            generators=[torch.Generator().manual_seed(int(s)) for s in seeds],
            blocks=[int(b) for b in blocks],
            stats=scaling_method(method).session_stats_of(readings, sessions),
        )

    def to(self, device: torch.device, dtype: torch.dtype) -> NoiseAugment:
        """The same augmentation with its tensors on ``device`` (generators stay where they are)."""
        stats = None
        if self.stats is not None:
            stats = tuple(t.to(device=device, dtype=dtype) for t in self.stats)
        return NoiseAugment(
            self.readings.to(device=device, dtype=dtype),
            self.method,
            self.amplitude,
            self.generators,
            self.blocks,
            stats,
        )

    def features(self, index: Tensor, scale: tuple[Tensor, Tensor] | None) -> Tensor:
        """Noisy, scaled inputs [steps, S, L, nodes, C] of the samples ``index`` [steps, S, L].

        Each block's members draw their noise from the block's generator, in block order.
        """
        if sum(self.blocks) != index.size(1):
            raise ValueError(f"blocks {self.blocks} do not cover the {index.size(1)} members")
        raw = self.readings[index]
        nodes, channels = raw.shape[-2:]
        noise = [
            draw_noise((index.size(0), n, index.size(2), nodes, channels), self.amplitude, gen)
            for gen, n in zip(self.generators, self.blocks, strict=True)
        ]
        raw = raw + torch.cat(noise, dim=1).to(device=raw.device, dtype=raw.dtype)
        stats = None
        if self.stats is not None:
            stats = tuple(t[index] for t in self.stats)
        x = scaling_method(self.method).sample(raw, stats)
        if scale is not None:  # member i: (x - shift[i]) * factor[i]; scale tensors [S, 1, 1, C]
            x = Scaler(*scale).transform(x)
        return x

    def generator_states(self) -> list[Tensor]:
        return [gen.get_state() for gen in self.generators]

    def set_generator_states(self, states: Sequence[Tensor]) -> None:
        if len(states) != len(self.generators):
            raise ValueError(f"{len(states)} noise generator states for {len(self.generators)}")
        for gen, state in zip(self.generators, states, strict=True):
            gen.set_state(state)


@AUGMENTS.register("none")
def no_augment(*_: Any) -> None:
    """``train.augment=none``: every batch trained once, as it is (nothing to build)."""
    return None


AUGMENTS.register("noise")(NoiseAugment.build)


def build_augment(name: str, *args: Any) -> NoiseAugment | None:
    """The augmentation ``name`` (``train.augment``) built from :meth:`NoiseAugment.build`'s
    arguments ``args``, or None for ``none``."""
    return AUGMENTS.get(name)(*args)
