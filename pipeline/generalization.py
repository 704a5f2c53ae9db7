"""DVC stage ``generalization``: train on all training grasps, score the three test sets.

Runs ``tactilegcn generalization``; ``python -m pipeline.generalization [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("generalization"))
