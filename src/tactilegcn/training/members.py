"""The members of a model family, built from its config node (``_target_`` + arguments).

``conf/model/<name>.yaml`` names one member's class in ``_target_``, as Hydra's ``instantiate``
reads it; :func:`build_stack` gives the trainer ``count`` members under one seed, stacked as the
class declares (:mod:`tactilegcn.models.stack`), and the family's ``graph_operator`` turns a
graph's edges into what its members read. :func:`check_model`
builds one member before any run exists, so a misspelt option is one error naming the key.
"""

from __future__ import annotations

import inspect
from typing import Any

import torch

from tactilegcn.config.views import ConfigError, ModelConfig
from tactilegcn.models.ensemble import MemberEnsemble
from tactilegcn.models.gcn import widths_for_depth
from tactilegcn.models.stack import MemberStack


def member_class(cfg: ModelConfig) -> type:
    """The class ``model._target_`` names (imported as Hydra's ``instantiate`` would)."""
    from hydra.utils import get_class  # lazy: hydra only when a family is built

    try:
        cls = get_class(cfg.target)
    except Exception as exc:  # ImportError, AttributeError, or "not a class"
        raise ConfigError(f"model._target_={cfg.target}: cannot import it ({exc})") from None
    for name in ("forward", "graph_operator"):
        if not callable(getattr(cls, name, None)):
            raise ConfigError(
                f"model._target_={cfg.target}: a member class needs {name}() "
                "(tactilegcn.models.dense: the member contract)"
            )
    return cls


def _build(cls: type, cfg: ModelConfig, in_channels: int, num_nodes: int) -> torch.nn.Module:
    from hydra.utils import instantiate  # lazy: as in member_class

    node = {"_target_": cfg.target, **cfg.kwargs()}
    node.update(in_channels=in_channels, num_nodes=num_nodes, num_classes=2)
    accepted = inspect.signature(cls).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in accepted.values()):
        unknown = sorted(set(node) - {"_target_"} - set(accepted))
        if unknown:
            raise ConfigError(
                f"model: {cfg.target} takes no argument(s) {unknown}; "
                f"it takes {', '.join(accepted)}"
            )
    try:
        return instantiate(node, _convert_="all")
    except Exception as exc:  # the constructor refused a value (Hydra wraps its error)
        cause = exc.__cause__ or exc
        raise ConfigError(
            f"model: {cfg.target} refused its arguments: {type(cause).__name__}: {cause}"
        ) from None


def check_model(cfg: ModelConfig, in_channels: int = 3, num_nodes: int = 24) -> None:
    """Build one member (torch's global generator forked: the caller's stays as it was)."""
    with torch.random.fork_rng(devices=[]):
        _build(member_class(cfg), cfg, in_channels, num_nodes)


def build_stack(
    cfg: ModelConfig, count: int, seed: int, init: str, in_channels: int, num_nodes: int
) -> MemberStack:
    """``count`` members of ``model._target_``'s class, stacked, initialised from ``seed``: the
    stack the class declares (``stacked``, its fast path: the GCN's), else a
    :class:`~tactilegcn.models.ensemble.MemberEnsemble` of :func:`build_members`."""
    stacked = getattr(member_class(cfg), "stacked", None)
    if stacked is not None:
        shape = {"in_channels": in_channels, "num_nodes": num_nodes}
        return stacked.build(count, seed=seed, init=init, **shape, **cfg.kwargs())
    return MemberEnsemble(build_members(cfg, count, seed, init, in_channels, num_nodes))


def model_widths(cfg: ModelConfig) -> tuple[int, ...]:
    """The layer widths of a model section: :func:`~tactilegcn.models.gcn.widths_for_depth`."""
    return widths_for_depth(cfg.depth, cfg.width_schedule)


def run_prefix(cfg: ModelConfig) -> str:
    """What the names of a model's runs start with: the member class's ``run_prefix`` where it
    declares one (the paper's GCN: none), else its family and a dash (``gin-``)."""
    prefix = getattr(member_class(cfg), "run_prefix", None)
    return f"{cfg.family}-" if prefix is None else prefix


def build_members(
    cfg: ModelConfig, count: int, seed: int, init: str, in_channels: int, num_nodes: int
) -> list[torch.nn.Module]:
    """``count`` members of a family, initialised from ``seed`` (torch's global generator,
    forked, so the caller's random state is untouched). A class with
    ``reset_parameters(init)`` gets ``train.init``."""
    cls = member_class(cfg)
    reset = getattr(cls, "reset_parameters", None)
    takes_init = reset is not None and "init" in inspect.signature(reset).parameters
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        members = [_build(cls, cfg, in_channels, num_nodes) for _ in range(count)]
        if takes_init:
            for member in members:
                member.reset_parameters(init=init)
    return members


def graph_operator(cfg: ModelConfig, edge_index: torch.Tensor, num_nodes: int) -> torch.Tensor:
    """The family's dense operator for one graph (float32 [num_nodes, num_nodes])."""
    op = member_class(cfg).graph_operator(edge_index, num_nodes)
    return torch.as_tensor(op, dtype=torch.get_default_dtype())


def describe(cfg: ModelConfig) -> dict[str, Any]:
    """What a saved model needs to rebuild a family's members: target and arguments."""
    return {"target": cfg.target, "kwargs": cfg.kwargs()}
