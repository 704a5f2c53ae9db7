"""What a new MLflow SQLite store costs on a disk and on a RAM disk, in interleaved rounds.

SQLite syncs the file at every commit, so a store's creation (MLflow runs its migrations, one
commit each) and every logged value cost what the folder's file system charges for a sync. The
tests (``scripts/test.sh``) put their temporary folders on a RAM disk for that reason; this
measures why.

    python benchmarks/sqlite_store.py                        # the system's temp folder vs /dev/shm
    python benchmarks/sqlite_store.py --dirs /tmp /dev/shm --rounds 5 --metrics 100

Prints one JSON object: per folder, the median seconds to create a store and to log
``--metrics`` values to one run, and the ratio of each folder's medians to the first folder's.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def one_store(folder: Path, metrics: int) -> tuple[float, float]:
    """Seconds to create a store in a new folder under ``folder``, then to log ``metrics``."""
    import mlflow

    work = Path(tempfile.mkdtemp(prefix="sqlite-bench-", dir=folder))
    try:
        t0 = time.perf_counter()
        client = mlflow.MlflowClient(f"sqlite:///{work}/mlflow.db")
        client.search_experiments()  # creates the tables
        t1 = time.perf_counter()
        run = client.create_run(client.create_experiment("bench"))
        for step in range(metrics):
            client.log_metric(run.info.run_id, "m", float(step), step=step)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dirs", nargs="+", default=[tempfile.gettempdir(), "/dev/shm"])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--metrics", type=int, default=50)
    args = parser.parse_args(argv)
    folders = [Path(d) for d in args.dirs]
    for folder in folders:
        if not folder.is_dir():
            parser.error(f"--dirs: {folder} is not a folder")
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    import mlflow  # noqa: F401  (imported before the first round: not timed)

    create: dict[str, list[float]] = {str(f): [] for f in folders}
    log: dict[str, list[float]] = {str(f): [] for f in folders}
    for _ in range(args.rounds):  # interleaved: each round visits every folder once
        for folder in folders:
            c, m = one_store(folder, args.metrics)
            create[str(folder)].append(c)
            log[str(folder)].append(m)
    first = str(folders[0])
    out = {"rounds": args.rounds, "metrics": args.metrics, "folders": {}}
    for folder in map(str, folders):
        out["folders"][folder] = {
            "create_s": statistics.median(create[folder]),
            "log_s": statistics.median(log[folder]),
            "create_ratio_to_first": statistics.median(create[folder])
            / statistics.median(create[first]),
            "log_ratio_to_first": statistics.median(log[folder]) / statistics.median(log[first]),
        }
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
