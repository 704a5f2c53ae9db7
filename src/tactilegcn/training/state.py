"""What a stacked training run carries from epoch to epoch, as one object that saves and
restores itself (:class:`TrainState`), and the per-epoch history it returns."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from tactilegcn.models.stack import MemberStack
from tactilegcn.training.augment import NoiseAugment


@dataclass(frozen=True)
class StackedHistory:
    """Per-epoch metrics of :func:`~tactilegcn.training.loop.train_stacked`, on the CPU.

    Attributes:
        train_loss: [epochs, S] mean training NLL of each member over the samples of the epoch
            (each taken with the weights it had when its batch was used).
        val_acc: [epochs, S] accuracy of each member on its validation indices after the epoch.
        val_pos_rate: [epochs, S] share of each member's validation grasps it predicted as
            class 1 (slip) after the epoch; 0 or 1 means it predicts one class for everything.
    """

    train_loss: Tensor
    val_acc: Tensor
    val_pos_rate: Tensor


@dataclass
class TrainState:
    """What a stacked run carries from epoch to epoch; it saves and restores itself.

    ``epoch`` counts the epochs done; the history tensors are [epochs, S] on the model's device,
    filled up to ``epoch``. :meth:`snapshot` is what a :class:`Checkpoint` writes and
    :meth:`restore` reads it back, so a resumed run continues bit for bit.
    """

    model: MemberStack
    optimizer: torch.optim.Optimizer
    generators: list[torch.Generator]
    augment: NoiseAugment | None
    train_loss: Tensor
    val_acc: Tensor
    val_pos_rate: Tensor
    epoch: int = 0
    global_step: int = 0
    prior_seconds: float = 0.0

    @classmethod
    def fresh(
        cls,
        model: MemberStack,
        optimizer: torch.optim.Optimizer,
        generators: list[torch.Generator],
        augment: NoiseAugment | None,
        epochs: int,
    ) -> TrainState:
        param = next(model.parameters())
        s = model.num_members

        def zeros() -> Tensor:
            return torch.zeros(epochs, s, device=param.device, dtype=param.dtype)

        return cls(model, optimizer, generators, augment, zeros(), zeros(), zeros())

    @property
    def epochs(self) -> int:
        return int(self.train_loss.shape[0])

    def history(self) -> StackedHistory:
        return StackedHistory(
            train_loss=self.train_loss.cpu(),
            val_acc=self.val_acc.cpu(),
            val_pos_rate=self.val_pos_rate.cpu(),
        )

    def snapshot(self, seconds: float) -> dict:
        """Everything needed to continue after ``epoch`` (``seconds``: training time so far)."""
        gens = self.generators
        done = self.epoch
        noise = (
            {} if self.augment is None else {"noise_generators": self.augment.generator_states()}
        )
        return {
            "members": self.model.num_members,
            "epochs": self.epochs,
            "epoch": done,
            "global_step": self.global_step,
            "seconds": seconds,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": gens[0].get_state() if len(gens) == 1 else [g.get_state() for g in gens],
            **noise,
            "torch_rng": torch.get_rng_state(),
            "train_loss": self.train_loss[:done].cpu(),
            "val_acc": self.val_acc[:done].cpu(),
            "val_pos_rate": self.val_pos_rate[:done].cpu(),
        }

    def restore(self, saved: dict) -> None:
        """Continue from a :meth:`snapshot`."""
        self.model.load_state_dict(saved["model"])
        self.optimizer.load_state_dict(saved["optimizer"])
        gen_states = saved["generator"]  # one state, or one per block
        if len(self.generators) == 1:
            gen_states = [gen_states]
        for gen, gen_state in zip(self.generators, gen_states, strict=True):
            gen.set_state(gen_state)
        if self.augment is not None:
            self.augment.set_generator_states(saved["noise_generators"])
        if "torch_rng" in saved:  # a family's augmentation draws from the global generator
            torch.set_rng_state(saved["torch_rng"])
        self.epoch, self.global_step = int(saved["epoch"]), int(saved["global_step"])
        self.prior_seconds = float(saved["seconds"])
        for key in ("train_loss", "val_acc", "val_pos_rate"):
            into = getattr(self, key)
            into[: self.epoch] = saved[key].to(device=into.device, dtype=into.dtype)


#: Called after every epoch with the run's state (``state.epoch`` epochs done).
EpochCallback = Callable[[TrainState], None]
