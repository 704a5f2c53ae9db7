"""Cross-validated training of one configuration, logged as one MLflow run.

``train(cfg)`` is the testable entry point behind ``train.py``: it trains all
``rounds x folds`` fold-models of the configuration at once (one stacked network, one Adam),
summarises them under the paper's protocol and a selection-free one, and logs everything.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactilegcn.data.graphs import TactileGraphs, load_graphs
from tactilegcn.models.gcn import normalized_adjacency, widths_for_depth
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.collapse import collapsed, majority_rate
from tactilegcn.training.folds import Fold, cv_folds
from tactilegcn.training.loop import StackedHistory, train_stacked
from tactilegcn.training.scaling import fit_stacked_scalers, grasp_features

log = logging.getLogger(__name__)


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else the CPU; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def model_widths(model: Mapping[str, Any]) -> tuple[int, ...]:
    return widths_for_depth(int(model["depth"]), tuple(model["width_schedule"]))


@dataclass
class CVResult:
    """Per-epoch history of every fold-model plus the folds they were trained on."""

    folds: list[Fold]
    history: StackedHistory
    seconds: float
    majority: np.ndarray  # [members] majority-class rate of each fold's validation labels

    @property
    def collapsed(self) -> np.ndarray:
        """[members] bool: fold-models that collapsed (:mod:`tactilegcn.training.collapse`)."""
        return collapsed(
            self.history.val_acc[-1].numpy(), self.history.val_pos_rate[-1].numpy(), self.majority
        )

    def summary(self, rounds: int) -> dict[str, float]:
        """The configuration's summary metrics.

        ``val/acc_best_epoch``: per fold the maximum validation accuracy over epochs (the
        paper's protocol, which selects on validation data), averaged. ``val/acc_final``: the
        last epoch's validation accuracy, averaged (selection-free). ``_std``: standard
        deviation over rounds of the per-round mean (0 with one round). ``val/collapsed``: how
        many of the ``val/members`` fold-models collapsed.
        """
        acc = self.history.val_acc.double().numpy()  # [epochs, members]
        out = {}
        for name, per_member in (("best_epoch", acc.max(0)), ("final", acc[-1])):
            per_round = per_member.reshape(rounds, -1).mean(1)
            out[f"val/acc_{name}"] = float(per_member.mean())
            out[f"val/acc_{name}_std"] = float(per_round.std(ddof=1)) if rounds > 1 else 0.0
        out["val/collapsed"] = float(self.collapsed.sum())
        out["val/members"] = float(acc.shape[1])
        out["train/loss_final"] = float(self.history.train_loss[-1].mean())
        out["time/train_s"] = self.seconds
        return out

    def fold_table(self) -> list[dict[str, Any]]:
        acc, loss = self.history.val_acc.numpy(), self.history.train_loss.numpy()
        pos, dead = self.history.val_pos_rate.numpy(), self.collapsed
        return [
            {
                "round": f.round,
                "fold": f.fold,
                "n_train": len(f.train_idx),
                "n_val": len(f.val_idx),
                "best_epoch": int(acc[:, m].argmax()) + 1,
                "val_acc_best": float(acc[:, m].max()),
                "val_acc_final": float(acc[-1, m]),
                "val_majority_rate": float(self.majority[m]),
                "val_slip_predicted_final": float(pos[-1, m]),
                "collapsed": bool(dead[m]),
                "train_loss_final": float(loss[-1, m]),
            }
            for m, f in enumerate(self.folds)
        ]


@dataclass
class FittedMembers:
    """A trained stack of members with what is needed to apply it to new data."""

    model: StackedDenseGCN
    history: StackedHistory
    adj: torch.Tensor
    scale: tuple[torch.Tensor, torch.Tensor]
    seconds: float
    scaling: str = "zscore"

    @torch.no_grad()
    def log_proba(self, readings: torch.Tensor) -> torch.Tensor:
        """Log-probabilities [S, N, 2] of every member for raw ``readings`` [N, 24, 3]."""
        param = next(self.model.parameters())
        shift, factor = (t.to(param.device) for t in self.scale)
        feats = grasp_features(readings, self.scaling).to(param.device)
        x = (feats.unsqueeze(0) - shift) * factor  # each member's scaling
        self.model.eval()
        return self.model(x, self.adj.to(param.device)).cpu()

    def predict(self, readings: torch.Tensor) -> torch.Tensor:
        """Class predictions [S, N] of every member for raw ``readings`` [N, 24, 3]."""
        return self.log_proba(readings).argmax(-1)


@dataclass
class MemberBlock:
    """Members of one configuration inside a stack: its graphs, its folds' indices, its seed."""

    graphs: TactileGraphs
    train_idx: list[torch.Tensor]
    val_idx: list[torch.Tensor]
    seed: int


def fit_members(
    graphs: TactileGraphs,
    train_idx: list[torch.Tensor],
    val_idx: list[torch.Tensor],
    model_cfg: Mapping[str, Any],
    train_cfg: Mapping[str, Any],
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
) -> FittedMembers:
    """Train one stacked member per (train_idx, val_idx) pair on ``graphs``, together.

    With ``checkpoint``, training saves its state every ``checkpoint.every`` epochs and resumes
    from the file if it exists; the returned ``seconds`` then include the restored epochs' time.
    """
    block = MemberBlock(graphs, train_idx, val_idx, int(train_cfg["seed"]))
    return fit_blocks([block], model_cfg, train_cfg, device, progress, checkpoint)[0]


def fit_blocks(
    blocks: list[MemberBlock],
    model_cfg: Mapping[str, Any],
    train_cfg: Mapping[str, Any],
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    desc: str = "epochs",
) -> list[FittedMembers]:
    """Train the members of several blocks (configurations) as one stack; one result per block.

    Each block is initialised, scaled and shuffled exactly as :func:`fit_members` would do for it
    alone (its own seed, generators and normalised adjacency), so its members compute what they
    would in a run of their own, up to floating point rounding; only the time is shared (each
    block's ``seconds`` is its share of the stack's time, by members). The blocks must hold the
    same grasps (graphs of one split, differing in their edges) and equally many members with
    training sets of equal sizes.
    """
    from tqdm import tqdm

    ref = blocks[0].graphs
    for j, block in enumerate(blocks[1:], 1):
        if not (
            torch.equal(block.graphs.readings, ref.readings)
            and torch.equal(block.graphs.labels, ref.labels)
        ):
            raise ValueError(f"block {j} holds other grasps than block 0: cannot share one stack")
    nodes = ref.readings.shape[1]
    scaling = str(train_cfg["scaling"])
    features = grasp_features(ref.readings, scaling)
    models, adjs, scales, generators = [], [], [], []
    for block in blocks:
        model = StackedDenseGCN(
            len(block.train_idx),
            in_channels=ref.readings.shape[-1],
            widths=model_widths(model_cfg),
            num_nodes=nodes,
            hidden_channels=int(model_cfg["hidden_channels"]),
            head_activation=model_cfg.get("head_activation"),
        )
        model.reset_parameters(
            torch.Generator().manual_seed(block.seed), init=str(train_cfg.get("init", "glorot"))
        )
        models.append(model)
        adjs.append(normalized_adjacency(block.graphs.edge_index, nodes))
        # scaling statistics come from each member's training part only
        scales.append(fit_stacked_scalers(features, block.train_idx, scaling))
        generators.append(torch.Generator().manual_seed(block.seed + 1))
    sizes = [m.num_members for m in models]
    if len(blocks) == 1:
        stack, adj, scale = models[0], adjs[0], scales[0]
    else:
        stack = concat_members(models)
        adj = torch.cat([a.expand(n, nodes, nodes) for a, n in zip(adjs, sizes, strict=True)])
        scale = tuple(torch.cat(parts) for parts in zip(*scales, strict=True))
    stack.to(device)
    epochs = int(train_cfg["epochs"])
    bar = tqdm(total=epochs, desc=desc, unit="ep", disable=not progress, leave=False)

    def on_epoch(epoch: int, loss: torch.Tensor, acc: torch.Tensor) -> None:
        if progress:
            bar.set_postfix(loss=f"{float(loss.mean()):.4f}", val_acc=f"{float(acc.mean()):.4f}")
        bar.update(1)

    # Denormal floats (softmax terms of confident predictions) made CPU epochs ~10x slower.
    # The flag is per thread: this covers the calling thread, and torch's pool threads only if
    # they start after it (train.py sets it first thing for that reason).
    torch.set_flush_denormal(True)
    start = time.perf_counter()
    with bar:
        history = train_stacked(
            stack,
            features,
            ref.labels,
            [t for block in blocks for t in block.train_idx],
            [t for block in blocks for t in block.val_idx],
            adj,
            epochs=epochs,
            batch_size=int(train_cfg["batch_size"]),
            lr=float(train_cfg["lr"]),
            weight_decay=float(train_cfg["weight_decay"]),
            generator=generators[0] if len(blocks) == 1 else generators,
            scale=scale,
            on_epoch=on_epoch,
            lr_schedule=str(train_cfg.get("lr_schedule", "constant")),
            warmup_epochs=float(train_cfg.get("warmup_epochs", 0) or 0),
            grad_clip=None if train_cfg.get("grad_clip") is None else float(train_cfg["grad_clip"]),
            checkpoint=checkpoint,
            blocks=None if len(blocks) == 1 else sizes,
        )
    seconds = time.perf_counter() - start + (checkpoint.prior_seconds if checkpoint else 0.0)
    if len(blocks) == 1:
        return [FittedMembers(stack, history, adj, scale, seconds, scaling)]
    out, first = [], 0
    for model, block_adj, block_scale, n in zip(models, adjs, scales, sizes, strict=True):
        part = slice(first, first + n)
        with torch.no_grad():  # the block's trained weights, back in a model of its own
            for mine, stacked in zip(model.parameters(), stack.parameters(), strict=True):
                mine.copy_(stacked[part])
        block_history = StackedHistory(
            history.train_loss[:, part], history.val_acc[:, part], history.val_pos_rate[:, part]
        )
        share = seconds * n / sum(sizes)
        out.append(FittedMembers(model, block_history, block_adj, block_scale, share, scaling))
        first += n
    return out


def concat_members(models: list[StackedDenseGCN]) -> StackedDenseGCN:
    """One stack holding the members of ``models`` (one architecture) in order, weights copied."""
    ref = models[0]
    out = StackedDenseGCN(
        sum(m.num_members for m in models),
        in_channels=ref.in_channels,
        widths=ref.widths,
        num_nodes=ref.num_nodes,
        hidden_channels=ref.hidden_channels,
        num_classes=ref.num_classes,
        head_activation=ref.head_activation,
    )
    with torch.no_grad():
        for name, param in out.named_parameters():
            param.copy_(torch.cat([dict(m.named_parameters())[name] for m in models]))
    return out


def cross_validate(
    graphs: TactileGraphs,
    model_cfg: Mapping[str, Any],
    train_cfg: Mapping[str, Any],
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
) -> CVResult:
    """Train every fold-model of ``rounds x folds`` CV on ``graphs`` together."""
    return cross_validate_group([graphs], model_cfg, train_cfg, device, progress, checkpoint)[0]


def cross_validate_group(
    graphs: list[TactileGraphs],
    model_cfg: Mapping[str, Any],
    train_cfg: Mapping[str, Any],
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    desc: str = "epochs",
) -> list[CVResult]:
    """:func:`cross_validate` of one configuration per entry of ``graphs`` (e.g. several k),
    all their fold-models trained as one stack (:func:`fit_blocks`); one result per entry."""
    blocks, fold_lists, majorities = [], [], []
    for g in graphs:
        labels = g.labels.numpy()
        folds = cv_folds(
            labels,
            int(train_cfg["rounds"]),
            int(train_cfg["folds"]),
            int(train_cfg["seed"]),
            method=str(train_cfg.get("cv", "random")),
            groups=g.objects,
        )
        blocks.append(
            MemberBlock(
                g,
                [torch.from_numpy(f.train_idx) for f in folds],
                [torch.from_numpy(f.val_idx) for f in folds],
                int(train_cfg["seed"]),
            )
        )
        fold_lists.append(folds)
        majorities.append(np.array([majority_rate(labels[f.val_idx]) for f in folds]))
    fitted = fit_blocks(blocks, model_cfg, train_cfg, device, progress, checkpoint, desc)
    return [
        CVResult(folds, fit.history, fit.seconds, majority)
        for folds, fit, majority in zip(fold_lists, fitted, majorities, strict=True)
    ]


CONFIG_KEY_TAG = "tactilegcn.config_key"  # sha256 of resolved config, code and data
REUSED_TAG = "tactilegcn.reused_from"  # a copy of this FINISHED run (sweep.reuse)
RESUMED_TAG = "tactilegcn.resumed_from_epoch"  # continued from a checkpoint after this epoch
# Parameters that never change what a CPU run computes: left out of the config key.
NOT_IN_KEY = (
    "train.device",
    "train.threads",
    "train.checkpoint_every",
    "train.checkpoint_dir",
    "tracking.uri",
    "tracking.artifact_root",
    "tracking.http_retries",
    "tracking.http_backoff_factor",
    "tracking.http_timeout_s",
)


def run_tags(conf: Mapping[str, Any], graphs: TactileGraphs, kind: str) -> dict[str, str]:
    """Tags of a training run: what it is, the profile, the code and the data it used."""
    from tactilegcn.tracking.store import PARENT_RUN_ENV, PARENT_TAG, git_commit, process_tags

    tags = {
        **process_tags(),
        "tactilegcn.kind": kind,
        "tactilegcn.profile": str(conf["train"]["profile"]),
        "tactilegcn.cv": str(conf["train"].get("cv", "random")),
        "git.commit": git_commit(),
        "model.widths": "-".join(map(str, model_widths(conf["model"]))),
        **{f"data.sha256.{k}": v for k, v in graphs.meta["sources"].items()},
    }
    if os.environ.get(PARENT_RUN_ENV):
        tags[PARENT_TAG] = os.environ[PARENT_RUN_ENV]
    tags[CONFIG_KEY_TAG] = config_key(conf, graphs.meta["sources"])
    return tags


def config_key(conf: Mapping[str, Any], data_sha256: Mapping[str, str]) -> str:
    """What makes two configuration runs the same: resolved config, code and data (sha256).

    The code is the bytes of this package and of train.py (not the git commit, which a dirty
    tree leaves ambiguous); device, thread count, checkpointing and the store are left out
    (:data:`NOT_IN_KEY`), as they do not change what a CPU run computes (the sweeps' joblib
    workers and a run by hand give the same numbers; a resumed run equals an uninterrupted one).
    """
    import hashlib
    import json

    params = run_params(conf)
    for key in NOT_IN_KEY:
        params.pop(key, None)
    code = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted([*root.rglob("*.py"), root.parents[1] / "train.py"]):
        if path.is_file():
            code.update(path.name.encode() + b"\0" + path.read_bytes())
    payload = {
        "params": params,
        "code": code.hexdigest(),
        "data": dict(sorted(data_sha256.items())),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


STACK_TAG = "tactilegcn.stacked_with"  # trained in one stack with other configurations
#: Results of configurations trained together by the stacked launcher
#: (:mod:`tactilegcn.tracking.stack_groups`), by config key, with the tags their runs get; :func:`train`
#: logs one of these instead of training when its configuration's key is here.
STACKED_RESULTS: dict[str, tuple[CVResult, dict[str, str]]] = {}


def finished_run(client: Any, experiment_id: str, key: str) -> Any | None:
    """The latest FINISHED run with config key ``key`` in the experiment, or None."""
    found = client.search_runs(
        [experiment_id],
        filter_string=f"tags.`{CONFIG_KEY_TAG}` = '{key}' and attributes.status = 'FINISHED'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    return found[0] if found else None


def reuse_finished_run(
    client: Any, experiment_id: str, name: str, tags: Mapping[str, str]
) -> dict[str, float] | None:
    """A FINISHED run with the same config key, copied under this sweep; its summary, or None.

    The copy is a new run (nested under the current parent, tagged ``tactilegcn.reused_from``)
    with the original's params, metric histories and artifacts, so the sweep's summary lists it
    like a trained one and nothing is trained again.
    """
    from tactilegcn.tracking.archive import copy_run
    from tactilegcn.tracking.summaries import SUMMARY

    source = finished_run(client, experiment_id, tags[CONFIG_KEY_TAG])
    if source is None:
        return None
    origin = source.data.tags.get(REUSED_TAG, source.info.run_id)
    new_id = copy_run(client, source, experiment_id, {**tags, REUSED_TAG: origin})
    log.info("%s: reused FINISHED run %s (same config, code and data) as %s", name, origin, new_id)
    metrics = client.get_run(new_id).data.metrics
    return {k: metrics[k] for k in SUMMARY if k in metrics}


def run_checkpoint(train_cfg: Mapping[str, Any], key: str) -> Checkpoint | None:
    """The configuration's checkpoint (``<train.checkpoint_dir>/<config key>.pt``), or None.

    ``train.checkpoint_every: 0`` turns checkpoints off. The file is named by the config key, so
    a rerun of the same configuration, code and data (and only that) resumes from it.
    """
    every = int(train_cfg.get("checkpoint_every") or 0)
    if every <= 0:
        return None
    directory = Path(str(train_cfg.get("checkpoint_dir") or "checkpoints"))
    return Checkpoint(directory / f"{key}.pt", every, key)


def run_params(conf: Mapping[str, Any]) -> dict[str, str]:
    """The resolved config, flattened, as MLflow params."""
    from tactilegcn.tracking.store import flatten

    # data.files is identity (tagged as checksums); pipeline/sweep describe the caller, not the run
    params = flatten({k: v for k, v in conf.items() if k not in ("data", "pipeline", "sweep")})
    params["data.raw_dir"] = str(conf["data"]["raw_dir"])
    return params


def prepare(cfg: Any) -> dict[str, Any]:
    """Resolved config as plain data, with the process set up as it asks (threads)."""
    from omegaconf import OmegaConf

    conf = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    if int(conf["train"].get("threads") or 0) > 0:
        torch.set_num_threads(int(conf["train"]["threads"]))
    return conf


def train(cfg: Any) -> dict[str, float]:
    """Cross-validate one configuration and log it as an MLflow run; its summary metrics."""
    from tactilegcn.config.checks import check_config
    from tactilegcn.tracking.store import server_errors_named, tracking_uri

    conf = prepare(cfg)
    check_config(conf)  # a bad value stops here: no run is created
    with server_errors_named(tracking_uri(conf["tracking"])):  # a server gone: one named error
        return _train(conf)


def _train(conf: dict[str, Any]) -> dict[str, float]:
    import mlflow

    from tactilegcn.tracking.store import reap_dead_runs, setup_experiment

    tcfg, mcfg, gcfg = conf["train"], conf["model"], conf["graph"]
    device = resolve_device(str(tcfg["device"]))
    graphs = load_graphs(int(gcfg["k"]), "train", gcfg["root"])
    name = f"depth{mcfg['depth']}-k{gcfg['k']}"
    experiment_id = setup_experiment(conf["tracking"])
    client = mlflow.MlflowClient()
    reap_dead_runs(client, experiment_id)
    tags = run_tags(conf, graphs, "configuration")
    if (conf.get("sweep") or {}).get("reuse"):
        reused = reuse_finished_run(client, experiment_id, name, tags)
        if reused is not None:
            return reused
    stacked = STACKED_RESULTS.get(tags[CONFIG_KEY_TAG])
    checkpoint = None if stacked else run_checkpoint(tcfg, tags[CONFIG_KEY_TAG])
    if stacked is not None:
        log.info("%s: trained in one stack (%s); logging it", name, stacked[1][STACK_TAG])
    else:
        log.info(
            "%s: %d x %d-fold CV, %d epochs, widths %s, on %s",
            name,
            tcfg["rounds"],
            tcfg["folds"],
            tcfg["epochs"],
            "-".join(map(str, model_widths(mcfg))),
            device,
        )
    with mlflow.start_run(experiment_id=experiment_id, run_name=name, tags=tags) as run:
        try:
            mlflow.log_params(run_params(conf))
            if stacked is not None:  # trained already, in one stack with other configurations
                result, stack_tags = stacked
                mlflow.set_tags(stack_tags)
            else:
                result = cross_validate(
                    graphs, mcfg, tcfg, device, not os.environ.get("CI"), checkpoint
                )
            if checkpoint is not None and checkpoint.resumed_epoch:
                mlflow.set_tag(RESUMED_TAG, str(checkpoint.resumed_epoch))
            summary = result.summary(int(tcfg["rounds"]))
            _log_results(run.info.run_id, conf, result, summary)
        except KeyboardInterrupt:  # SIGINT, or SIGTERM (train.py turns it into this)
            mlflow.end_run("KILLED")  # not FAILED, which MLflow would set
            log.warning("%s: interrupted, run %s ended KILLED", name, run.info.run_id)
            raise
    if checkpoint is not None:
        checkpoint.remove()  # the run is FINISHED and logged: a rerun is a new run
    log.info(
        "%s: val/acc_best_epoch %.4f, val/acc_final %.4f (%.1f s)",
        name,
        summary["val/acc_best_epoch"],
        summary["val/acc_final"],
        result.seconds,
    )
    return summary


def _log_results(run_id: str, conf: dict, result: CVResult, summary: dict[str, float]) -> None:
    import mlflow
    import yaml

    from tactilegcn.tracking.store import log_metric_series

    client = mlflow.MlflowClient()
    acc, loss = result.history.val_acc.numpy(), result.history.train_loss.numpy()

    def series():
        yield "model.depth", conf["model"]["depth"], 0
        yield "graph.k", conf["graph"]["k"], 0
        for key, value in summary.items():
            yield key, value, 0
        for epoch in range(acc.shape[0]):
            yield "val/acc", acc[epoch].mean(), epoch + 1
            yield "train/loss", loss[epoch].mean(), epoch + 1

    log_metric_series(client, run_id, series())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "config.yaml").write_text(yaml.safe_dump(conf, sort_keys=False))
        import pandas as pd

        pd.DataFrame(result.fold_table()).to_csv(tmp / "folds.csv", index=False)
        if conf["tracking"].get("log_fold_curves", True):
            # per-fold curves as a table, not as metrics: the UI's metric charts then start with
            # the fold means (train/, val/) instead of 2 charts per fold-model
            fold_curves(result, acc, loss).to_csv(tmp / "fold_curves.csv", index=False)
        learning_curve_figure(acc, loss, tmp / "learning_curve.png")
        client.log_artifacts(run_id, str(tmp))


def fold_curves(result: CVResult, acc: np.ndarray, loss: np.ndarray) -> Any:
    """One row per fold-model and epoch: member, round, fold, epoch, val_acc, train_loss."""
    import pandas as pd

    epochs = np.arange(1, acc.shape[0] + 1)
    return pd.concat(
        [
            pd.DataFrame(
                {
                    "member": m,
                    "round": f.round,
                    "fold": f.fold,
                    "epoch": epochs,
                    "val_acc": acc[:, m],
                    "train_loss": loss[:, m],
                }
            )
            for m, f in enumerate(result.folds)
        ],
        ignore_index=True,
    )


def learning_curve_figure(acc: np.ndarray, loss: np.ndarray, path: Path) -> None:
    """Fold-mean validation accuracy (± std) and training loss per epoch; acc, loss [E, M]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = np.arange(1, acc.shape[0] + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    mean, std = acc.mean(1), acc.std(1)
    ax.plot(epochs, mean, label="validation accuracy (mean over folds)")
    ax.fill_between(epochs, mean - std, mean + std, alpha=0.25, label="± std over folds")
    ax.set_xlabel("epoch")
    ax.set_ylabel("accuracy")
    ax2 = ax.twinx()
    ax2.plot(epochs, loss.mean(1), color="tab:red", label="training loss")
    ax2.set_ylabel("training NLL")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title("Learning curve")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
