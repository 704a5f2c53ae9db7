"""The registered model as MLflow's model registry shows it: what the model is, and for each
version its test numbers, input format and calibration rule (a description and tags).

The generalization stage writes them when it registers the champion, and ``tactilegcn
restore-runs`` again when it re-registers a model from an archive. Both read them off the run
that logged the model (its ``test/<file>/acc_ensemble`` metrics, its ``train.*`` and ``graph.k``
params), so a model restored from an archive written before they existed gets them too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tactilegcn.config.views import TEST_GROUPS
from tactilegcn.tracking.readings import COLUMNS, READING_MAX

INPUT = (
    f"a table with the {len(COLUMNS)} integer reading columns {COLUMNS[0]} .. {COLUMNS[23]}, "
    f"{COLUMNS[24]} .. {COLUMNS[47]}, {COLUMNS[48]} .. {COLUMNS[71]} (0..{READING_MAX}; other "
    "columns are ignored)"
)
OUTPUT = "p_slip (the probability of a slip) and label (1 = slip, 0 = stable) per row"
MODEL_DESCRIPTION = (
    "Grasp stability from one tactile reading (TactileGCN, IJCNN 2019): will a grasp of the "
    "Shadow hand with three BioTac SP sensors slip? The model, of whatever family (graph "
    "networks, the tactile CNN, classical models, mean ensembles of them), with the best "
    "leave-one-session-out validation, trained on every training grasp by the `generalization` "
    "stage (its version's tag `members` names it); the alias `champion` is that winner."
    f"\n\nInput: {INPUT}. Output: {OUTPUT}. A version trained with a per-session "
    "scaling standardises each recording session by that session's own unlabeled grasps: see "
    "its `calibration` tag. Score a CSV with `tactilegcn predict`; each version's description "
    "and tags give its test accuracy."
)


def calibration_rule(scaling: str, minimum: int | None = None) -> str:
    """What a model of ``train.scaling`` = ``scaling`` needs from its input's session;
    ``minimum``: its fewest calibration grasps (None: the default)."""
    from tactilegcn.training.scaling import (  # lazy: torch, loaded anyway where models are
        MIN_SESSION_GRASPS,
        scaling_method,
    )

    if not scaling_method(scaling).needs_sessions:
        return f"none: the {scaling} scaling reads no statistics of the input's session"
    return (
        f"per session ({scaling}): give the unlabeled grasps of the input's recording session as "
        f"the params session_mean and session_std ({len(COLUMNS)} values each, in column order, "
        f"from at least {minimum or MIN_SESSION_GRASPS} grasps: `tactilegcn calibrate "
        "SESSION.csv --model URI`); a "
        "request without them is refused (`tactilegcn predict` takes --calibrate SESSION.csv, "
        "else its input as one session)"
    )


def version_record(
    metrics: Mapping[str, float], params: Mapping[str, str]
) -> tuple[str, dict[str, str]]:
    """A version's description and tags from its run's metrics and params (the minimum
    calibration: the metric ``calibration/min_grasps``, logged since the calibration study; the
    members of a champion across families: the param ``champion.members``)."""
    scaling = str(params.get("train.scaling", ""))
    minimum = metrics.get("calibration/min_grasps")
    tests = {}
    for group in TEST_GROUPS:
        acc = metrics.get(f"test/{group}/acc_ensemble")
        if acc is None:
            continue
        lo = metrics.get(f"test/{group}/acc_ensemble_ci_low")
        hi = metrics.get(f"test/{group}/acc_ensemble_ci_high")
        ci = f" (95 % CI {lo:.3f} to {hi:.3f})" if lo is not None and hi is not None else ""
        tests[f"test/{group}/acc"] = f"{acc:.3f}{ci}"
    rule = calibration_rule(scaling, None if minimum is None else int(minimum))
    tags = {**tests, "input": INPUT, "output": OUTPUT, "scaling": scaling, "calibration": rule}
    members = params.get("champion.members")
    if members:
        tags["members"] = str(members)
    recipe = ", ".join(
        f"{label} {params[key]}"
        for key, label in (
            ("train.scaling", "scaling"),
            ("train.augment", "augment"),
            ("graph.k", "graph k ="),
            ("train.epochs", "epochs"),
        )
        if key in params
    )
    scores = "; ".join(f"{key.split('/')[1]} {value}" for key, value in tests.items())
    what = (
        f"Members: {members} (mean slip probability); network recipe: " if members else "Recipe: "
    )
    description = (
        f"{what}{recipe}. Test accuracy of the ensemble (slip is the positive class): "
        f"{scores or 'not logged'}. Input: {INPUT}. Calibration: {rule}."
    )
    return description, tags


def describe_version(
    client: Any, name: str, version: str, metrics: Mapping[str, float], params: Mapping[str, str]
) -> None:
    """Write the registered model's description (unless it has one: an edit in the UI stays) and
    version ``version``'s description and tags (:func:`version_record`)."""
    if not client.get_registered_model(name).description:
        client.update_registered_model(name, description=MODEL_DESCRIPTION)
    description, tags = version_record(metrics, params)
    client.update_model_version(name, version, description=description)
    for key, value in tags.items():
        client.set_model_version_tag(name, version, key, value)
