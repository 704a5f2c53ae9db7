import math

import pytest
import torch
from torch_geometric.data import Batch, Data
from torch_geometric.nn import GCNConv

from tactilegcn.models.backward import StackedBackprop
from tactilegcn.models.gcn import PAPER_WIDTHS, TactileGCN, normalized_adjacency, widths_for_depth
from tactilegcn.models.stacked_gcn import StackedDenseGCN

NUM_NODES = 24


def ring_with_chords(num_nodes: int = NUM_NODES) -> torch.Tensor:
    # Undirected ring plus chords to the node half-way across, both directions listed.
    src, dst = [], []
    for i in range(num_nodes):
        for j in ((i + 1) % num_nodes, (i + num_nodes // 2) % num_nodes):
            src += [i, j]
            dst += [j, i]
    return torch.tensor([src, dst])


def knn_graph(points: torch.Tensor, k: int) -> torch.Tensor:
    # Directed k-NN by brute force: an edge from each of node t's k nearest neighbours into t.
    dist = torch.cdist(points, points)
    dist.fill_diagonal_(math.inf)
    nbrs = dist.topk(k, largest=False).indices  # [N, k]
    dst = torch.arange(points.size(0)).repeat_interleave(k)
    return torch.stack([nbrs.reshape(-1), dst])


def batched(x: torch.Tensor, edge_index: torch.Tensor) -> Batch:
    # x [B, nodes, C] -> one PyG mini-batch of B graphs sharing the topology.
    return Batch.from_data_list([Data(x=xi, edge_index=edge_index) for xi in x])


def small_model(**kwargs) -> TactileGCN:
    args = {"widths": (4, 6), "num_nodes": 5, "hidden_channels": 8}
    args.update(kwargs)
    return TactileGCN(**args)


SMALL_EDGES = torch.tensor([[0, 1, 2, 3, 4, 0], [1, 2, 3, 4, 0, 2]])


@pytest.mark.parametrize("batch_size", [1, 7])
def test_tactilegcn_output_shape(batch_size: int) -> None:
    torch.manual_seed(0)
    model = small_model()
    data = batched(torch.randn(batch_size, 5, 3), SMALL_EDGES)
    out = model(data.x, data.edge_index, data.batch)
    assert out.shape == (batch_size, 2)
    # log-probabilities
    torch.testing.assert_close(out.exp().sum(dim=1), torch.ones(batch_size))


@pytest.mark.parametrize("activation", [None, "relu", "elu", "tanh"])
def test_head_activations(activation: str | None) -> None:
    model = small_model(head_activation=activation, num_classes=3)
    data = batched(torch.randn(2, 5, 3), SMALL_EDGES)
    assert model(data.x, data.edge_index).shape == (2, 3)


def test_unknown_activation_raises() -> None:
    with pytest.raises(ValueError, match="head_activation"):
        small_model(head_activation="gelu")


def test_bad_node_count_raises() -> None:
    model = small_model()
    with pytest.raises(ValueError, match="multiple of num_nodes=5"):
        model(torch.randn(12, 3), SMALL_EDGES)


def test_reset_parameters_changes_weights() -> None:
    model = small_model()
    before = [p.clone() for p in model.parameters()]
    model.reset_parameters()
    changed = [not torch.equal(a, b) for a, b in zip(before, model.parameters(), strict=True)]
    assert any(changed)


def test_normalized_adjacency_by_hand() -> None:
    # 0->1, 0->2, 2->1: with self loops the in-degrees are d0=1, d1=3, d2=2.
    adj = normalized_adjacency(torch.tensor([[0, 0, 2], [1, 2, 1]]), 3)
    expected = torch.tensor(
        [
            [1.0, 0.0, 0.0],
            [1 / math.sqrt(3), 1 / 3, 1 / math.sqrt(6)],
            [1 / math.sqrt(2), 0.0, 1 / 2],
        ]
    )
    torch.testing.assert_close(adj, expected)


@pytest.mark.parametrize(
    "edge_index",
    [
        torch.tensor([[0, 0, 2], [1, 2, 1]]),
        # duplicate edges, an explicit self loop (PyG replaces it by one of weight 1) and an
        # isolated node 3
        torch.tensor([[0, 0, 0, 2, 1, 1], [1, 1, 2, 1, 1, 0]]),
    ],
)
def test_normalized_adjacency_matches_gcnconv(edge_index: torch.Tensor) -> None:
    torch.manual_seed(0)
    conv = GCNConv(3, 4)
    torch.nn.init.normal_(conv.bias)
    x = torch.randn(4, 3)
    adj = normalized_adjacency(edge_index, 4)
    dense = adj @ (x @ conv.lin.weight.t()) + conv.bias
    torch.testing.assert_close(dense, conv(x, edge_index), atol=1e-6, rtol=1e-5)


def test_normalized_adjacency_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="shape"):
        normalized_adjacency(torch.tensor([0, 1]), 2)
    with pytest.raises(ValueError, match="outside"):
        normalized_adjacency(torch.tensor([[0], [3]]), 3)


def graphs() -> dict[str, torch.Tensor]:
    from tactilegcn.data.graphs import edge_index_for

    gen = torch.Generator().manual_seed(1)
    return {
        "ring": ring_with_chords(),
        "knn3": knn_graph(torch.rand(NUM_NODES, 2, generator=gen), 3),
        # the project's own tactile graphs: hand-made k = 0 (as published, with its two one-way
        # edges, and symmetric) and the directed k = 3 nearest-neighbour graph
        "tactile_k0": edge_index_for(0, manual_symmetric=True),
        "tactile_k0_published": edge_index_for(0, manual_symmetric=False),
        "tactile_k3": edge_index_for(3),
    }


@pytest.mark.parametrize(
    "graph", ["ring", "knn3", "tactile_k0", "tactile_k0_published", "tactile_k3"]
)
@pytest.mark.parametrize("activation", [None, "elu"])
def test_stacked_matches_pyg(graph: str, activation: str | None) -> None:
    edge_index = graphs()[graph]
    torch.manual_seed(0)
    members = [TactileGCN(head_activation=activation) for _ in range(2)]
    for m in members:
        # non-zero conv biases, so that a bias/transposition mix-up cannot hide
        for conv in m.convs:
            torch.nn.init.normal_(conv.bias, std=0.1)
    stacked = StackedDenseGCN.from_modules(members)
    adj = normalized_adjacency(edge_index, NUM_NODES)

    x = torch.randn(2, 5, NUM_NODES, 3)
    fast = stacked(x, adj)
    assert fast.shape == (2, 5, 2)
    for i, m in enumerate(members):
        data = batched(x[i], edge_index)
        ref = m(data.x, data.edge_index, data.batch)
        assert (fast[i] - ref).abs().max() <= 1e-5


def test_stacked_per_member_adjacency() -> None:
    g = graphs()
    torch.manual_seed(0)
    members = [TactileGCN(widths=(8, 16)) for _ in range(2)]
    stacked = StackedDenseGCN.from_modules(members)
    adj = torch.stack(
        [normalized_adjacency(g["ring"], NUM_NODES), normalized_adjacency(g["knn3"], NUM_NODES)]
    )
    x = torch.randn(2, 3, NUM_NODES, 3)
    fast = stacked(x, adj)
    for i, (m, edges) in enumerate(zip(members, (g["ring"], g["knn3"]), strict=True)):
        data = batched(x[i], edges)
        assert (fast[i] - m(data.x, data.edge_index)).abs().max() <= 1e-5


def test_stacked_gradients_match_pyg() -> None:
    edge_index = graphs()["knn3"]
    torch.manual_seed(0)
    members = [TactileGCN(widths=(8, 16)) for _ in range(2)]
    stacked = StackedDenseGCN.from_modules(members)
    adj = normalized_adjacency(edge_index, NUM_NODES)
    x = torch.randn(2, 4, NUM_NODES, 3)
    stacked(x, adj).logsumexp(-1).sum().backward()  # any scalar of the outputs will do
    for i, m in enumerate(members):
        data = batched(x[i], edge_index)
        m(data.x, data.edge_index).logsumexp(-1).sum().backward()
        torch.testing.assert_close(stacked.conv_weights[0].grad[i], m.convs[0].lin.weight.grad.t())
        torch.testing.assert_close(stacked.lin1_weight.grad[i], m.lin1.weight.grad.t())
        torch.testing.assert_close(stacked.lin2_bias.grad[i], m.lin2.bias.grad)


def autograd_loss_and_grads(model, x, y, weights, adj):
    # The reference: the model's forward, the weighted NLL, loss.backward().
    model.zero_grad(set_to_none=True)
    logp = model(x, adj)
    member_loss = -(logp.gather(-1, y.unsqueeze(-1)).squeeze(-1) * weights).sum(dim=1)
    member_loss.sum().backward()
    return member_loss.detach(), {k: p.grad.clone() for k, p in model.named_parameters()}


@pytest.mark.parametrize("activation", [None, "relu", "elu", "tanh"])
@pytest.mark.parametrize("widths", [(8,), PAPER_WIDTHS[:5]])
@pytest.mark.parametrize("per_member_adj", [False, True])
def test_hand_written_backward_equals_autograd(activation, widths, per_member_adj) -> None:
    # float64, so that only rounding (~1e-16 relative) separates the two.
    g = graphs()
    dtype = torch.float64
    s, b = 3, 7
    gen = torch.Generator().manual_seed(11)
    model = StackedDenseGCN(s, widths=widths, head_activation=activation).to(dtype)
    model.reset_parameters(generator=gen)
    with torch.no_grad():  # non-zero conv biases: a bias / transposition mix-up cannot hide
        for bias in model.conv_biases:
            bias.normal_(std=0.1, generator=gen)
    if per_member_adj:
        adj = torch.stack(
            [normalized_adjacency(g[k], NUM_NODES, dtype=dtype) for k in ("ring", "knn3", "ring")]
        )
    else:
        adj = normalized_adjacency(g["tactile_k0"], NUM_NODES, dtype=dtype)
    backprop = StackedBackprop(model)
    grads_before = [p.grad for p in model.parameters()]
    for _ in range(2):  # the second call must overwrite, not accumulate, the first's .grad
        x = torch.randn(s, b, NUM_NODES, 3, generator=gen, dtype=dtype)
        y = torch.randint(0, 2, (s, b), generator=gen)
        weights = torch.rand(s, b, generator=gen, dtype=dtype)
        weights[:, -2:] = 0  # padding slots
        want_loss, want = autograd_loss_and_grads(model, x, y, weights, adj)
        for p, grad in zip(model.parameters(), grads_before, strict=True):
            p.grad = grad
        loss = backprop(x.transpose(1, 2).contiguous(), y, weights, adj)
        torch.testing.assert_close(loss, want_loss, rtol=1e-12, atol=0)
        for name, p in model.named_parameters():
            assert want[name].abs().max() > 0, name  # every gradient is exercised
            torch.testing.assert_close(p.grad, want[name], rtol=1e-10, atol=1e-14, msg=name)
    # .grad stays the same tensors (what optimisers and clipping hold on to)
    assert all(p.grad is grad for p, grad in zip(model.parameters(), grads_before, strict=True))


def test_hand_written_backward_checks_layout() -> None:
    model = StackedDenseGCN(2, widths=(4,))
    with pytest.raises(ValueError, match=r"x must have shape \[2, 24, B, 3\]"):
        StackedBackprop(model)(
            torch.randn(2, 5, NUM_NODES, 3), torch.zeros(2, 5, dtype=torch.long),
            torch.ones(2, 5), torch.eye(NUM_NODES),
        )  # fmt: skip


def test_stacked_shape_errors() -> None:
    stacked = StackedDenseGCN(2, widths=(4,))
    adj = torch.eye(NUM_NODES)
    with pytest.raises(ValueError, match="x must have shape"):
        stacked(torch.randn(3, 1, NUM_NODES, 3), adj)
    with pytest.raises(ValueError, match="adj must have shape"):
        stacked(torch.randn(2, 1, NUM_NODES, 3), torch.eye(5))


def test_member_round_trip() -> None:
    torch.manual_seed(0)
    members = [TactileGCN(widths=(8, 8, 16), head_activation="tanh") for _ in range(3)]
    stacked = StackedDenseGCN.from_modules(members)
    for i, m in enumerate(members):
        back = stacked.member(i)
        assert back.widths == m.widths and back.head_activation == "tanh"
        a, b = m.state_dict(), back.state_dict()
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), key
    with pytest.raises(IndexError):
        stacked.member(3)


def test_from_modules_rejects_mixed_architectures() -> None:
    with pytest.raises(ValueError, match="module 1"):
        StackedDenseGCN.from_modules([TactileGCN(widths=(8,)), TactileGCN(widths=(16,))])


def test_stacked_init_statistics() -> None:
    # Members start independent and with the spread of a fresh TactileGCN.
    gen = torch.Generator().manual_seed(0)
    stacked = StackedDenseGCN(64, widths=(8, 16))
    stacked.reset_parameters(generator=gen)
    w = stacked.conv_weights[1]
    bound = math.sqrt(6 / (8 + 16))
    assert w.abs().max() <= bound and w.abs().max() > 0.9 * bound
    assert not torch.equal(w[0], w[1])
    assert torch.count_nonzero(stacked.conv_biases[0]) == 0
    lin_bound = 1 / math.sqrt(NUM_NODES * 16)
    assert stacked.lin1_weight.abs().max() <= lin_bound
    assert stacked.lin1_bias.abs().max() <= lin_bound
    fresh = TactileGCN(widths=(8, 16))
    assert torch.allclose(stacked.lin1_weight.std(), fresh.lin1.weight.std(), rtol=0.05)
    assert torch.allclose(w.std(), fresh.convs[1].lin.weight.std(), rtol=0.2)
    # same generator state -> same parameters
    again = StackedDenseGCN(64, widths=(8, 16))
    again.reset_parameters(generator=torch.Generator().manual_seed(0))
    assert all(
        torch.equal(p, q) for p, q in zip(stacked.parameters(), again.parameters(), strict=True)
    )


def test_widths_for_depth() -> None:
    assert widths_for_depth(5) == (8, 8, 16, 16, 32)
    assert widths_for_depth(10) == PAPER_WIDTHS
    assert widths_for_depth(2, (3, 4, 5)) == (3, 4)
    for depth in (0, 11):
        with pytest.raises(ValueError, match="between 1 and 10"):
            widths_for_depth(depth)


def test_kaiming_init_is_he_uniform_and_keeps_a_deep_relu_stack_alive() -> None:
    gen = torch.Generator().manual_seed(0)
    stacked = StackedDenseGCN(64, widths=PAPER_WIDTHS)
    stacked.reset_parameters(generator=gen, init="kaiming")
    for w in stacked.conv_weights:
        fan_in = w.shape[1]
        bound = math.sqrt(6 / fan_in)  # He uniform: variance 2 / fan_in
        assert w.abs().max() <= bound and w.abs().max() > 0.9 * bound
        assert w.var().item() == pytest.approx(2 / fan_in, rel=0.1)
    # the heads keep nn.Linear's default whatever the conv init
    assert stacked.lin1_weight.abs().max() <= 1 / math.sqrt(NUM_NODES * 64)
    # the point of it: z-scored inputs through 10 ReLU layers on the tactile k = 0 graph keep
    # their scale with kaiming and fade by orders of magnitude with glorot
    from tactilegcn.data.graphs import manual_edge_index

    adj = normalized_adjacency(manual_edge_index(), NUM_NODES)
    x = torch.randn(64, 32, NUM_NODES, 3, generator=torch.Generator().manual_seed(1))

    def last_layer_rms(init: str) -> float:
        stacked.reset_parameters(generator=torch.Generator().manual_seed(2), init=init)
        h = x.transpose(1, 2).contiguous()
        s, n, b = 64, NUM_NODES, 32
        for w, bias in zip(stacked.conv_weights, stacked.conv_biases, strict=True):
            h = torch.bmm(adj.expand(s, n, n), h.view(s, n, -1)).view(s, n * b, -1)
            h = torch.baddbmm(bias.unsqueeze(1), h, w).relu().view(s, n, b, -1)
        return h.pow(2).mean().sqrt().item()

    assert last_layer_rms("kaiming") > 10 * last_layer_rms("glorot")
    with pytest.raises(ValueError, match="train.init"):
        stacked.reset_parameters(init="xavier")
