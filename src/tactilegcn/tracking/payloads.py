"""What a served model's bundle holds, and each of its members applied to readings.

Two formats, both plain dicts of tensors, strings and numbers (``torch.load(...,
weights_only=True)`` loads either):

* format 1 (:func:`bundle_payload`): one network stack, the GCN's ``StackedDenseGCN`` or another
  family's ``MemberEnsemble``, with its graph's adjacency and its fitted scaler;
* format 2 (:func:`ensemble_payload`): a mean ensemble of named members, each a format-1 network
  payload or a scikit-learn classifier (:func:`classical_member`: the pickled estimator as a
  uint8 tensor, its scikit-learn version, the scaler of its training features and its scaling).

A member answers the slip probability of raw readings [N, 24, 3] (:class:`NetworkMember`: the mean
over its stack's seeds; :class:`ClassicalMember`: ``predict_proba``'s slip column).
:mod:`tactilegcn.tracking.serving` averages them and checks a request's calibration. A classical
member unpickles its estimator when it is loaded: load only models you trust, as with any
pickled scikit-learn model.
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tactilegcn.config.views import ModelConfig, model_config

NETWORK = "network"
CLASSICAL = "classical"


def default_minimum() -> int:
    """:data:`~tactilegcn.training.scaling.MIN_SESSION_GRASPS`: a model's minimum when none is
    given (and the minimum of a payload saved before minimums existed)."""
    from tactilegcn.training.scaling import MIN_SESSION_GRASPS  # lazy: torch, loaded anyway

    return MIN_SESSION_GRASPS


def checked_minimum(min_calibration: int | None) -> int:
    """``min_calibration`` (None: :func:`default_minimum`) as an int.

    Raises:
        ValueError: not an integer >= 2.
    """
    minimum = default_minimum() if min_calibration is None else min_calibration
    if isinstance(minimum, bool) or not isinstance(minimum, int | np.integer) or minimum < 2:
        raise ValueError(
            f"min_calibration: expected an integer >= 2 (grasps), got {min_calibration!r}"
        )
    return int(minimum)


def bundle_payload(
    fitted: Any, model_cfg: ModelConfig, min_calibration: int | None = None
) -> dict[str, Any]:
    """A format-1 payload: what :class:`NetworkMember` needs, from a trained
    :class:`~tactilegcn.training.cv.FittedMembers` stack.

    ``min_calibration``: the fewest grasps a session's calibration may have for this model
    (e.g. :func:`tactilegcn.evaluation.calibration.minimum_calibration`'s); None:
    :data:`~tactilegcn.training.scaling.MIN_SESSION_GRASPS`.

    Raises:
        ValueError: a ``min_calibration`` that is not an integer >= 2.
    """
    minimum = checked_minimum(min_calibration)
    model = fitted.model
    shift, factor = fitted.scale  # [S, 1, 1, 3] each
    from tactilegcn.models.stacked_gcn import StackedDenseGCN  # lazy: torch only when saving

    if isinstance(model, StackedDenseGCN):  # the GCN's stack: its own architecture record
        arch = {
            "arch": {
                "num_members": model.num_members,
                "in_channels": model.in_channels,
                "widths": list(model.widths),
                "num_nodes": model.num_nodes,
                "hidden_channels": model.hidden_channels,
                "num_classes": model.num_classes,
                "head_activation": model.head_activation,
            }
        }
    else:  # another family: its members rebuilt from their config node, then the weights
        shape = {"num_members": model.num_members, "in_channels": 3, "num_nodes": 24}
        arch = {"family": {"model": dict(model_cfg.kwargs(), _target_=model_cfg.target), **shape}}
    return {
        "format": 1,
        **arch,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "adj": fitted.adj.detach().cpu(),
        "shift": shift.detach().cpu(),
        "factor": factor.detach().cpu(),
        "scaling": fitted.scaling,
        "depth": model_cfg.depth,
        "min_calibration": minimum,
    }


def classical_member(estimator: Any, scaler: Any, scaling: str) -> dict[str, Any]:
    """A format-2 member of a fitted scikit-learn classifier.

    ``scaler``: the :class:`~tactilegcn.training.scaling.Scaler` fitted on its training features
    (one fit: shift and factor [3]); ``scaling``: its ``train.scaling``. Its slip probability is
    ``estimator.predict_proba(scaler.flat(scaling_method(scaling).features(readings,
    calibration=...)))[:, 1]``.

    Raises:
        ValueError: an estimator without ``predict_proba`` or not fitted on the classes 0 and 1,
            a scaler of another shape, or an unknown scaling.
    """
    import sklearn  # lazy: scikit-learn only when a classical model is saved
    import torch  # lazy: as in bundle_payload

    from tactilegcn.training.scaling import scaling_method  # lazy: torch

    kind = type(estimator).__name__
    if not hasattr(estimator, "predict_proba"):
        raise ValueError(
            f"classical_member: {kind} has no predict_proba (a served model answers a slip "
            "probability; an SVC needs probability=True)"
        )
    classes = getattr(estimator, "classes_", None)
    if classes is None or [int(c) for c in classes] != [0, 1]:
        raise ValueError(
            f"classical_member: {kind} must be fitted on the labels 0 (stable) and 1 (slip), "
            f"got classes {None if classes is None else list(classes)}"
        )
    shift, factor = (torch.as_tensor(t).detach().cpu().float() for t in scaler)
    if tuple(shift.shape) != (3,) or tuple(factor.shape) != (3,):
        raise ValueError(
            f"classical_member: {kind}'s scaler: expected one fit's shift and factor of shape "
            f"[3] (ScalingMethod.fit), got {list(shift.shape)} and {list(factor.shape)}"
        )
    scaling_method(scaling)  # an unknown name: a ValueError naming the allowed ones
    data = pickle.dumps(estimator, protocol=pickle.HIGHEST_PROTOCOL)
    return {
        "kind": CLASSICAL,
        "estimator": torch.from_numpy(np.frombuffer(data, dtype=np.uint8).copy()),
        "sklearn_version": sklearn.__version__,
        "shift": shift,
        "factor": factor,
        "scaling": str(scaling),
    }


def member_kind(member: Mapping[str, Any], where: str) -> str:
    """:data:`NETWORK` (a format-1 payload) or :data:`CLASSICAL` (:func:`classical_member`).

    Raises:
        ValueError: neither (names ``where``).
    """
    if isinstance(member, Mapping) and member.get("kind") == CLASSICAL:
        return CLASSICAL
    if isinstance(member, Mapping) and "state_dict" in member and member.get("format", 1) == 1:
        return NETWORK
    raise ValueError(
        f"{where}: expected a network payload (format 1, as bundle_payload returns it) or a "
        "classical member (classical_member)"
    )


def check_members(members: Sequence[Mapping[str, Any]], names: Sequence[str]) -> None:
    """The rules of a format-2 ensemble (:func:`ensemble_payload`).

    Raises:
        ValueError: no member, not one distinct name per member, a member of neither kind, or
            per-session members whose statistics differ.
    """
    from tactilegcn.training.scaling import scaling_method  # lazy: torch

    members, names = list(members), list(names)
    if not members:
        raise ValueError("ensemble_payload: an ensemble needs at least one member")
    if len(names) != len(members):
        raise ValueError(f"ensemble_payload: {len(names)} names for {len(members)} members")
    if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
        raise ValueError(f"ensemble_payload: names must be distinct non-empty strings: {names}")
    for name, member in zip(names, members, strict=True):
        member_kind(member, f"ensemble_payload: member {name}")
    sessions = [
        (name, str(m["scaling"]), scaling_method(str(m["scaling"])))
        for name, m in zip(names, members, strict=True)
        if scaling_method(str(m["scaling"])).needs_sessions
    ]
    if len({method.statistic for _, _, method in sessions}) > 1:
        listing = ", ".join(f"{n} ({s}: {method.statistic})" for n, s, method in sessions)
        raise ValueError(
            "ensemble_payload: the per-session members standardise a session by different "
            f"statistics ({listing}); a request carries one calibration, so they must share one"
        )
    versions = {str(m["sklearn_version"]) for m in members if m.get("kind") == CLASSICAL}
    if len(versions) > 1:
        raise ValueError(
            f"ensemble_payload: classical members pickled by scikit-learn {sorted(versions)}; "
            "one model installs one version"
        )


def ensemble_payload(
    members: Sequence[Mapping[str, Any]],
    names: Sequence[str],
    min_calibration: int | None = None,
) -> dict[str, Any]:
    """A format-2 payload: the unweighted mean of ``members``' slip probabilities.

    Each member is a format-1 network payload (:func:`bundle_payload`) or a
    :func:`classical_member`, named by ``names`` (in order); ``min_calibration`` as
    :func:`bundle_payload` takes it (the members' own minimums are not read).

    Raises:
        ValueError: as :func:`check_members` and :func:`checked_minimum`.
    """
    check_members(members, names)
    return {
        "format": 2,
        "members": [dict(m) for m in members],
        "names": [str(n) for n in names],
        "min_calibration": checked_minimum(min_calibration),
    }


def sklearn_requirement(payload: Mapping[str, Any]) -> list[str]:
    """``["scikit-learn==<version>"]`` when a payload holds a classical member, else []."""
    members = payload.get("members", []) if payload.get("format") == 2 else []
    versions = sorted({str(m["sklearn_version"]) for m in members if m.get("kind") == CLASSICAL})
    return [f"scikit-learn=={v}" for v in versions]


def _family_ensemble(family: Mapping[str, Any]) -> Any:
    """An untrained ensemble of a family's members, shaped for the saved weights."""
    from tactilegcn.models.ensemble import MemberEnsemble  # lazy: torch only when loading
    from tactilegcn.training.members import build_members  # lazy: as MemberEnsemble

    cfg = model_config(family["model"])
    members = build_members(
        cfg, int(family["num_members"]), 0, "glorot", family["in_channels"], family["num_nodes"]
    )
    return MemberEnsemble(members)


class NetworkMember:
    """A format-1 payload's stack applied to raw readings: its seeds' mean slip probability."""

    kind = NETWORK

    def __init__(self, payload: Mapping[str, Any]):
        import torch  # lazy: torch only when a model is loaded

        from tactilegcn.models.stacked_gcn import StackedDenseGCN
        from tactilegcn.training.scaling import Scaler, scaling_method

        if "family" in payload:
            self.model = _family_ensemble(payload["family"])
        else:
            self.model = StackedDenseGCN(**payload["arch"])
        self.model.load_state_dict(payload["state_dict"])
        self.model.eval()
        self.adj = payload["adj"]
        # the saved format: the fitted scaler's tensors and the scaling's name
        self.scaler = Scaler(payload["shift"], payload["factor"])
        self.scaling = str(payload["scaling"])
        self.method = scaling_method(self.scaling)
        self._torch = torch

    def p_slip(self, readings: np.ndarray, calibration: tuple[Any, Any] | None) -> np.ndarray:
        """Slip probabilities [N] (float64) of raw readings [N, 24, 3]; ``calibration``: a
        session's statistics [24, 3] for a per-session scaling (others ignore it)."""
        torch = self._torch
        with torch.inference_mode():  # no autograd bookkeeping at all (cheaper than no_grad)
            feats = self.method.features(torch.as_tensor(readings), calibration=calibration)
            x = self.scaler.transform(feats.unsqueeze(0))
            proba = self.model(x, self.adj).exp()  # [S, N, 2]
        return proba.mean(0)[:, 1].double().numpy()


class ClassicalMember:
    """A :func:`classical_member` applied to raw readings: ``predict_proba``'s slip column."""

    kind = CLASSICAL

    def __init__(self, payload: Mapping[str, Any]):
        from tactilegcn.training.scaling import Scaler, scaling_method  # lazy: torch

        self.estimator = pickle.loads(payload["estimator"].numpy().tobytes())
        self.sklearn_version = str(payload["sklearn_version"])
        self.scaler = Scaler(payload["shift"], payload["factor"])
        self.scaling = str(payload["scaling"])
        self.method = scaling_method(self.scaling)

    def p_slip(self, readings: np.ndarray, calibration: tuple[Any, Any] | None) -> np.ndarray:
        """As :meth:`NetworkMember.p_slip`."""
        flat = self.scaler.flat(self.method.features(readings, calibration=calibration))
        return np.asarray(self.estimator.predict_proba(flat)[:, 1], dtype=np.float64)


def load_members(payload: Mapping[str, Any]) -> dict[str, NetworkMember | ClassicalMember]:
    """A payload's members by name: format 2's, or format 1's one stack as ``network``.

    Raises:
        ValueError: an unknown format, or a format-2 payload that breaks :func:`check_members`.
    """
    fmt = payload.get("format", 1)  # payloads saved before formats existed: one stack
    if fmt == 1:
        return {NETWORK: NetworkMember(payload)}
    if fmt != 2:
        raise ValueError(f"model payload: unknown format {fmt!r} (expected 1 or 2)")
    check_members(payload["members"], payload["names"])
    return {
        str(name): ClassicalMember(m) if m.get("kind") == CLASSICAL else NetworkMember(m)
        for name, m in zip(payload["names"], payload["members"], strict=True)
    }
