"""Train one configuration (or a sweep with ``-m``) under the cross-validation protocol.

    python train.py                                   # conf/config.yaml as it is
    python train.py -m model.depth=1..10 graph.k=0,1,3   # a..b is an inclusive range

Every job is one MLflow run; a multirun adds a parent run. See README for profiles and launchers.
"""

import sys

import hydra
import torch

from tactilegcn.sweep_args import expand_ranges


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg) -> float:
    from tactilegcn.training import train

    return train(cfg)["val/acc_final"]


if __name__ == "__main__":
    # Flush denormal floats to zero before torch starts its thread pool: the flag is per thread
    # and pool threads copy it only when they are created. Confident predictions push softmax
    # terms below float32's normal range, and without this CPU epochs got ~10x slower after ~12.
    torch.set_flush_denormal(True)
    sys.argv[1:] = expand_ranges(sys.argv[1:])  # before Hydra parses argv
    main()
