"""DVC stage ``report``: render reports/ from the runs in MLflow.

Runs ``tactilegcn report``; ``python -m pipeline.report [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("report"))
