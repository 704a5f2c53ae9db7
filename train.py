"""Train one configuration (or a sweep with ``-m``) under the cross-validation protocol.

    python train.py                                   # conf/config.yaml as it is
    python train.py -m model.depth=1..10 graph.k=0,1,3   # a..b is an inclusive range

Every job is one MLflow run; a multirun adds a parent run. Profiles and launchers:
docs/sweeps.md.
"""

import signal
import sys
from pathlib import Path

import hydra

from tactilegcn.config.command_line import check_command_line
from tactilegcn.config.views import ConfigError


def fail(exc: Exception) -> None:
    """A bad parameter: one line, exit code 2, nothing trained or logged."""
    print(f"train.py: error: {exc}", file=sys.stderr)
    sys.exit(2)


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg, stacked=None) -> float:
    """One job; ``stacked``: what the stacked launcher trained for its group (or None)."""
    # lazy: a bad override fails before torch_geometric and mlflow load
    from tactilegcn.data.graphs import CacheError
    from tactilegcn.experiments.configuration import train
    from tactilegcn.tracking.store import TrackingUnavailable

    try:
        return train(cfg, stacked)["val/acc_final"]
    except (ConfigError, CacheError) as exc:
        fail(exc)
    except TrackingUnavailable as exc:  # not the parameters' fault: exit code 1
        print(f"train.py: error: {exc}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    try:  # before Hydra and torch: a..b ranges expanded, values and keys checked
        sys.argv[1:] = check_command_line(sys.argv[1:], Path(__file__).parent)
    except ConfigError as exc:
        fail(exc)
    # torch (and MLflow) only once the command line is good
    from tactilegcn.experiments.sweep import end_open_sweeps
    from tactilegcn.training.runtime import flush_denormals

    flush_denormals()  # before torch starts its thread pool

    def terminate(signum, frame):  # SIGTERM (a scheduler, `kill`) unwinds like Ctrl-C
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, terminate)
    try:
        main()
    except KeyboardInterrupt:
        end_open_sweeps("KILLED")  # the configuration runs ended KILLED as they unwound
        sys.exit(130)
    except SystemExit as exc:  # Hydra exits 1 after a job's exception
        if exc.code not in (0, None):
            end_open_sweeps("FAILED")
        raise
