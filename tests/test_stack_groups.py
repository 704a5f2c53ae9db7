"""Configurations trained as one stack (``hydra/launcher=stacked``): each gets the numbers of a
run of its own (float64: to 1e-10; float32 through train.py: to rounding), and its own run."""

from __future__ import annotations

import copy
from dataclasses import replace

import mlflow
import pytest
import torch
from test_multirun import run_train, sweep_runs
from test_stacked import ring_graph, split, toy_problem

from tactilegcn.config.compose import compose_config
from tactilegcn.config.views import model_config, train_config
from tactilegcn.data.graphs import TactileGraphs, load_graphs
from tactilegcn.experiments.stack_groups import plan_groups
from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.batches import batch_schedule, block_schedule
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.cv import (
    MemberBlock,
    cross_validate,
    cross_validate_group,
    fit_blocks,
    fit_members,
)
from tactilegcn.training.loop import train_stacked


@pytest.fixture
def float64():
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(before)


def small_train_cfg(repo_root, graph_root, *overrides):
    conf = compose_config(
        repo_root / "conf",
        ["train=ci", "train.epochs=2", "model.depth=2", f"graph.root={graph_root}", *overrides],
    )
    return model_config(conf["model"]), train_config(conf["train"])


def test_block_schedule_gives_each_block_its_own_batches():
    idx = [torch.arange(30) + 100 * i for i in range(5)]
    gens = [torch.Generator().manual_seed(s) for s in (7, 8)]
    joined = block_schedule(idx, 8, gens, [2, 3])
    first = batch_schedule(idx[:2], 8, torch.Generator().manual_seed(7))
    second = batch_schedule(idx[2:], 8, torch.Generator().manual_seed(8))
    assert torch.equal(joined.index, torch.cat([first.index, second.index], dim=1))
    assert torch.equal(joined.mask, torch.cat([first.mask, second.mask], dim=1))
    assert torch.equal(joined.counts, torch.cat([first.counts, second.counts], dim=1))
    # 30 vs 50 samples: 4 vs 7 steps per epoch, which one stack cannot take
    uneven = [torch.arange(30), torch.arange(50)]
    with pytest.raises(ValueError, match="training sets of equal sizes"):
        block_schedule(uneven, 8, gens, [1, 1])
    with pytest.raises(ValueError, match="sum to the number of members"):
        block_schedule(idx, 8, gens, [2, 2])


def test_train_stacked_rejects_generators_without_blocks():
    x, y = toy_problem(60)
    train_idx, val_idx = split(60, [40, 40])
    model = StackedDenseGCN(2, widths=(8,))
    gens = [torch.Generator().manual_seed(0), torch.Generator().manual_seed(1)]
    common = dict(epochs=1, batch_size=8, lr=0.01, weight_decay=0.0, generator=gens)
    adj = normalized_adjacency(ring_graph(), 24)
    with pytest.raises(ValueError, match="2 generators need blocks"):
        train_stacked(model, x, y, train_idx, val_idx, adj, **common)
    with pytest.raises(ValueError, match="2 generators need blocks"):
        train_stacked(model, x, y, train_idx, val_idx, adj, **common, blocks=[1, 2])


def test_configurations_in_one_stack_train_as_they_would_alone(float64, repo_root, graph_root):
    model_cfg, train_cfg = small_train_cfg(repo_root, graph_root)
    graphs = [load_graphs(k, "train", graph_root) for k in (0, 3)]
    device = torch.device("cpu")
    together = cross_validate_group(graphs, model_cfg, train_cfg, device)
    for g, stacked in zip(graphs, together, strict=True):
        alone = cross_validate(g, model_cfg, train_cfg, device)
        assert [f.val_idx.tolist() for f in stacked.folds] == [
            f.val_idx.tolist() for f in alone.folds
        ]
        for field in ("train_loss", "val_acc", "val_pos_rate"):
            a, b = getattr(alone.history, field), getattr(stacked.history, field)
            assert a.shape == b.shape == (2, 5)
            torch.testing.assert_close(b, a, rtol=1e-10, atol=1e-12, msg=field)
        assert stacked.summary(1)["val/acc_final"] == pytest.approx(
            alone.summary(1)["val/acc_final"], abs=1e-12
        )
    # the two graphs differ, and so do their models' numbers: each block used its own Â
    assert not torch.equal(together[0].history.train_loss, together[1].history.train_loss)
    assert together[0].seconds == pytest.approx(together[1].seconds)  # equal shares of the time


def test_fit_blocks_returns_each_blocks_trained_weights(float64, repo_root, graph_root):
    model_cfg, train_cfg = small_train_cfg(repo_root, graph_root, "train.seed=3")
    graphs = [load_graphs(k, "train", graph_root) for k in (3, 0)]
    n = graphs[0].labels.numel()
    train_idx, val_idx = [torch.arange(0, n, 2), torch.arange(1, n, 3)], [torch.arange(1, n, 2)] * 2
    blocks = [
        MemberBlock(g, train_idx, val_idx, seed) for g, seed in zip(graphs, (3, 5), strict=True)
    ]
    fitted = fit_blocks(blocks, model_cfg, train_cfg, torch.device("cpu"))
    for block, got in zip(blocks, fitted, strict=True):
        alone = fit_members(
            block.graphs,
            train_idx,
            val_idx,
            model_cfg,
            replace(train_cfg, seed=block.seed),
            torch.device("cpu"),
        )
        assert got.model.num_members == 2
        for (name, p), q in zip(
            alone.model.state_dict().items(), got.model.state_dict().values(), strict=True
        ):
            torch.testing.assert_close(q, p, rtol=1e-10, atol=1e-12, msg=name)
        torch.testing.assert_close(got.adj, alone.adj)
        for mine, theirs in zip(got.scale, alone.scale, strict=True):
            assert torch.equal(mine, theirs)


def test_blocks_of_other_grasps_are_refused(repo_root, graph_root):
    model_cfg, train_cfg = small_train_cfg(repo_root, graph_root)
    g0 = load_graphs(0, "train", graph_root)
    payload = copy.copy(g0._payload)
    payload["x"] = g0.readings + 1.0
    other = TactileGraphs(payload)
    idx = [torch.arange(100)]
    blocks = [MemberBlock(g, idx, idx, 0) for g in (g0, other)]
    with pytest.raises(ValueError, match="block 1 holds other grasps than block 0"):
        fit_blocks(blocks, model_cfg, train_cfg, torch.device("cpu"))


def fit_toy_blocks(checkpoint=None, stop_after=None):
    x, y = toy_problem(240)
    train_idx, val_idx = split(240, [150, 150, 150, 150])
    model = StackedDenseGCN(4, widths=(8, 16), num_nodes=24)
    model.reset_parameters(torch.Generator().manual_seed(0))

    class Stop(Exception):
        pass

    def on_epoch(state):
        if stop_after is not None and state.epoch == stop_after:
            raise Stop

    try:
        history = train_stacked(
            model,
            x,
            y,
            train_idx,
            val_idx,
            normalized_adjacency(ring_graph(), 24),
            epochs=5,
            batch_size=16,
            lr=0.01,
            weight_decay=5e-4,
            generator=[torch.Generator().manual_seed(s) for s in (1, 2)],
            blocks=[1, 3],
            on_epoch=on_epoch,
            checkpoint=checkpoint,
        )
    except Stop:
        return None
    return model, history


def test_blocks_resume_from_a_checkpoint_bit_for_bit(tmp_path):
    model, history = fit_toy_blocks()
    path = tmp_path / "stack.pt"
    assert fit_toy_blocks(Checkpoint(path, every=2, key="s"), stop_after=3) is None
    saved = torch.load(path, weights_only=True)
    assert saved["epoch"] == 2 and len(saved["generator"]) == 2  # one shuffling state per block
    resumed_model, resumed = fit_toy_blocks(Checkpoint(path, every=2, key="s"))
    for p, q in zip(model.state_dict().values(), resumed_model.state_dict().values(), strict=True):
        assert torch.equal(p, q)
    assert torch.equal(history.val_acc, resumed.val_acc)
    assert torch.equal(history.train_loss, resumed.train_loss)


def conf_for(depth, k, lr=0.003, rounds=2, folds=5):
    return {
        "data": {"raw_dir": "data/raw"},
        "graph": {"k": k, "root": "data/graphs"},
        "model": {"depth": depth},
        "train": {"lr": lr, "rounds": rounds, "folds": folds, "cv": "random"},
        "tracking": {"uri": "sqlite:///mlflow.db"},
    }


def test_plan_groups_stacks_configurations_that_differ_only_in_k():
    confs = [conf_for(d, k) for d in (1, 2) for k in (0, 1, 3)]  # the sweep's order
    assert plan_groups(confs, 1000) == [[0, 1, 2], [3, 4, 5]]
    # 10 fold-models each: at most 2 configurations per stack of 25
    assert plan_groups(confs, 25) == [[0, 1], [2], [3, 4], [5]]
    assert plan_groups(confs, 5) == [[i] for i in range(6)]  # too large for any stack: alone
    mixed = [conf_for(1, 0), conf_for(1, 3, lr=0.01), conf_for(1, 5)]
    assert plan_groups(mixed, 1000) == [[0, 2], [1]]
    with pytest.raises(ValueError, match="max_members must be >= 1"):
        plan_groups(confs, 0)


def configuration_runs(tmp_path, name):
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path / name}/mlflow.db")
    exp = client.get_experiment_by_name("tactilegcn")
    runs = [
        r
        for r in client.search_runs([exp.experiment_id])
        if r.data.tags.get("tactilegcn.kind") == "configuration"
    ]
    out = {}
    for r in runs:
        point = (int(r.data.metrics["model.depth"]), int(r.data.metrics["graph.k"]))
        history = {
            m: [x.value for x in sorted(client.get_metric_history(r.info.run_id, m), key=step)]
            for m in ("val/acc", "train/loss")
        }
        out[point] = (r, history)
    return out


def step(metric):
    return metric.step


def sweep(repo_root, graph_root, tmp_path, name, *args):
    (tmp_path / name).mkdir(exist_ok=True)
    return run_train(
        repo_root,
        tmp_path / name,
        graph_root,
        "-m",
        "model.depth=1,2",
        "graph.k=0,3",
        "train.checkpoint_every=1",
        f"train.checkpoint_dir={tmp_path / name / 'checkpoints'}",
        *args,
    )


@pytest.mark.slow
def test_a_sweep_gives_the_same_numbers_with_the_stacked_launcher(repo_root, graph_root, tmp_path):
    sweep(repo_root, graph_root, tmp_path, "basic")
    out = sweep(repo_root, graph_root, tmp_path, "stacked", "hydra/launcher=stacked")
    assert "2 configurations in one stack of 10 fold-models" in out
    basic, stacked = (configuration_runs(tmp_path, n) for n in ("basic", "stacked"))
    assert sorted(basic) == sorted(stacked) == [(1, 0), (1, 3), (2, 0), (2, 3)]
    parent, children = sweep_runs(tmp_path / "stacked")  # one parent, the 4 runs nested under it
    assert parent.info.status == "FINISHED" and len(children) == 4
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent.info.run_id}
    for point, (run, history) in stacked.items():
        alone, alone_history = basic[point]
        assert run.info.status == "FINISHED"
        assert run.data.tags["tactilegcn.config_key"] == alone.data.tags["tactilegcn.config_key"]
        depth = point[0]
        assert run.data.tags["tactilegcn.stacked_with"].startswith(
            f"depth{depth} k=0,3: 2 configurations, 10 members"
        )
        assert "tactilegcn.stacked_with" not in alone.data.tags
        # float32, rounding only: 1e-3 is under 4 of the ~3,700 validation predictions
        for metric in ("val/acc_final", "val/acc_best_epoch"):
            assert run.data.metrics[metric] == pytest.approx(alone.data.metrics[metric], abs=1e-3)
        assert history["val/acc"] == pytest.approx(alone_history["val/acc"], abs=1e-3)
        assert history["train/loss"] == pytest.approx(alone_history["train/loss"], rel=1e-4)
    for depth in (1, 2):  # the stack's time, shared by members: two equal halves
        t0, t3 = (stacked[(depth, k)][0].data.metrics["time/train_s"] for k in (0, 3))
        assert t0 == pytest.approx(t3) and t0 > 0
    assert not any((tmp_path / "stacked" / "checkpoints").glob("*.pt"))  # removed once logged

    # the same sweep again with reuse: every configuration is copied, none trained
    again = sweep(
        repo_root, graph_root, tmp_path, "stacked", "hydra/launcher=stacked", "sweep.reuse=true"
    )
    assert "in one stack" not in again
    assert again.count("reused FINISHED run") == 4
