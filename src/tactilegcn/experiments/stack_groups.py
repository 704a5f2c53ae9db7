"""Several configurations of one sweep trained as one stack (``hydra/launcher=stacked``).

A configuration already trains its ``rounds x folds`` fold-models as one stacked network. The
configurations of a connectivity sweep (``graph.k=0,1,3,...`` at one depth) share everything but
their graph, so their fold-models can share one stack too, each block with its own normalised
adjacency (:func:`tactilegcn.training.cv.fit_blocks`): at the authors' batch size 1 a step then
carries ``configurations x rounds x folds`` samples instead of ``rounds x folds``, which is
what a GPU (bound by kernel launches at small steps) wants. Each configuration is still its
own MLflow run with its own metrics, equal to those of a run of its own up to floating point
rounding; only ``time/train_s`` is a share (by members) of the stack's time.

The launcher (``hydra_plugins.tactilegcn_launcher``) plans the stacks with :func:`plan_groups`,
trains each with :func:`train_group` and then runs the stack's jobs as Hydra's basic launcher
would, handing each job what the stack trained
(:class:`~tactilegcn.experiments.stacked_results.StackedResults`); they find their results
trained and only log them.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Mapping, Sequence
from typing import Any

import mlflow

from tactilegcn.data.graphs import load_graphs
from tactilegcn.experiments.configuration import prepare
from tactilegcn.experiments.identity import (
    RESUMED_TAG,
    STACK_TAG,
    config_key,
    finished_run,
    run_checkpoint,
    run_params,
)
from tactilegcn.experiments.stacked_results import StackedResults
from tactilegcn.files import progress_enabled
from tactilegcn.tracking.store import setup_experiment
from tactilegcn.training.cv import cross_validate_group
from tactilegcn.training.members import run_prefix
from tactilegcn.training.runtime import resolve_device

log = logging.getLogger(__name__)

#: The only field in which configurations of one stack may differ.
VARYING = "graph.k"


def group_key(conf: Mapping[str, Any]) -> str:
    """What configurations must share to train in one stack: every parameter but ``graph.k``."""
    params = run_params(conf)
    params.pop(VARYING, None)
    return json.dumps(params, sort_keys=True)


def members_of(conf: Mapping[str, Any]) -> int:
    """Fold-models of a configuration: rounds x folds (x training files for session CV)."""
    train = conf["train"]
    if train["cv"] == "session":  # one fold per recording session (training file)
        folds = sum(1 for f in conf["data"]["files"] if f["split"] == "train")
    else:
        folds = int(train["folds"])
    return int(train["rounds"]) * folds


def plan_groups(confs: Sequence[Mapping[str, Any]], max_members: int) -> list[list[int]]:
    """Job indices grouped into stacks, in the sweep's order of first appearance.

    Jobs with equal :func:`group_key` share a stack of at most ``max_members`` fold-models (a
    configuration larger than that still gets a stack of its own). A group of one trains as
    usual.
    """
    if int(max_members) < 1:
        raise ValueError(f"hydra.launcher.max_members must be >= 1, got {max_members}")
    by_key: dict[str, list[int]] = {}
    for i, conf in enumerate(confs):
        by_key.setdefault(group_key(conf), []).append(i)
    groups = []
    for jobs in by_key.values():
        per_stack = max(1, int(max_members) // members_of(confs[jobs[0]]))
        groups.extend(jobs[j : j + per_stack] for j in range(0, len(jobs), per_stack))
    return groups


def train_group(confs: Sequence[Mapping[str, Any]]) -> StackedResults | None:
    """Train the configurations ``confs`` (resolved, one :func:`group_key`) as one stack.

    Returns their results under their config keys, with the stack's checkpoint (to be removed
    once the jobs have logged their runs), for the launcher to hand to the jobs (run next), whose
    :func:`tactilegcn.experiments.configuration.train` finds and logs them; None when fewer than
    two configurations are left to stack. With ``sweep.reuse`` a configuration that already has a
    FINISHED run is left out (its job copies that run)."""
    runs = [prepare(c) for c in confs]
    graphs = [load_graphs(r.graph.k, "train", r.graph.root) for r in runs]
    keys = [config_key(r.conf, g.meta["sources"]) for r, g in zip(runs, graphs, strict=True)]
    chosen = list(range(len(runs)))
    if runs[0].conf["sweep"]["reuse"]:
        experiment_id = setup_experiment(runs[0].tracking)
        client = mlflow.MlflowClient()
        chosen = [i for i in chosen if finished_run(client, experiment_id, keys[i]) is None]
    chosen = [i for i in chosen if keys[i] not in keys[:i]]  # a configuration listed twice
    if len(chosen) < 2:
        return None  # nothing to stack: the jobs train (or reuse) one by one
    run = runs[chosen[0]]
    ks = ",".join(str(runs[i].graph.k) for i in chosen)
    members = sum(members_of(runs[i].conf) for i in chosen)
    group_id = hashlib.sha256(" ".join(keys[i] for i in chosen).encode()).hexdigest()
    checkpoint = run_checkpoint(run.train, f"stack-{group_id}")
    name = f"{run_prefix(run.model)}depth{run.model.depth} k={ks}"
    log.info("%s: %d configurations in one stack of %d fold-models", name, len(chosen), members)
    results = cross_validate_group(
        [graphs[i] for i in chosen],
        run.model,
        run.train,
        resolve_device(run.train.device),
        progress=progress_enabled(),
        checkpoint=checkpoint,
        desc=f"stack {name}",
    )
    seconds = sum(r.seconds for r in results)
    tags = {STACK_TAG: f"{name}: {len(chosen)} configurations, {members} members, {seconds:.1f} s"}
    if checkpoint is not None and checkpoint.resumed_epoch:
        tags[RESUMED_TAG] = str(checkpoint.resumed_epoch)
    log.info("%s: trained in %.1f s; logging its runs", name, seconds)
    by_key = {keys[i]: result for i, result in zip(chosen, results, strict=True)}
    return StackedResults(by_key, tags, checkpoint)
