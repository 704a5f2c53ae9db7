"""The zoo's graph families (GIN, GraphSAGE, ChebNet, ResGCN) against PyG's own convolutions.

Expected values come from a second implementation: each dense layer gets the weights of the
matching PyG conv (``GINConv``, ``SAGEConv``, ``ChebConv``, ``GCNConv``) and must give its
outputs on a PyG ``Batch`` of hand-built, hand-made and k-NN graphs; the operators are also
checked against hand counts on a 4-node graph.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
import torch
import torch.nn.functional as F
from hydra.utils import instantiate
from torch_geometric.data import Batch, Data
from torch_geometric.nn import ChebConv, GCNConv, GINConv, SAGEConv

from tactilegcn.config.compose import compose_config
from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.sensor import manual_edges
from tactilegcn.models.cheb import ChebLayer, ChebNet
from tactilegcn.models.dense import DenseGCN, NodeLinear
from tactilegcn.models.ensemble import MemberEnsemble
from tactilegcn.models.gcn import PAPER_WIDTHS, normalized_adjacency
from tactilegcn.models.gin import GIN, GINLayer
from tactilegcn.models.resgcn import ResGCN, ResGCNLayer
from tactilegcn.models.sage import GraphSAGE, SAGELayer

# 5 nodes, s -> t: node 3 has no in-edges, node 2 a self loop, 1 -> 2 is doubled, node 4 has an
# in-edge but no out-edge (ChebConv's out-degree 0)
DIRECTED = torch.tensor([[0, 0, 1, 1, 2, 2, 3, 3], [1, 2, 2, 2, 0, 2, 1, 4]])


def graphs() -> dict[str, tuple[torch.Tensor, int]]:
    return {
        "directed": (DIRECTED, 5),
        "manual_k0": (torch.from_numpy(manual_edges().T.copy()), 24),
        "knn_k5": (edge_index_for(5), 24),
        "knn_k23": (edge_index_for(23), 24),
    }


GRAPHS = graphs()


def _copy(dense: NodeLinear, lin: torch.nn.Module) -> None:
    with torch.no_grad():
        dense.weight.copy_(lin.weight)
        if dense.bias is not None:
            dense.bias.copy_(lin.bias)


def _randomise(module: torch.nn.Module) -> None:
    """Non-zero biases everywhere (PyG starts them at 0, which would hide a missing bias)."""
    with torch.no_grad():
        for name, p in module.named_parameters():
            if name.endswith("bias"):
                p.normal_()


# -- pairs: (PyG conv, dense layer with its weights, dense family, expected = f(conv, x, ei)) -----
def gin_pair(
    c_in: int, c_out: int, eps: float = 0.0, train_eps: bool = False, batch_norm: bool = False
):
    # batch norm in training mode: the statistics of the batch's nodes, PyG's and ours alike
    norm = [torch.nn.BatchNorm1d(c_out)] if batch_norm else []
    mlp = torch.nn.Sequential(
        torch.nn.Linear(c_in, c_out), *norm, torch.nn.ReLU(), torch.nn.Linear(c_out, c_out)
    )
    conv = GINConv(mlp, eps=eps, train_eps=train_eps)
    _randomise(conv)
    layer = GINLayer(c_in, c_out, eps=eps, train_eps=train_eps, batch_norm=batch_norm)
    _copy(layer.lin1, mlp[0])
    _copy(layer.lin2, mlp[-1])
    if batch_norm:
        with torch.no_grad():
            layer.norm.weight.copy_(mlp[1].weight)
            layer.norm.bias.copy_(mlp[1].bias)
    return conv, layer, GIN, lambda x, ei: conv(x, ei)


def sage_pair(c_in: int, c_out: int):
    conv = SAGEConv(c_in, c_out, aggr="mean")
    _randomise(conv)
    layer = SAGELayer(c_in, c_out)
    _copy(layer.lin_l, conv.lin_l)
    _copy(layer.lin_r, conv.lin_r)
    return conv, layer, GraphSAGE, lambda x, ei: conv(x, ei)


def cheb_pair(c_in: int, c_out: int, K: int = 3):
    conv = ChebConv(c_in, c_out, K, normalization="sym")
    _randomise(conv)
    layer = ChebLayer(c_in, c_out, K)
    for mine, theirs in zip(layer.lins, conv.lins, strict=True):
        _copy(mine, theirs)
    with torch.no_grad():
        layer.bias.copy_(conv.bias)
    return conv, layer, ChebNet, lambda x, ei: conv(x, ei)


def resgcn_pair(c_in: int, c_out: int):
    conv = GCNConv(c_in, c_out)
    _randomise(conv)
    layer = ResGCNLayer(c_in, c_out)
    _copy(layer.conv.lin, conv.lin)
    with torch.no_grad():
        layer.conv.bias.copy_(conv.bias)
    if layer.skip is None:
        return conv, layer, ResGCN, lambda x, ei: conv(x, ei) + x
    skip = layer.skip.weight.detach().clone()
    return conv, layer, ResGCN, lambda x, ei: conv(x, ei) + x @ skip.T


PAIRS: dict[str, Callable] = {
    "gin": lambda i, o: gin_pair(i, o),
    "gin_eps": lambda i, o: gin_pair(i, o, eps=0.3, train_eps=True),
    "gin_batch_norm": lambda i, o: gin_pair(i, o, eps=0.3, train_eps=True, batch_norm=True),
    "sage": sage_pair,
    "cheb_k1": lambda i, o: cheb_pair(i, o, K=1),
    "cheb_k2": lambda i, o: cheb_pair(i, o, K=2),
    "cheb_k3": cheb_pair,
    "cheb_k5": lambda i, o: cheb_pair(i, o, K=5),
    "resgcn_identity": resgcn_pair,  # called with in == out below
    "resgcn_projection": resgcn_pair,
}


@pytest.mark.parametrize("graph", sorted(GRAPHS))
@pytest.mark.parametrize("family", sorted(PAIRS))
def test_dense_layer_equals_pyg_conv_on_a_batch(family: str, graph: str) -> None:
    torch.manual_seed(0)
    edge_index, n = GRAPHS[graph]
    c_in, c_out = (5, 5) if family == "resgcn_identity" else (3, 6)
    conv, layer, net, expected = PAIRS[family](c_in, c_out)
    batch_size = 4
    x = torch.randn(batch_size, n, c_in)
    batch = Batch.from_data_list(
        [Data(x=x[b], edge_index=edge_index, num_nodes=n) for b in range(batch_size)]
    )
    want = expected(batch.x, batch.edge_index).reshape(batch_size, n, c_out)
    got = layer(x, net.graph_operator(edge_index, n))
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


# -- operators by hand ------------------------------------------------------------------------
# 4 nodes, s -> t: 0 -> 1, 0 -> 2, 1 -> 2 (twice), 2 -> 1, 3 -> 3 (a self loop only); node 0 has
# no in-edges
SMALL = torch.tensor([[0, 0, 1, 1, 2, 3], [1, 2, 2, 2, 1, 3]])


def test_gin_operator_is_the_count_of_edges_into_each_node() -> None:
    want = torch.tensor(
        [[0, 0, 0, 0], [1, 0, 1, 0], [1, 2, 0, 0], [0, 0, 0, 1]], dtype=torch.float32
    )
    torch.testing.assert_close(GIN.graph_operator(SMALL, 4), want)


def test_sage_operator_averages_in_neighbours_and_is_zero_without_any() -> None:
    op = GraphSAGE.graph_operator(SMALL, 4)
    want = torch.tensor(
        [[0, 0, 0, 0], [0.5, 0, 0.5, 0], [1 / 3, 2 / 3, 0, 0], [0, 0, 0, 1]], dtype=torch.float32
    )
    torch.testing.assert_close(op, want)
    torch.testing.assert_close(op.sum(dim=1), torch.tensor([0.0, 1.0, 1.0, 1.0]))


def test_cheb_operator_uses_the_out_degree_and_drops_self_loops() -> None:
    # self loop 3 -> 3 removed; out-degrees d = (2, 2, 1, 0); L[t, s] = -A[t, s] / sqrt(d_t d_s)
    r2 = math.sqrt(2.0)
    want = torch.tensor(
        [[0, 0, 0, 0], [-0.5, 0, -1 / r2, 0], [-1 / r2, -2 / r2, 0, 0], [0, 0, 0, 0]],
        dtype=torch.float32,
    )
    torch.testing.assert_close(ChebNet.graph_operator(SMALL, 4), want)


def test_cheb_operator_of_an_undirected_path() -> None:
    path = torch.tensor([[0, 1, 1, 2], [1, 0, 2, 1]])  # degrees 1, 2, 1
    r = -1 / math.sqrt(2.0)
    want = torch.tensor([[0, r, 0], [r, 0, r], [0, r, 0]], dtype=torch.float32)
    torch.testing.assert_close(ChebNet.graph_operator(path, 3), want)


def test_resgcn_operator_is_the_gcns() -> None:
    torch.testing.assert_close(ResGCN.graph_operator(SMALL, 4), normalized_adjacency(SMALL, 4))


def test_operators_reject_bad_edge_index() -> None:
    for family in (GIN, GraphSAGE, ChebNet):
        with pytest.raises(ValueError, match="shape"):
            family.graph_operator(torch.tensor([0, 1]), 2)
        with pytest.raises(ValueError, match="outside"):
            family.graph_operator(torch.tensor([[0], [2]]), 2)


def test_cheb_rejects_k_below_one() -> None:
    with pytest.raises(ValueError, match="K >= 1"):
        ChebNet(2, PAPER_WIDTHS, 16, K=0)


# -- whole family nets ------------------------------------------------------------------------
NETS: dict[str, Callable[[], torch.nn.Module]] = {
    "gin": lambda: GIN(5, PAPER_WIDTHS, 16),
    "gin_train_eps": lambda: GIN(5, PAPER_WIDTHS, 16, eps=0.1, train_eps=True),
    "sage": lambda: GraphSAGE(5, PAPER_WIDTHS, 16, head_activation="elu"),
    "cheb": lambda: ChebNet(5, PAPER_WIDTHS, 16, K=3),
    "cheb_k1": lambda: ChebNet(3, PAPER_WIDTHS, 16, K=1),
    "resgcn": lambda: ResGCN(5, PAPER_WIDTHS, 16, head_activation="relu"),
}


def _op(net: torch.nn.Module, k: int = 5) -> torch.Tensor:
    return type(net).graph_operator(edge_index_for(k), 24)


@pytest.mark.parametrize("name", sorted(NETS))
def test_family_net_gives_log_probabilities(name: str) -> None:
    torch.manual_seed(0)
    net = NETS[name]()
    out = net(torch.randn(7, 24, 3), _op(net))
    assert out.shape == (7, 2)
    torch.testing.assert_close(out.exp().sum(dim=1), torch.ones(7))


@pytest.mark.parametrize("name", sorted(NETS))
def test_reset_parameters_honours_the_init(name: str) -> None:
    torch.manual_seed(0)
    net = NETS[name]()
    lins = [m for m in net.layers.modules() if isinstance(m, NodeLinear)]
    assert lins
    for init in ("kaiming", "glorot"):
        net.reset_parameters(init)
        for lin in lins:
            fan_out, fan_in = lin.weight.shape
            he, glorot = math.sqrt(6 / fan_in), math.sqrt(6 / (fan_in + fan_out))
            top = lin.weight.abs().max().item()
            if init == "kaiming":
                assert glorot < top <= he  # He-uniform: wider than Glorot's bound
            else:
                assert top <= glorot
            if lin.bias is not None:
                assert not lin.bias.any()
    with pytest.raises(ValueError, match="train.init"):
        net.reset_parameters("orthogonal")


def test_gin_reset_restores_a_learnt_eps() -> None:
    net = GIN(2, PAPER_WIDTHS, 16, eps=0.25, train_eps=True)
    assert isinstance(net.layers[0].eps, torch.nn.Parameter)
    assert "layers.0.eps" in dict(GIN(2, PAPER_WIDTHS, 16).named_buffers())
    with torch.no_grad():
        net.layers[0].eps.fill_(3.0)
    net.reset_parameters("kaiming")
    assert net.layers[0].eps.item() == 0.25


@pytest.mark.parametrize("name", sorted(NETS))
def test_member_ensemble_matches_each_member_and_its_gradients(name: str) -> None:
    members = []
    for seed in range(3):
        torch.manual_seed(seed)
        members.append(NETS[name]())
    ensemble = MemberEnsemble(members)
    op = _op(members[0])
    torch.manual_seed(10)
    x = torch.randn(3, 6, 24, 3)
    y = torch.randint(0, 2, (3, 6))
    out = ensemble(x, op)
    F.nll_loss(out.reshape(-1, 2), y.reshape(-1), reduction="sum").backward()
    grads = {n.replace("__", "."): p.grad for n, p in ensemble.named_parameters()}
    for i, member in enumerate(members):
        alone = member(x[i], op)
        torch.testing.assert_close(out[i], alone, atol=1e-6, rtol=1e-5)
        F.nll_loss(alone, y[i], reduction="sum").backward()
        for pname, p in member.named_parameters():
            g = grads[pname]
            assert g is not None and torch.isfinite(g).all(), pname
            torch.testing.assert_close(g[i], p.grad, atol=1e-5, rtol=1e-4)
    assert all(g.abs().sum() > 0 for g in grads.values())


# -- over-smoothing on the complete graph ------------------------------------------------------
def _spread(h: torch.Tensor) -> float:
    """How far the nodes of each grasp are from being one vector: max |h_t - h_0|."""
    return (h - h[:, :1]).abs().max().item()


def test_complete_graph_makes_gcn_nodes_identical_but_not_sage_cheb_resgcn() -> None:
    torch.manual_seed(0)
    x = torch.randn(4, 24, 3)
    ei = edge_index_for(23)
    gcn = DenseGCN(1, PAPER_WIDTHS, 16)
    # Â at k = 23 is the rank-1 average (every entry 1/24): one vector for all nodes
    torch.testing.assert_close(normalized_adjacency(ei, 24), torch.full((24, 24), 1 / 24))
    assert _spread(gcn.layers[0](x, gcn.graph_operator(ei, 24))) < 1e-5
    assert _spread(gcn.layers[0](x, gcn.graph_operator(edge_index_for(5), 24))) > 1e-2
    for net in (
        GIN(1, PAPER_WIDTHS, 16, eps=0.5),
        GraphSAGE(1, PAPER_WIDTHS, 16),
        ChebNet(1, PAPER_WIDTHS, 16),
        ResGCN(1, PAPER_WIDTHS, 16),
    ):
        assert _spread(net.layers[0](x, net.graph_operator(ei, 24))) > 1e-2, type(net).__name__


def test_gin_with_eps_zero_sums_the_whole_complete_graph() -> None:
    # (1 + 0) h_t + sum_{s != t} h_s = sum of all nodes: the same at every node, like the GCN's
    # average; only eps != 0 separates a node from the rest at k = 23
    torch.manual_seed(0)
    x = torch.randn(4, 24, 3)
    net = GIN(1, PAPER_WIDTHS, 16)
    assert _spread(net.layers[0](x, net.graph_operator(edge_index_for(23), 24))) < 1e-5
    assert _spread(net.layers[0](x, net.graph_operator(edge_index_for(5), 24))) > 1e-2


# -- config -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "cls", "options"),
    [
        ("gin", GIN, {"eps": 0.0, "train_eps": True, "batch_norm": True}),
        ("sage", GraphSAGE, {}),
        ("cheb", ChebNet, {"K": 3}),
        ("resgcn", ResGCN, {}),
    ],
)
def test_model_config_builds_the_family_on_the_gcns_shape(repo_root, name, cls, options) -> None:
    model = compose_config(repo_root / "conf", [f"model={name}"])["model"]
    assert {k: model[k] for k in options} == options
    net = instantiate(model, in_channels=3, num_nodes=24, num_classes=2)
    assert type(net) is cls
    assert net.widths == (8, 8, 16, 16, 32) and net.hidden_channels == 128
    assert net.head_activation is None
