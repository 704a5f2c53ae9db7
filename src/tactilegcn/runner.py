"""Running one command of the project: options, logging, and errors as one line.

Both the ``tactilegcn`` console script (:mod:`tactilegcn.cli`) and the DVC stages' entry modules
(``pipeline/<stage>.py``) run their work through :func:`run_command`: an error the user can act
on (:class:`~tactilegcn.errors.ProjectError`, a missing file, an MLflow error) is printed as
``tactilegcn <command>: error: ...`` with exit code 1; anything else is a bug and keeps its
traceback. A stage module imports its own stage function, so what ``dvc.yaml`` lists as the
stage's code is exactly that function's import closure (:mod:`tactilegcn.closure`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from tactilegcn.config.views import load_params
from tactilegcn.errors import ProjectError

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def add_global_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params", default="params.yaml", help="params file (default: %(default)s)"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def _user_error(exc: BaseException) -> bool:
    if isinstance(exc, ProjectError | FileNotFoundError):
        return True
    # an MLflow error can only happen once mlflow is loaded; do not load it to find out
    mlflow_errors = sys.modules.get("mlflow.exceptions")
    return mlflow_errors is not None and isinstance(exc, mlflow_errors.MlflowException)


def flush_denormals_if_torch() -> None:
    """Once torch is imported, and before it starts its thread pool (the flag is per thread):
    denormal floats off (:func:`tactilegcn.training.runtime.flush_denormals`)."""
    if "torch" in sys.modules:
        # lazy: runtime imports torch, which is loaded already here (never loaded for this)
        from tactilegcn.training.runtime import flush_denormals

        flush_denormals()


def run_command(name: str, work: Callable[[], Any], verbose: bool = False) -> int:
    """Run ``work()`` as command ``name``: logging set up, user errors as one line; exit code."""
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=LOG_FORMAT)
    flush_denormals_if_torch()
    try:
        work()
    except Exception as exc:
        if not _user_error(exc):
            raise
        print(f"tactilegcn {name}: error: {exc}", file=sys.stderr)
        return 1
    return 0


def stage_main(
    name: str, stage: Callable[[Mapping[str, Any]], Any], argv: Sequence[str] | None = None
) -> int:
    """``python -m pipeline.<stage> [--params FILE] [-v]``: ``stage(params)``; exit code."""
    parser = argparse.ArgumentParser(prog=f"python -m pipeline.{name}")
    add_global_options(parser)
    args = parser.parse_args(argv)
    return run_command(name, lambda: stage(load_params(args.params)), args.verbose)
