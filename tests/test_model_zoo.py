"""Models by configuration: any family trains, saves and serves through the one trainer.

A toy family written only as a module and a config file (no trainer edit) trains through
``train.py``; every family of ``conf/model/`` runs in one multirun; the paper's GCN under the
generic vmap path equals its hand-written stacked twin; a family's saved stack predicts what it
computed; a family's misspelt option is one error naming it.
"""

from __future__ import annotations

import copy
import textwrap
from dataclasses import replace

import mlflow
import pytest
import torch

from tactilegcn.config.views import ConfigError, model_config, run_config
from tactilegcn.models.dense import DenseGCN
from tactilegcn.models.ensemble import MemberEnsemble
from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.members import build_members, check_model
from tests.test_multirun import run_train, sweep_runs

FAMILIES = ("gcn", "gin", "sage", "cheb", "resgcn", "tactile_cnn")

# A new family as a user writes it: one module (here in a folder on PYTHONPATH) ...
TOY_MODULE = '''
import torch


class ElectrodeMLP(torch.nn.Module):
    """Ignores the graph: each electrode's 3 readings through one linear layer, summed."""

    def __init__(self, depth, width_schedule, hidden_channels, head_activation=None,
                 in_channels=3, num_nodes=24, num_classes=2):
        super().__init__()
        self.lin = torch.nn.Linear(in_channels, hidden_channels)
        self.out = torch.nn.Linear(hidden_channels, num_classes)

    @staticmethod
    def graph_operator(edge_index, num_nodes):
        return torch.eye(num_nodes)

    def forward(self, x, op):
        h = torch.relu(self.lin(op @ x)).sum(dim=1)
        return torch.log_softmax(self.out(h), dim=-1)
'''
# ... and one config file in a config folder of the user's own (hydra.searchpath)
TOY_CONFIG = """
defaults:
  - gcn
  - _self_
_target_: toy_family.ElectrodeMLP
"""


def write_toy(tmp_path):
    (tmp_path / "toy_family.py").write_text(textwrap.dedent(TOY_MODULE))
    (tmp_path / "conf" / "model").mkdir(parents=True)
    (tmp_path / "conf" / "model" / "toy.yaml").write_text(TOY_CONFIG)


@pytest.mark.slow
def test_a_toy_family_added_by_a_module_and_a_config_file_trains(
    repo_root, graph_root, tmp_path, monkeypatch
):
    write_toy(tmp_path)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    out = run_train(
        repo_root, tmp_path, graph_root, "model=toy", f"hydra.searchpath=[file://{tmp_path}/conf]"
    )
    assert "electrodemlp-depth5-k0" in out
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    assert run.info.status == "FINISHED" and run.info.run_name == "electrodemlp-depth5-k0"
    assert run.data.params["model._target_"] == "toy_family.ElectrodeMLP"
    assert 0.5 < run.data.metrics["val/acc_final"] <= 1.0  # it learns something


@pytest.mark.slow
def test_every_family_runs_in_one_multirun(repo_root, graph_root, tmp_path):
    run_train(repo_root, tmp_path, graph_root, "-m", "model=" + ",".join(FAMILIES))
    parent, children = sweep_runs(tmp_path)
    assert parent.info.status == "FINISHED" and len(children) == len(FAMILIES)
    assert all(r.info.status == "FINISHED" for r in children)
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent.info.run_id}
    targets = {r.data.params["model._target_"].rsplit(".", 1)[-1] for r in children}
    assert targets == {"DenseGCN", "GIN", "GraphSAGE", "ChebNet", "ResGCN", "TactileCNN"}


def test_the_gcn_under_vmap_equals_its_hand_written_stacked_twin():
    torch.manual_seed(0)
    members = [DenseGCN(5, [8, 8, 16, 16, 32], 128) for _ in range(3)]
    for m in members:  # non-zero biases, so a dropped bias shows
        for layer in m.layers:
            torch.nn.init.uniform_(layer.bias, -0.5, 0.5)
    ensemble = MemberEnsemble(members)
    stacked = StackedDenseGCN(3, widths=(8, 8, 16, 16, 32))
    with torch.no_grad():
        for i, m in enumerate(members):
            for layer, w, b in zip(
                m.layers, stacked.conv_weights, stacked.conv_biases, strict=True
            ):
                w[i] = layer.lin.weight.t()
                b[i] = layer.bias
            stacked.lin1_weight[i], stacked.lin1_bias[i] = m.lin1.weight.t(), m.lin1.bias
            stacked.lin2_weight[i], stacked.lin2_bias[i] = m.lin2.weight.t(), m.lin2.bias
    from tactilegcn.data.sensor import manual_edges

    op = normalized_adjacency(torch.from_numpy(manual_edges().T), 24)
    x = torch.randn(3, 7, 24, 3)
    assert torch.allclose(ensemble(x, op), stacked(x, op), atol=1e-5)
    # one grasp through PyG's GCNConv (the reference TactileGCN) and through member 1 alone
    pyg = stacked.member(1)(x[1, 0], torch.from_numpy(manual_edges().T))
    assert torch.allclose(ensemble.member(1)(x[1, :1], op), pyg, atol=1e-5)


def test_members_are_seeded_and_leave_the_callers_generator_alone(project_params):
    cfg = model_config(project_params["models"]["gin"])
    before = torch.get_rng_state()
    a = build_members(cfg, 2, seed=7, init="kaiming", in_channels=3, num_nodes=24)
    b = build_members(cfg, 2, seed=7, init="kaiming", in_channels=3, num_nodes=24)
    assert torch.equal(torch.get_rng_state(), before)
    for ma, mb in zip(a, b, strict=True):
        for pa, pb in zip(ma.parameters(), mb.parameters(), strict=True):
            assert torch.equal(pa, pb)
    # two members of one seed differ (drawn one after the other)
    assert not torch.equal(a[0].lin1.weight, a[1].lin1.weight)


def test_a_familys_bad_option_or_target_is_named(project_params):
    node = copy.deepcopy(project_params["models"]["cheb"])
    check_model(model_config(node))  # the committed config builds
    with pytest.raises(ConfigError, match=r"takes no argument\(s\) \['k_hops'\]"):
        check_model(model_config({**node, "k_hops": 2}))
    with pytest.raises(ConfigError, match="refused its arguments: ValueError: ChebConv needs K"):
        check_model(model_config({**node, "K": 0}))
    with pytest.raises(ConfigError, match="model._target_=tactilegcn.models.nope.Net: cannot"):
        check_model(model_config({**node, "_target_": "tactilegcn.models.nope.Net"}))
    gcn = copy.deepcopy(project_params["model"])
    with pytest.raises(ConfigError, match=r"DenseGCN takes no argument\(s\) \['K'\]"):
        check_model(model_config({**gcn, "K": 3}))  # the paper's GCN takes exactly its four keys


def test_a_family_saved_and_served_predicts_what_it_computed(project_params, graph_root):
    from tactilegcn.data.graphs import load_graphs
    from tactilegcn.tracking.serving import Predictor, bundle_payload
    from tactilegcn.training.cv import fit_members

    run = run_config(project_params)
    cfg = model_config(project_params["models"]["sage"])
    train = replace(run.train, epochs=1, scaling="zscore", augment="none")
    graphs = load_graphs(0, "train", graph_root)
    idx = [torch.arange(0, 600), torch.arange(300, 900)]
    fitted = fit_members(graphs, idx, idx, cfg, train, torch.device("cpu"))
    readings = graphs.readings[:50]
    expected = fitted.log_proba(readings).exp().mean(0)[:, 1].numpy()
    payload = bundle_payload(fitted, cfg)
    assert "family" in payload and "arch" not in payload
    got = Predictor(payload).p_slip(readings.numpy())
    assert got == pytest.approx(expected, abs=1e-6)


def test_a_familys_configurations_stack_as_they_train_alone(project_params, graph_root):
    """Two graphs of one family in one stack (the `stacked` launcher's path, what
    `cross_validate_group` calls): each block's members compute what they compute in a run of
    their own, up to rounding. The outputs are compared where they are continuous (training loss,
    validation probabilities); a validation prediction may differ only where the two runs'
    outputs lie within their rounding difference of the decision boundary (after 2 epochs many
    grasps sit there, and how the CPU's kernels round differs between hosts)."""
    from tactilegcn.data.graphs import load_graphs
    from tactilegcn.training.cv import MemberBlock, fit_blocks, fit_members

    run = run_config(project_params)
    cfg = model_config(project_params["models"]["gin"])
    train = replace(run.train, epochs=2, batch_size=256, scaling="zscore", augment="none")
    graphs = [load_graphs(k, "train", graph_root) for k in (0, 3)]
    train_idx = [torch.arange(0, 1200), torch.arange(600, 1800)]
    val_idx = [torch.arange(1800, 2600)] * 2
    cpu = torch.device("cpu")
    blocks = [MemberBlock(g, train_idx, val_idx, train.seed) for g in graphs]
    together = fit_blocks(blocks, cfg, train, cpu)
    for g, stacked in zip(graphs, together, strict=True):
        alone = fit_members(g, train_idx, val_idx, cfg, train, cpu)
        assert torch.allclose(stacked.history.train_loss, alone.history.train_loss, atol=1e-4)
        readings = g.readings[val_idx[0]]
        a, b = stacked.log_proba(readings).exp()[..., 1], alone.log_proba(readings).exp()[..., 1]
        # p(slip) of every member and grasp: two epochs amplify rounding to 0.0014 at most on an
        # AMD EPYC host; another seed (initialisation, shuffle) moves it by 0.31 on average
        assert torch.allclose(a, b, atol=1e-2)
        rounding = (a - b).abs().max()
        flipped = (a > 0.5) != (b > 0.5)
        assert ((b[flipped] - 0.5).abs() <= rounding).all()
        labels = g.labels[val_idx[0]]
        acc_a = ((a > 0.5).long() == labels).float().mean(-1)
        acc_b = ((b > 0.5).long() == labels).float().mean(-1)
        assert torch.allclose(acc_a, stacked.history.val_acc[-1], atol=1e-6)
        assert ((acc_a - acc_b).abs() <= flipped.float().mean(-1) + 1e-6).all()
