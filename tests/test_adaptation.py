"""The domain-adaptation methods against their papers' definitions, on small hand-made inputs:
CORAL's loss against numpy's covariance, the gradient reversal against autograd, DANN's schedule
by hand, AdaBN's statistics against the target's own, TENT's reach (batch-norm affine only),
and what each training objective reads of the new session."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from tactilegcn.config.views import ConfigError, model_config
from tactilegcn.evaluation.adaptation import applicable, check_spec, families_of, splits_of
from tactilegcn.training.adaptation import (
    AdaptRecipe,
    Domains,
    _tent,
    adapt_batch_norm,
    batch_norms,
    check_adaptable,
    coral_loss,
    dann_coefficient,
    fit_adapted,
    predict_adapted,
    reverse_gradient,
    training_method,
)
from tactilegcn.training.members import build_members

WIDTHS = [4, 4, 8, 8, 8, 8, 8, 8, 8, 8]


def gcn_cfg(**extra):
    return model_config(
        {
            "_target_": "tactilegcn.models.dense.DenseGCN",
            "depth": 2,
            "width_schedule": WIDTHS,
            "hidden_channels": 16,
            "head_activation": None,
            **extra,
        }
    )


def gin_cfg():
    return model_config(
        {
            "_target_": "tactilegcn.models.gin.GIN",
            "depth": 2,
            "width_schedule": WIDTHS,
            "hidden_channels": 16,
            "head_activation": None,
            "train_eps": True,
            "eps": 0.0,
            "batch_norm": True,
        }
    )


def member(cfg, seed=0):
    return build_members(cfg, 1, seed, "kaiming", 3, 24)[0]


def recipe(method, **kw):
    base = dict(
        method=method,
        epochs=2,
        batch_size=16,
        lr=3e-3,
        weight_decay=0.0,
        lr_schedule="cosine",
        warmup_epochs=0.5,
        seed=3,
    )
    return AdaptRecipe(**{**base, **kw})


def domains(n=48, m=40, shift=2.0, seed=0):
    g = torch.Generator().manual_seed(seed)
    source = torch.randn(n, 24, 3, generator=g)
    labels = (source[:, :, 0].mean(1) > 0).long()
    domain = torch.arange(n) % 2
    target = torch.randn(m, 24, 3, generator=g) * 1.5 + shift
    return Domains(source, labels, domain, target)


OP = torch.eye(24)


def test_coral_loss_is_the_papers_covariance_distance():
    g = torch.Generator().manual_seed(1)
    hs, ht = torch.randn(30, 5, generator=g), torch.randn(25, 5, generator=g) * 2
    cs, ct = np.cov(hs.numpy(), rowvar=False), np.cov(ht.numpy(), rowvar=False)  # ddof 1
    want = ((cs - ct) ** 2).sum() / (4 * 5 * 5)
    assert coral_loss(hs, ht).item() == pytest.approx(want, rel=1e-5)
    # a shift of the mean moves no covariance; the same batch is at distance 0
    assert coral_loss(hs, hs + 7.0).item() == pytest.approx(0.0, abs=1e-6)


def test_gradient_reversal_is_the_identity_forward_and_minus_c_times_the_gradient_back():
    x = torch.tensor([1.0, -2.0, 3.0], requires_grad=True)
    y = reverse_gradient(x, 0.25)
    assert torch.equal(y, x.detach())
    (y * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert torch.allclose(x.grad, torch.tensor([-0.25, -0.5, -0.75]))


def test_dann_schedule_by_hand():
    assert dann_coefficient(0.0, 1.0) == 0.0
    assert dann_coefficient(0.5, 1.0) == pytest.approx(2 / (1 + math.exp(-5)) - 1)  # 0.98661
    assert dann_coefficient(1.0, 0.5) == pytest.approx(0.5 * 0.9999092, rel=1e-6)


def test_adabn_replaces_every_batch_norm_statistic_by_the_targets():
    m = member(gin_cfg())
    target = domains().target
    inputs = []
    norm = batch_norms(m)[0]
    hook = norm.register_forward_hook(lambda mod, args, out: inputs.append(args[0].detach()))
    adapt_batch_norm(m, target, OP)
    hook.remove()
    seen = torch.cat(inputs)  # what the first layer's norm saw: every target node, once
    assert seen.shape[0] == len(target) * 24
    assert torch.allclose(norm.running_mean, seen.mean(0), atol=1e-5)
    assert torch.allclose(norm.running_var, seen.var(0, correction=1), rtol=1e-4, atol=1e-5)
    assert not norm.training and norm.momentum == 0.1  # back to eval, its momentum restored


def test_tent_changes_the_batch_norm_affine_parameters_only():
    m = member(gin_cfg())
    data = domains()
    before = {n: p.detach().clone() for n, p in m.named_parameters()}
    predict_adapted(m, OP, data.target, recipe("tent", tent_lr=0.05))  # adapts a copy
    assert all(torch.equal(p, before[n]) for n, p in m.named_parameters())  # the member's own
    adapted = copy.deepcopy(m)
    adapt_batch_norm(adapted, data.target, OP)

    def entropy(model):
        with torch.no_grad():
            logp = model(data.target, OP)
        return -(logp.exp() * logp).sum(-1).mean().item()

    start = entropy(adapted)
    _tent(adapted, data.target, OP, recipe("tent", tent_lr=0.05, tent_epochs=3))
    changed = {n for n, p in adapted.named_parameters() if not torch.equal(p, before[n])}
    affine = {n for n, _ in adapted.named_parameters() if ".norm." in n}
    assert changed and changed <= affine
    assert entropy(adapted) < start


def test_none_never_reads_the_new_session_and_coral_and_dann_do():
    data = domains()
    blind = data._replace(target=torch.full_like(data.target, float("nan")))
    runs = {}
    for method in ("none", "coral", "dann"):
        for name, d in (("real", data), ("nan", blind)):
            m = fit_adapted(member(gcn_cfg()), OP, d, recipe(method))
            runs[method, name] = torch.cat([p.detach().flatten() for p in m.parameters()])
    assert torch.equal(runs["none", "real"], runs["none", "nan"])  # same seed, same member
    for method in ("coral", "dann"):
        assert torch.isnan(runs[method, "nan"]).any()  # the target's readings reach the loss
        assert not torch.isnan(runs[method, "real"]).any()
    assert not torch.equal(runs["coral", "real"], runs["none", "real"])
    # one seed, one member: training twice gives the same weights
    again = fit_adapted(member(gcn_cfg()), OP, data, recipe("dann"))
    assert torch.equal(torch.cat([p.detach().flatten() for p in again.parameters()]),
                       runs["dann", "real"])  # fmt: skip


def test_batch_norm_methods_refuse_a_family_without_batch_norm_and_share_nones_member():
    with pytest.raises(ConfigError, match="adabn adapts batch-norm layers.*gcn member has none"):
        check_adaptable(member(gcn_cfg()), "adabn", "gcn")
    with pytest.raises(ConfigError, match="expected one of none, coral, dann, adabn, tent"):
        check_adaptable(member(gcn_cfg()), "mmd", "gcn")
    assert [training_method(m) for m in ("none", "coral", "dann", "adabn", "tent")] == [
        "none", "coral", "dann", "none", "none",
    ]  # fmt: skip
    methods = ["none", "coral", "adabn", "tent"]
    runs = applicable({"gcn": gcn_cfg(), "gin": gin_cfg()}, methods)
    assert runs == {"gcn": ["none", "coral"], "gin": methods}
    with pytest.raises(ConfigError, match="must include none"):
        applicable({"gin": gin_cfg()}, ["coral"])


SPEC = {
    "families": ["gcn", "gin"],
    "methods": ["none", "coral"],
    "scalings": ["per_session_grasp"],
    "k": 1,
    "epochs_share": 0.25,
    "seeds": 1,
    "coral_weight": 1.0,
    "dann_weight": 1.0,
    "tent_epochs": 1,
    "tent_lr": 0.001,
}


def conf_of():
    gcn = {k: v for k, v in gcn_cfg().kwargs().items()}
    gin = gin_cfg().kwargs()
    return {
        "model": {"_target_": "tactilegcn.models.dense.DenseGCN", **gcn},
        "models": {"gin": {"_target_": "tactilegcn.models.gin.GIN", **gin}},
        "graph": {"cache_ks": list(range(24))},
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"families": ["mlp"]}, r"families: 'mlp' is neither gcn nor a family of models \(gin\)"),
        ({"scalings": ["pca"]}, r"adaptation.scalings: expected one of"),
        ({"epochs_share": 0}, r"epochs_share: a share of train.epochs in \(0, 1\], got 0"),
        ({"seeds": 0}, r"seeds: expected a positive integer, got 0"),
        ({"coral_weight": -1}, r"coral_weight: expected a number >= 0"),
        ({"k": 24}, r"k=24: not one of graph.cache_ks"),
        ({"methods": []}, r"methods: expected a non-empty list"),
    ],
)
def test_a_bad_spec_is_one_error_naming_its_field(change, message):
    check_spec(SPEC, conf_of())  # the spec itself is fine
    with pytest.raises(ConfigError, match=message):
        check_spec({**SPEC, **change}, conf_of())
    with pytest.raises(ConfigError, match="missing tent_lr"):
        check_spec({k: v for k, v in SPEC.items() if k != "tent_lr"}, conf_of())


def test_families_take_gcn_at_the_stage_depth():
    fams = families_of(conf_of(), ["gcn", "gin"], depth=1)
    assert fams["gcn"].depth == 1 and fams["gin"].depth == 2


class _Set:
    def __init__(self, sessions):
        self.sessions = sessions


def test_splits_hold_out_each_training_file_and_take_each_test_file_as_the_new_session():
    train = _Set(["a", "a", "b", "c", "b"])
    test = _Set(["t1", "t2", "t1"])
    loso, tests = splits_of(train, test)
    assert [(s.name, s.source.tolist(), s.target.tolist()) for s in loso] == [
        ("a", [2, 3, 4], [0, 1]),
        ("b", [0, 1, 3], [2, 4]),
        ("c", [0, 1, 2, 4], [3]),
    ]
    assert [(s.name, s.source.tolist(), s.target.tolist(), s.target_is_test) for s in tests] == [
        ("t1", [0, 1, 2, 3, 4], [0, 2], True),
        ("t2", [0, 1, 2, 3, 4], [1], True),
    ]
