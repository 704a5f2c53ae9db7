"""Tracking settings of throw-away MLflow stores for tests: the project's own ``tracking``
section (params.yaml), pointed at a SQLite file and an artifact folder under a tmp dir."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import yaml

from tactilegcn.config.views import TrackingConfig, tracking_config

REPO = Path(__file__).resolve().parents[1]


def sqlite_tracking(tmp_path: Path, name: str = "mlflow", **changes) -> TrackingConfig:
    """``sqlite:///<tmp_path>/<name>.db`` with artifacts in ``<tmp_path>/<name>-artifacts``."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    base = tracking_config(params["tracking"])
    return replace(
        base,
        uri=f"sqlite:///{tmp_path}/{name}.db",
        artifact_root=str(tmp_path / f"{name}-artifacts"),
        **changes,
    )
