"""DVC stage ``generalization``: train on all training grasps, score the three test sets.

Runs ``tactilegcn generalize``; ``python -m pipeline.generalization [--params FILE] [-v]``.
"""

import sys

from pipeline import run
from tactilegcn.evaluation.generalization import generalize

if __name__ == "__main__":
    sys.exit(run("generalize", generalize))
