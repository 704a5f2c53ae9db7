"""DVC stage ``download``: fetch the dataset CSVs into data.raw_dir and verify them.

Runs ``tactilegcn download``; ``python -m pipeline.download [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("download"))
