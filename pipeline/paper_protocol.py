"""DVC stage ``paper_protocol`` (frozen), its last step: summarise its two sweeps' runs and run
the test-epoch diagnostic of the generalization models.

Runs ``tactilegcn paper-protocol``; ``python -m pipeline.paper_protocol [--params FILE] [-v]``.
"""

import sys

from pipeline import run
from tactilegcn.evaluation.paper_protocol import paper_protocol_stage

if __name__ == "__main__":
    sys.exit(run("paper-protocol", paper_protocol_stage))
