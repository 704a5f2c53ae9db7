"""Results of configurations trained together by the stacked launcher, until their jobs log them.

:func:`tactilegcn.experiments.stack_groups.train_group` trains a sweep's configurations as one
stack and deposits each result here under its config key; the jobs then run
:func:`tactilegcn.experiments.configuration.train`, which logs the deposited result instead of
training. :func:`stacked_results` clears them when the group's jobs are done.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from tactilegcn.training.cv import CVResult

#: config key -> (the configuration's result, the tags its run gets)
STACKED_RESULTS: dict[str, tuple[CVResult, dict[str, str]]] = {}


@contextlib.contextmanager
def stacked_results() -> Iterator[None]:
    """Results deposited by ``train_group`` live until the block ends (the group's jobs)."""
    try:
        yield
    finally:
        STACKED_RESULTS.clear()
