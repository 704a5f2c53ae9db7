"""DVC stage ``baselines``: classical models, the GCN and its graph ablations, CV and test.

Runs ``tactilegcn baselines``; ``python -m pipeline.baselines [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("baselines"))
