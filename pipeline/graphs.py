"""DVC stage ``graphs``: build the graph caches for every k in graph.cache_ks.

Runs ``tactilegcn graphs``; ``python -m pipeline.graphs [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("graphs"))
