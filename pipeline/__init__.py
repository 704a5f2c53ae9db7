"""The DVC stages' entry points, one module per stage (``python -m pipeline.<stage>``).

Each runs its stage of :data:`tactilegcn.stages.STAGES` (the same function the ``tactilegcn``
console script runs) on ``params.yaml`` (``--params`` for another file). The stage's code is its
entry module and its function's module with their import closures, which ``dvc.yaml`` lists as
the stage's dependencies (:mod:`tactilegcn.stage_deps`, checked by ``tests/test_dvc_deps.py``).
The sweep stages run ``train.py`` (Hydra's entry point) directly.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from tactilegcn.runner import stage_main
from tactilegcn.stages import get_stage


def run(name: str, argv: Sequence[str] | None = None) -> int:
    """Run the stage ``name`` with the options in ``argv`` (the command line's by default)."""
    stage = get_stage(name)
    return stage_main(stage.name, stage.load(), sys.argv[1:] if argv is None else argv)
