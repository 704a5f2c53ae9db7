"""Checkpoints of a stacked training run: saved every few epochs, resumed bit for bit."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import torch

from tactilegcn.files import atomic_path

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = 1


@dataclass
class Checkpoint:
    """Where and how often :func:`train_stacked` saves its state, and what it resumed from.

    Every ``every`` epochs (and never after the last) the model, the optimiser (Adam's moments
    and step counts), the shuffling generator's state, the history so far and the step count are
    written to ``path`` atomically (a temporary file renamed over it). When ``path`` exists at the
    start, training continues after its epoch: the same batches, the same updates, so the final
    model and history equal an uninterrupted run's bit for bit (same device, dtype and threads).

    ``key`` identifies the training problem (e.g. the configuration's config key); a file saved
    for another key, or one that cannot be read, is set aside (renamed ``*.bad``) with a warning
    and training starts from epoch 0.

    Attributes set by :func:`train_stacked`: ``resumed_epoch`` (epochs restored, 0 if none) and
    ``prior_seconds`` (training time the restored epochs took, as saved).
    """

    path: Path
    every: int
    key: str = ""
    resumed_epoch: int = field(default=0, init=False)
    prior_seconds: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if int(self.every) < 1:
            raise ValueError(f"checkpoint every must be >= 1 epoch, got {self.every}")

    def load(self, members: int, epochs: int) -> dict | None:
        """The saved state if it belongs to this problem and can be read, else None."""
        if not self.path.is_file():
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=True)
            ok = (
                isinstance(state, dict)
                and state.get("format") == CHECKPOINT_FORMAT
                and state.get("key") == self.key
                and state.get("members") == members
                and state.get("epochs") == epochs
                and 0 < int(state["epoch"]) < epochs
            )
        except Exception as exc:  # truncated, overwritten, not a torch file
            ok, state = False, None
            log.warning("checkpoint %s unreadable (%s): starting from epoch 0", self.path, exc)
        if not ok:
            if state is not None:
                log.warning("checkpoint %s is for another run: starting from epoch 0", self.path)
            self.path.replace(self.path.with_name(self.path.name + ".bad"))
            return None
        return state

    def save(self, state: dict) -> None:
        state = {"format": CHECKPOINT_FORMAT, "key": self.key, **state}
        with atomic_path(self.path) as tmp:
            torch.save(state, tmp)

    def remove(self) -> None:
        """Drop the file once the run it belongs to has finished (and been logged)."""
        self.path.unlink(missing_ok=True)
