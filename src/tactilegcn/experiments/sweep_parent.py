"""What a sweep's parent run shows in MLflow: its overrides, a name made of them, the best result.

MLflow's runs table and chart view list a sweep as its parent run with the configurations folded
under it; a parent without params or metrics draws no chart until every child is unfolded. So
the parent carries the multirun's overrides as params (``model.depth = 1,2,3,4,5``: the value
list where its children hold one value each), a name derived from them when ``sweep.name`` is
unset (``depth=1..5 k=0``), and, once the sweep ends, the best configuration by final
validation accuracy: its numbers as ``best/...`` metrics, its swept values as ``best.<key>``
params and its run as tags. A sweep of one configuration (the paper's budget: one multirun per
point) is renamed after it when it ends (``depth5-k0``, not ``paper_budget`` 22 times; the sweep's
own name stays in the tag ``tactilegcn.sweep``). Parents of archives written before this lack
some of it; the restore derives it the same way (:func:`fill_parent`) and says so on the run.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterable, Mapping
from typing import Any

from mlflow.entities import Metric, Param, RunTag
from mlflow.utils.validation import (
    MAX_ENTITY_KEY_LENGTH,
    MAX_PARAM_VAL_LENGTH,
    MAX_PARAMS_TAGS_PER_BATCH,
)

from tactilegcn.experiments.identity import NOT_IN_KEY
from tactilegcn.tracking.runs import PARENT_TAG

_OVERRIDE = re.compile(r"^([+~]{0,2})([\w./@-]+)=(.*)$")
_BAD_KEY_CHAR = re.compile(r"[^/\w.\- :]")  # what MLflow refuses in a param name
MAX_NAME = 250  # MLflow's run name column
SCORE = "val/acc_final"  # what "best" means: the sweep summary's ranking (tracking.summaries)
BEST_METRICS = {  # a child's metric -> the parent's metric for the best configuration
    "val/acc_final": "best/acc_final",
    "val/acc_final_std": "best/acc_final_std",
    "val/acc_best_epoch": "best/acc_best_epoch",
    "model.depth": "best/model.depth",
    "graph.k": "best/graph.k",
}
BEST_RUN_TAG, BEST_NAME_TAG = "tactilegcn.best_run_id", "tactilegcn.best_run_name"
RUNS_METRIC = "sweep/runs"  # FINISHED configuration runs under the parent
# not in the run name: the sweep's own settings and what never changes what a run computes
_NOT_IN_NAME = ("sweep.", "graph.root", *NOT_IN_KEY)


def override_items(overrides: Iterable[str]) -> dict[str, str]:
    """``key=value`` overrides as {key: value} (``+``/``++`` dropped, ``~key`` deletions left
    out, the last of a repeated key kept), in the order given."""
    out: dict[str, str] = {}
    for text in overrides:
        match = _OVERRIDE.match(str(text).strip())
        if match and "~" not in match.group(1):
            out.pop(match.group(2), None)
            out[match.group(2)] = match.group(3)
    return out


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def sweep_params(overrides: Iterable[str]) -> dict[str, str]:
    """The parent's params: every override but ``sweep.*`` (its tags), key and value within
    MLflow's limits (a character MLflow refuses in a key becomes ``_``)."""
    return {
        _clip(_BAD_KEY_CHAR.sub("_", key), MAX_ENTITY_KEY_LENGTH): _clip(
            value, MAX_PARAM_VAL_LENGTH
        )
        for key, value in override_items(overrides).items()
        if not key.startswith("sweep.")
    }


def _compact(value: str) -> str:
    """``1,2,3,4,5`` -> ``1..5`` (three or more consecutive integers); anything else as it is."""
    items = value.split(",")
    if len(items) >= 3 and all(re.fullmatch(r"-?\d+", i.strip()) for i in items):
        ints = [int(i) for i in items]
        if ints == list(range(ints[0], ints[0] + len(ints))):
            return f"{ints[0]}..{ints[-1]}"
    return value


def sweep_run_name(overrides: Iterable[str]) -> str:
    """A name for a sweep without ``sweep.name``: its overrides by their last key part
    (``model.depth=1,2,3,4,5 graph.k=0`` -> ``depth=1..5 k=0``; the whole key where two last
    parts are alike), ``sweep`` when nothing is overridden."""
    items = {
        key: value
        for key, value in override_items(overrides).items()
        if not key.startswith(_NOT_IN_NAME)
    }
    short = {key: key.split("@")[0].rsplit(".", 1)[-1] for key in items}
    names = list(short.values())
    parts = [
        f"{short[key] if names.count(short[key]) == 1 else key}={_compact(value)}"
        for key, value in items.items()
    ]
    return _clip(" ".join(parts), MAX_NAME) if parts else "sweep"


def best_configuration(runs: Iterable[Any]) -> Any | None:
    """The FINISHED run with the highest final validation accuracy, or None when no run has one.

    Ties go to the lower depth, then the lower k (the order of the sweep summary's points, whose
    first best is ``best_final``), then the earlier run.
    """
    scored = [r for r in runs if r.info.status == "FINISHED" and SCORE in r.data.metrics]
    if not scored:
        return None

    def rank(run: Any) -> tuple:
        m = run.data.metrics
        where = (m.get("model.depth", math.inf), m.get("graph.k", math.inf))
        return (-m[SCORE], *where, run.info.start_time or 0, run.info.run_id)

    return min(scored, key=rank)


def log_sweep_result(
    client: Any, parent_run_id: str, overrides: Iterable[str], rename: bool = True
) -> Any | None:
    """Log on the parent how many configurations finished and the best of them (metrics, the
    values of the swept keys as ``best.<key>`` params, tags with its run), and with ``rename``
    name it by :func:`parent_run_name`; the best run."""
    parent = client.get_run(parent_run_id)
    runs = _children(client, parent)
    if rename:
        name = parent_run_name(parent.info.run_name, runs)
        if name != parent.info.run_name:
            client.update_run(parent_run_id, name=name)
    finished = [r for r in runs if r.info.status == "FINISHED"]
    now = int(time.time() * 1000)
    metrics = [Metric(RUNS_METRIC, float(len(finished)), now, 0)]
    best = best_configuration(finished)
    tags: list[RunTag] = []
    if best is not None:
        got: Mapping[str, float] = best.data.metrics
        metrics += [Metric(to, got[key], now, 0) for key, to in BEST_METRICS.items() if key in got]
        tags = [RunTag(BEST_RUN_TAG, best.info.run_id), RunTag(BEST_NAME_TAG, best.info.run_name)]
        swept = [key for key in sweep_params(overrides) if key in best.data.params]
        _log_params(
            client,
            parent_run_id,
            {_clip(f"best.{key}", MAX_ENTITY_KEY_LENGTH): best.data.params[key] for key in swept},
        )
    client.log_batch(parent_run_id, metrics=metrics, tags=tags)
    return best


def parent_run_name(name: str, children: Iterable[Any]) -> str:
    """What a sweep's parent is called: its one configuration's name (``depth5-k0``) when every
    configuration run under it is that one run, else ``name`` (the sweep's: ``depth``)."""
    kind = "tactilegcn.kind"
    configurations = [
        c for c in children if c.data.tags.get(kind, "configuration") == "configuration"
    ]
    if len(configurations) == 1 and configurations[0].info.run_name:
        return str(configurations[0].info.run_name)
    return name


def _children(client: Any, parent: Any) -> list[Any]:
    return client.search_runs(
        [parent.info.experiment_id],
        filter_string=f"tags.`{PARENT_TAG}` = '{parent.info.run_id}'",
        max_results=50_000,
    )


def name_parent(client: Any, parent_run_id: str) -> str:
    """Rename the parent by :func:`parent_run_name` (from its current name); the name."""
    parent = client.get_run(parent_run_id)
    name = parent_run_name(parent.info.run_name, _children(client, parent))
    if name != parent.info.run_name:
        client.update_run(parent_run_id, name=name)
    return name


FILLED_TAG = "tactilegcn.restore.derived"  # what the restore derived for an archived parent


def fill_parent(client: Any, parent_run_id: str) -> list[str]:
    """Give a restored sweep parent what parents got later, derived as a new sweep derives it:
    its name (:func:`parent_run_name`), its overrides as params (from the tag
    ``tactilegcn.overrides``) and its best configuration (:func:`log_sweep_result`); tagged
    :data:`FILLED_TAG` with what was derived. What it has already is kept. The parts derived."""
    parent = client.get_run(parent_run_id)
    overrides = parent.data.tags.get("tactilegcn.overrides", "").split()
    done = []
    name = parent.info.run_name
    if name_parent(client, parent_run_id) != name:
        done.append(f"name (archived as {name!r})")
    if not parent.data.params and sweep_params(overrides):
        log_sweep_params(client, parent_run_id, overrides)
        done.append("params (its overrides)")
    if "best/acc_final" not in parent.data.metrics and log_sweep_result(
        client, parent_run_id, overrides, rename=False
    ):
        swept = " and best.* params" if sweep_params(overrides) else ""
        done.append(f"best/* metrics{swept} (from its configuration runs)")
    if done:
        client.set_tag(
            parent_run_id,
            FILLED_TAG,
            "archived before sweep parents carried them; derived by restore-runs: "
            + "; ".join(done),
        )
    return done


def log_sweep_params(client: Any, run_id: str, overrides: Iterable[str]) -> None:
    """Log :func:`sweep_params` on the parent run."""
    _log_params(client, run_id, sweep_params(overrides))


def _log_params(client: Any, run_id: str, params: Mapping[str, str]) -> None:
    items = [Param(k, v) for k, v in params.items()]
    for i in range(0, len(items), MAX_PARAMS_TAGS_PER_BATCH):  # MLflow's batch limit
        client.log_batch(run_id, params=items[i : i + MAX_PARAMS_TAGS_PER_BATCH])
