"""DVC stage ``paper_budget`` (frozen): the paper's two figures at the paper's budget, one
resumable point at a time, then their summary (``results/paper_budget/``).

Runs ``tactilegcn paper_budget``; ``python -m pipeline.paper_budget [--params FILE] [-v]``.
"""

import sys

from pipeline import run

SUBPROCESSES = ("train.py",)  # each point is a multirun of train.py (its code: a stage dep)

if __name__ == "__main__":
    sys.exit(run("paper_budget"))
