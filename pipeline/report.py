"""DVC stage ``report``: render reports/ from the runs in MLflow.

Runs ``tactilegcn report``; ``python -m pipeline.report [--params FILE] [-v]``.
"""

import sys

from pipeline import run
from tactilegcn.report.build import build_report

if __name__ == "__main__":
    sys.exit(run("report", build_report))
