"""What the stacked launcher trained for a group of jobs, handed to the jobs that log it.

:func:`tactilegcn.experiments.stack_groups.train_group` trains a sweep's configurations as one
stack and returns a :class:`StackedResults`; the launcher
(``hydra_plugins.tactilegcn_launcher``) passes it to each of the group's jobs (train.py's task
function, ``stacked=``), whose :func:`tactilegcn.experiments.configuration.train` logs the result
found under its config key instead of training. Nothing outlives the group: the next group gets
its own instance.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.cv import CVResult


@dataclass(frozen=True)
class StackedResults:
    """The results of configurations trained together as one stack.

    Attributes:
        results: config key -> that configuration's result.
        tags: what each of their runs gets (``tactilegcn.stacked_with``, and
            ``tactilegcn.resumed_from_epoch`` when the stack resumed from its checkpoint).
        checkpoint: the stack's checkpoint (None without), to be removed once the jobs have
            logged their runs.
    """

    results: Mapping[str, CVResult]
    tags: Mapping[str, str]
    checkpoint: Checkpoint | None = None

    def get(self, key: str) -> tuple[CVResult, dict[str, str]] | None:
        """The result trained for config key ``key`` and its run's tags, or None."""
        if key not in self.results:
            return None
        return self.results[key], dict(self.tags)
