"""``tactilegcn`` console script: one subcommand per pipeline stage (what ``dvc.yaml`` runs).

Each subcommand reads ``params.yaml`` (the composed configuration that DVC tracks) and calls the
library; a failure prints one clear message and exits non-zero.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

from tactilegcn.config.views import ConfigError, data_config, graph_config, load_params
from tactilegcn.data.download import DownloadError, fetch_dataset, progress_enabled
from tactilegcn.data.schema import SchemaError
from tactilegcn.tracking.summaries import MissingRunError

log = logging.getLogger("tactilegcn")


def _download(args: argparse.Namespace) -> None:
    results = fetch_dataset(data_config(load_params(args.params)))
    fetched = sum(r.action == "downloaded" for r in results)
    log.info("download: %d fetched, %d already verified", fetched, len(results) - fetched)


def _graphs(args: argparse.Namespace) -> None:
    from tactilegcn.data.graphs import build_graph_caches  # torch import only where needed

    params = load_params(args.params)
    build_graph_caches(data_config(params), graph_config(params), progress=progress_enabled())


def _generalize(args: argparse.Namespace) -> None:
    from tactilegcn.evaluation.generalization import generalize

    generalize(load_params(args.params))


def _baselines(args: argparse.Namespace) -> None:
    from tactilegcn.evaluation.baselines import run_baselines

    run_baselines(load_params(args.params))


def _predict(args: argparse.Namespace) -> None:
    from tactilegcn.tracking.serving import predict_csv

    result = predict_csv(args.model, args.input, args.output)
    where = args.output or "stdout"
    if "accuracy" in result:
        log.info("predict: %d rows to %s, accuracy %.4f", result["rows"], where, result["accuracy"])
    else:
        log.info("predict: %d rows to %s", result["rows"], where)


def _restore_runs(args: argparse.Namespace) -> None:
    import os

    from tactilegcn.tracking.archive import cited_run_ids, find_archives, restore_archives
    from tactilegcn.tracking.store import tracking_uri

    params = load_params(args.params)
    results_dir = args.results or str(params["pipeline"]["results_dir"])
    archives = find_archives(results_dir)
    counts = restore_archives(archives, params["tracking"])
    log.info(
        "restore-runs: %d archive(s), %d run(s) restored, %d already in %s, %d model version(s)",
        len(archives),
        counts["restored"],
        counts["present"],
        tracking_uri(params["tracking"]),
        counts["models"],
    )
    import mlflow
    from mlflow.exceptions import MlflowException

    client = mlflow.MlflowClient(tracking_uri(params["tracking"]))
    missing = []
    for path, run_ids in cited_run_ids(results_dir).items():
        for run_id in run_ids:
            try:
                client.get_run(run_id)
            except MlflowException:
                missing.append(f"{run_id} ({os.path.relpath(path)})")
    if missing:
        raise MissingRunError(
            "the store lacks run(s) that results/ cites and no archive holds: "
            + ", ".join(missing)
            + "; rerun the stage that logged them (`dvc repro -f <stage>`)"
        )


def _report(args: argparse.Namespace) -> None:
    from tactilegcn.report.build import build_report

    build_report(load_params(args.params))


def _recipe_winner(args: argparse.Namespace) -> None:
    from tactilegcn.tracking.trials import RECIPE_KEYS, winner_overrides

    keys = args.keys or list(RECIPE_KEYS)
    unknown = sorted(set(keys) - set(RECIPE_KEYS))
    if unknown:
        raise ConfigError(f"--keys: {unknown} are not recipe keys; expected some of {RECIPE_KEYS}")
    print(" ".join(winner_overrides(args.dirs, keys)))


def _export_params(args: argparse.Namespace) -> None:
    from tactilegcn.config.compose import write_params

    write_params(args.config_dir, args.params, args.overrides)
    log.info("wrote %s from %s %s", args.params, args.config_dir, " ".join(args.overrides))


COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], None], str]] = {
    "download": (_download, "fetch and verify the dataset CSVs into data.raw_dir"),
    "graphs": (_graphs, "build the graph caches for every k in graph.cache_ks"),
    "generalize": (_generalize, "train on all training grasps, score the three test sets"),
    "baselines": (
        _baselines,
        "scikit-learn baselines, GCN graph ablations and the GCN: grouped/random CV and test",
    ),
    "report": (_report, "render reports/ from the runs in MLflow"),
    "restore-runs": (
        _restore_runs,
        "recreate the runs that results/ cites (from results/**/runs.json.gz) in the MLflow store",
    ),
    "predict": (
        _predict,
        "score a CSV of readings with an MLflow model (p_slip, label per row)",
    ),
    "export-params": (_export_params, "compose conf/ (with overrides) and write params.yaml"),
    "recipe-winner": (
        _recipe_winner,
        "print the best recipe of recipe-search summaries as Hydra overrides (train.lr=...)",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tactilegcn", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--params", default="params.yaml", help="params file (default: %(default)s)"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (func, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(func=func)
        if name == "export-params":
            p.add_argument("--config-dir", default="conf", help="Hydra config folder")
            p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. train=ci")
        if name == "predict":
            p.add_argument(
                "--model",
                default="models:/tactilegcn-stability@champion",
                help="MLflow model URI (default: %(default)s)",
            )
            p.add_argument("input", help="CSV with the 72 reading columns, or - for stdin")
            p.add_argument("-o", "--output", help="output CSV (default: stdout)")
        if name == "restore-runs":
            p.add_argument("--results", help="results folder (default: pipeline.results_dir)")
        if name == "recipe-winner":
            p.add_argument("dirs", nargs="+", help="summary folders (with trials.csv)")
            p.add_argument("--keys", nargs="+", help="recipe keys to print (default: all)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("generalize", "baselines"):
        import torch

        # Before torch starts its thread pool (the flag is per thread; see train.py): denormal
        # floats otherwise make CPU training several times slower.
        torch.set_flush_denormal(True)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        args.func(args)
    except (ConfigError, DownloadError, SchemaError, FileNotFoundError, MissingRunError) as exc:
        print(f"tactilegcn {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        from mlflow.exceptions import MlflowException

        from tactilegcn.data.graphs import CacheError
        from tactilegcn.tracking.archive import ArchiveError
        from tactilegcn.tracking.serving import InputError

        if not isinstance(exc, (ArchiveError, CacheError, InputError, MlflowException)):
            raise
        print(f"tactilegcn {args.command}: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
