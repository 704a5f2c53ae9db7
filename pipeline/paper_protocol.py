"""DVC stage ``paper_protocol`` (frozen), its last step: summarise its two sweeps' runs and run
the test-epoch diagnostic of the generalization models.

Runs ``tactilegcn paper_protocol``; ``python -m pipeline.paper_protocol [--params FILE] [-v]``.
"""

import sys

from pipeline import run

if __name__ == "__main__":
    sys.exit(run("paper_protocol"))
