"""The pipeline's stages that run a library function: the one list that the ``tactilegcn``
subcommands, the DVC entry modules of ``pipeline/`` and the tests derive from.

One naming rule: a stage's name is its ``dvc.yaml`` name; its function is ``<name>_stage`` in
:attr:`Stage.module` (it takes the composed params); ``dvc.yaml`` runs it as
``python -m pipeline.<name>`` (``pipeline/<name>.py``); ``tactilegcn <name>`` runs it too (the
older names, e.g. ``generalize``, are aliases). Adding a stage is one entry here, its function,
``pipeline/<name>.py`` and its ``dvc.yaml`` stage (``tests/test_pipeline_modules.py`` checks the
four agree). The stages that run ``train.py`` (the sweeps, the frozen searches) have no function
and are not listed. Nothing here imports a stage's module until it runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Stage:
    """A pipeline stage that runs :attr:`function` of :attr:`module` on the params."""

    name: str
    module: str
    help: str
    aliases: tuple[str, ...] = ()

    @property
    def function(self) -> str:
        return f"{self.name}_stage"

    @property
    def entry(self) -> str:
        """The DVC entry module (``python -m pipeline.<name>``)."""
        return f"pipeline.{self.name}"

    def load(self) -> Callable[[Mapping[str, Any]], Any]:
        """The stage function (imports its module)."""
        return getattr(importlib.import_module(self.module), self.function)


STAGES: tuple[Stage, ...] = (
    Stage(
        "download",
        "tactilegcn.data.download",
        "fetch and verify the dataset CSVs into data.raw_dir",
    ),
    Stage(
        "graphs",
        "tactilegcn.data.graphs",
        "build the graph caches for every k in graph.cache_ks",
    ),
    Stage(
        "generalization",
        "tactilegcn.evaluation.generalization",
        "train on all training grasps, score the three test sets",
        aliases=("generalize",),
    ),
    Stage(
        "baselines",
        "tactilegcn.evaluation.baselines",
        "scikit-learn baselines, GCN graph ablations and the GCN: grouped/random CV and test",
    ),
    Stage(
        "paper_protocol",
        "tactilegcn.evaluation.paper_protocol",
        "summarise the paper_protocol sweeps; test-epoch diagnostic of the generalization models",
        aliases=("paper-protocol",),
    ),
    Stage(
        "paper_budget",
        "tactilegcn.evaluation.paper_budget",
        "train the paper_budget points not yet done (train=paper), then summarise them all",
        aliases=("paper-budget",),
    ),
    Stage(
        "report",
        "tactilegcn.report.build",
        "render reports/ from the runs in MLflow",
    ),
)


def find_stage(name: str) -> Stage | None:
    """The stage called ``name`` or one of its aliases; None for any other name."""
    for stage in STAGES:
        if name == stage.name or name in stage.aliases:
            return stage
    return None


def get_stage(name: str) -> Stage:
    """:func:`find_stage`, or a KeyError naming the stages there are."""
    stage = find_stage(name)
    if stage is None:
        raise KeyError(f"no stage {name!r}; the stages: {', '.join(s.name for s in STAGES)}")
    return stage
