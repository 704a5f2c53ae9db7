"""``tactilegcn`` console script: one subcommand per pipeline stage, plus the tools around them.

The stage subcommands run the same functions as ``dvc.yaml``'s ``python -m pipeline.<stage>``
on ``params.yaml`` (the composed configuration that DVC tracks). Each subcommand's
implementation is imported only when it runs (inside its function here), so ``tactilegcn --help``
and ``tactilegcn download`` never load torch, mlflow or pandas. A failure prints one clear
message and exits non-zero (:func:`tactilegcn.runner.run_command`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

from tactilegcn.config.compose import write_params
from tactilegcn.config.views import ConfigError, load_params, tracking_config
from tactilegcn.runner import add_global_options, flush_denormals_if_torch, run_command
from tactilegcn.stages import STAGES, Stage

log = logging.getLogger("tactilegcn")


def _stage(stage: Stage) -> Callable[[argparse.Namespace], None]:
    def run(args: argparse.Namespace) -> None:
        function = stage.load()
        flush_denormals_if_torch()  # the stage's module may have loaded torch just now
        function(load_params(args.params))

    return run


def _predict(args: argparse.Namespace) -> None:
    from tactilegcn.tracking.predict import predict_csv  # lazy: mlflow, pandas only to predict

    result = predict_csv(args.model, args.input, args.output, args.calibrate, args.params)
    model = args.model + (f" from the MLflow store {result['store']}" if result["store"] else "")
    where = args.output or "stdout"
    accuracy = f", accuracy {result['accuracy']:.4f}" if "accuracy" in result else ""
    log.info("predict: %s: %d rows to %s%s", model, result["rows"], where, accuracy)


def _restore_runs(args: argparse.Namespace) -> None:
    from tactilegcn.tracking.archive import restore_results  # lazy: mlflow only to restore

    params = load_params(args.params)
    results_dir = args.results or str(params["pipeline"]["results_dir"])
    restore_results(results_dir, tracking_config(params["tracking"]))


def _recipe_winner(args: argparse.Namespace) -> None:
    # lazy: pandas only to read the trials
    from tactilegcn.experiments.trials import RECIPE_KEYS, winner_overrides

    keys = args.keys or list(RECIPE_KEYS)
    unknown = sorted(set(keys) - set(RECIPE_KEYS))
    if unknown:
        raise ConfigError(f"--keys: {unknown} are not recipe keys; expected some of {RECIPE_KEYS}")
    print(" ".join(winner_overrides(args.dirs, keys)))


def _export_params(args: argparse.Namespace) -> None:
    write_params(args.config_dir, args.params, args.overrides)
    log.info("wrote %s from %s %s", args.params, args.config_dir, " ".join(args.overrides))


#: Subcommands: name -> (function, help, aliases); the stages' from :data:`STAGES`, by stage name.
COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], None], str, tuple[str, ...]]] = {
    **{s.name: (_stage(s), s.help, s.aliases) for s in STAGES},
    "restore-runs": (
        _restore_runs,
        "recreate the runs that results/ cites (from results/**/runs.json.gz) in the MLflow store",
        (),
    ),
    "predict": (
        _predict,
        "score a CSV of readings with an MLflow model (p_slip, label per row)",
        (),
    ),
    "export-params": (
        _export_params,
        "compose conf/ (with overrides) and write params.yaml",
        (),
    ),
    "recipe-winner": (
        _recipe_winner,
        "print the best recipe of recipe-search summaries as Hydra overrides (train.lr=...)",
        (),
    ),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tactilegcn", description=__doc__.splitlines()[0])
    add_global_options(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (func, help_text, aliases) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, aliases=list(aliases))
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
            p.add_argument(
                "--calibrate",
                metavar="SESSION.csv",
                help="unlabeled grasps (at least 10 rows, the 72 reading columns) of the input's "
                "recording session: a per-session model standardises the input by their "
                "statistics (default: by the input's own rows)",
            )
            p.add_argument("-o", "--output", help="output CSV (default: stdout)")
        if name == "restore-runs":
            p.add_argument("--results", help="results folder (default: pipeline.results_dir)")
        if name == "recipe-winner":
            p.add_argument("dirs", nargs="+", help="summary folders (with trials.csv)")
            p.add_argument("--keys", nargs="+", help="recipe keys to print (default: all)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_command(args.command, lambda: args.func(args), args.verbose)


if __name__ == "__main__":
    sys.exit(main())
