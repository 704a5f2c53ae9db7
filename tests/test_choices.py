"""The registries of the choice fields: the names the config checks allow are exactly what the
implementing modules register, and a scaling registered elsewhere is checked and trained like a
built-in one."""

from __future__ import annotations

import importlib
import types
from dataclasses import replace

import numpy as np
import pytest
import torch

from tactilegcn.config.checks import check_config, check_overrides
from tactilegcn.config.choices import CHOICES, SCALINGS, Choices
from tactilegcn.config.views import ConfigError, model_config, train_config


@pytest.mark.parametrize("field", sorted(CHOICES))
def test_the_allowed_names_are_the_registered_implementations(field):
    choices = CHOICES[field]
    importlib.import_module(choices.module)  # registers the built-in implementations
    assert sorted(choices.implementations) == sorted(choices.builtin), field
    assert choices.names() == choices.builtin  # nothing registered on top by the project
    for name, impl in choices.implementations.items():
        assert impl.__module__ == choices.module, (field, name)
        assert choices.get(name) is impl


def test_a_registry_refuses_unknown_names_and_a_second_implementation():
    kinds = Choices("train.kind", ("a", "b"), __name__)

    @kinds.register("a")
    def first() -> int:
        return 1

    assert list(kinds) == ["a", "b"] and "a" in kinds and "c" not in kinds
    with pytest.raises(ConfigError, match=r"train.kind: expected one of a, b, got 'c'"):
        kinds.get("c")
    with pytest.raises(ConfigError, match=r"train.kind='b' has no implementation in"):
        kinds.get("b")
    with pytest.raises(ValueError, match="implemented twice"):
        kinds.register("a")(lambda: 2)
    kinds.register("a")(first)  # the same function again (a module imported twice) is fine
    assert kinds.get("a") is first


@pytest.fixture
def robust(monkeypatch):
    """A scaling registered here, outside the project: per finger, minus the training part's
    median, over its interquartile range. Unregistered after the test."""
    from tactilegcn.training.scaling import ZScore

    monkeypatch.setattr(SCALINGS, "implementations", dict(SCALINGS.implementations))

    @SCALINGS.register("robust")
    class Robust(ZScore):
        def fit_flat(self, flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            q1, median, q3 = torch.quantile(flat, torch.tensor([0.25, 0.5, 0.75]).double(), 0)
            return median, 1.0 / (q3 - q1)

    return Robust


def test_a_scaling_registered_outside_is_accepted_by_the_config_checks(project_params, robust):
    section = {**project_params["train"], "scaling": "robust"}
    check_overrides(["train.scaling=zscore,robust"], ["basic"])
    check_config({"train": section})
    assert train_config(section).scaling == "robust"
    assert SCALINGS.names()[-1] == "robust"  # after the built-in names


def test_a_scaling_not_registered_is_refused(project_params):
    with pytest.raises(ConfigError, match="train.scaling=robust: expected one of minmax"):
        check_overrides(["train.scaling=robust"], ["basic"])
    with pytest.raises(ConfigError, match="train.scaling: expected one of minmax, zscore"):
        train_config({**project_params["train"], "scaling": "robust"})


def test_a_scaling_registered_outside_trains_with_its_own_fit(project_params, robust):
    from tactilegcn.training.cv import fit_members

    gen = torch.Generator().manual_seed(0)
    readings = torch.randint(1000, 3000, (40, 24, 3), generator=gen).float()
    ring = torch.arange(24)
    graphs = types.SimpleNamespace(
        readings=readings,
        labels=torch.tensor([0, 1] * 20),
        sessions=["a"] * 40,
        edge_index=torch.stack(
            [torch.cat([ring, (ring + 1) % 24]), torch.cat([(ring + 1) % 24, ring])]
        ),
    )
    tcfg = replace(
        train_config({**project_params["train"], "scaling": "robust"}),
        epochs=1,
        batch_size=8,
        checkpoint_every=0,
    )
    mcfg = model_config({**project_params["model"], "depth": 1})
    train_idx, val_idx = [torch.arange(0, 30), torch.arange(10, 40)], [torch.arange(30, 40)] * 2
    fitted = fit_members(graphs, train_idx, val_idx, mcfg, tcfg, torch.device("cpu"))
    # each member's scaler is the median and IQR of its own training part, by numpy
    for member, idx in enumerate(train_idx):
        part = readings[idx].reshape(-1, 3).double().numpy()
        q1, median, q3 = np.quantile(part, [0.25, 0.5, 0.75], axis=0)
        np.testing.assert_allclose(fitted.scale.shift[member, 0, 0], median, rtol=1e-6)
        np.testing.assert_allclose(fitted.scale.factor[member, 0, 0], 1 / (q3 - q1), rtol=1e-5)
    assert fitted.scaling == "robust"
    assert torch.isfinite(fitted.log_proba(readings)).all()
