"""The DVC stages' entry points, one module per stage (``python -m pipeline.<stage>``).

Each imports its stage function from the library in ``src/tactilegcn/`` (the same function the
``tactilegcn`` console script runs) and runs it on ``params.yaml`` (``--params`` for another
file). So the stage's code is that function's import closure, which ``dvc.yaml`` lists as the
stage's dependencies (checked by ``tests/test_dvc_deps.py``). The sweep stages run ``train.py``
(Hydra's entry point) directly.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from tactilegcn.runner import stage_main


def run(
    name: str, stage: Callable[[Mapping[str, Any]], Any], argv: Sequence[str] | None = None
) -> int:
    """Run the stage function ``stage`` as command ``name`` with the options in ``argv``."""
    return stage_main(name, stage, sys.argv[1:] if argv is None else argv)
