"""The DVC stages' entry points, one module per stage (``python -m pipeline.<stage>``).

Each is a thin wrapper over the library in ``src/tactilegcn/`` (the same code the ``tactilegcn``
console script runs), so ``dvc.yaml`` names the stage's own module. The global options pass
through: ``python -m pipeline.report --params other.yaml``. The sweep stages run ``train.py``
(Hydra's entry point) directly.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def run(command: str, argv: Sequence[str] | None = None) -> int:
    """Run the ``tactilegcn`` subcommand ``command`` with the global options in ``argv``."""
    from tactilegcn.cli import main

    return main([*(sys.argv[1:] if argv is None else argv), command])
