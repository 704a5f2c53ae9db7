"""tactilegcn: the pipeline's stages and the tools around them, one subcommand each.

The stage subcommands (named as the stages of ``dvc.yaml``) run the same functions as
``dvc.yaml``'s ``python -m pipeline.<stage>`` on ``params.yaml`` (the composed configuration
that DVC tracks). Each subcommand's implementation is imported only when it runs (inside its
function here), so ``tactilegcn --help`` and ``tactilegcn download`` never load torch, mlflow or
pandas. A failure prints one clear message and exits non-zero
(:func:`tactilegcn.runner.run_command`).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import logging
import sys
import textwrap
from collections.abc import Callable, Sequence

from tactilegcn.config.compose import write_params
from tactilegcn.config.views import ConfigError, load_params, tracking_config
from tactilegcn.runner import add_global_options, flush_denormals_if_torch, run_command
from tactilegcn.stages import STAGES, Stage

log = logging.getLogger("tactilegcn")

#: the model predict and calibrate read by default (tactilegcn.tracking.serving.CHAMPION_URI,
#: which a test ties to this; not imported here: serving loads mlflow)
DEFAULT_MODEL = "models:/tactilegcn-stability@champion"
#: the port the project serves a model on (`mlflow models serve -p`): MLflow's UI and tracking
#: server take 5000 (`mlflow ui`), so a model served beside them needs another one
SERVING_PORT = 5001
#: training.scaling.MIN_SESSION_GRASPS, a model's minimum where it saved none (a test ties
#: them; not imported here: scaling loads torch)
DEFAULT_MINIMUM = 10
#: where a per-session model's minimum number of calibration grasps comes from
MINIMUM_WHERE = (
    "min_calibration, saved in the model by the stage that trained it; a registered version's "
    "calibration tag in MLflow's model registry states it; a model saved before minimums "
    f"existed: {DEFAULT_MINIMUM}"
)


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


def _calibrate(args: argparse.Namespace) -> None:
    from tactilegcn.tracking.predict import calibrate_csv  # lazy: pandas, torch only to calibrate

    rows = calibrate_csv(args.session, args.output, args.model, args.params)
    log.info("calibrate: %s: %d grasps to %s", args.session, rows, args.output or "stdout")


def _restore_runs(args: argparse.Namespace) -> None:
    # lazy: mlflow only to restore
    from tactilegcn.experiments.sweep_parent import fill_parent
    from tactilegcn.tracking.restore import restore_results

    params = load_params(args.params)
    results_dir = args.results or str(params["pipeline"]["results_dir"])
    restore_results(results_dir, tracking_config(params["tracking"]), fill_parent)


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
    "calibrate": (
        _calibrate,
        "a recording session's calibration (session_mean, session_std) as a serving request's "
        "params, from its unlabeled grasps",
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


PREDICT_DESCRIPTION = (
    "Score a CSV of grasps with an MLflow model: the slip probability and the label of each row.",
    "Store: a models:/ or runs:/ URI is looked up in the MLflow store that MLFLOW_TRACKING_URI "
    "names, else in tracking.uri of the --params file (params.yaml's: sqlite:///mlflow.db, the "
    "current folder's mlflow.db).",
    "Reads the 72 reading columns ff_biotac_1..ff_biotac_24, mf_biotac_1..mf_biotac_24, "
    "th_biotac_1..th_biotac_24 (integers in 0..4095; a bad cell stops it with its row and "
    "column, before anything is written); other columns (object, slipped, ...) are kept.",
    "Writes the input's columns plus p_slip (the probability of a slip) and label (1 = slip, "
    "0 = stable: p_slip > 0.5); with a slipped column it also logs the accuracy.",
    "Calibration: a model trained with a per-session scaling (per_session, "
    "per_session_grasp and their _robust twins) standardises each recording session by the "
    "statistics of that session's unlabeled grasps, at least the model's own minimum number "
    f"({MINIMUM_WHERE}): --calibrate SESSION.csv gives them, else the input is taken as one "
    "session and must hold that many rows; too few are refused with the minimum named. Models "
    "of the other scalings ignore --calibrate. "
    "tactilegcn calibrate SESSION.csv writes a session's calibration as the params of a "
    "serving request (mlflow models serve refuses a per-session model's request without them).",
)

CALIBRATE_DESCRIPTION = (
    "Write a recording session's calibration for a per-session model (scaling per_session, "
    'per_session_grasp and their _robust twins): the JSON object {"session_mean": [...], '
    '"session_std": [...]}, 72 values each in the reading columns\' order, and '
    '"session_grasps" (their number of grasps, which the model checks against its minimum), '
    "ready to be the params of an MLflow serving request (mlflow models serve -m URI -p "
    f"{SERVING_PORT}: POST http://127.0.0.1:{SERVING_PORT}/invocations with dataframe_split "
    f"and params; port {SERVING_PORT}, since mlflow ui takes 5000).",
    f"The model: --model URI, else the registered champion {DEFAULT_MODEL} (looked up as "
    "predict looks it up: in the MLflow store of MLFLOW_TRACKING_URI, else of tracking.uri of "
    "the --params file); a log line names it. Its statistic (mean and SD, or median and MAD "
    "scale for the _robust scalings) and its minimum number of grasps "
    f"({MINIMUM_WHERE}) make the calibration.",
    "Reads the 72 reading columns of the session's unlabeled grasps (at least the model's "
    "minimum number of rows; a bad cell stops it with its row and column, before anything is "
    "written); other columns (object, slipped, ...) are ignored.",
)


def _description(paragraphs: Sequence[str]) -> str:
    """Paragraphs filled to the terminal's usual width (the formatter keeps them apart)."""
    return "\n\n".join(textwrap.fill(p, 78, break_on_hyphens=False) for p in paragraphs)


def _stage_description(stage: Stage) -> str:
    aliases = f" (also called {', '.join(stage.aliases)})" if stage.aliases else ""
    return _description(
        (
            f"{stage.help[0].upper()}{stage.help[1:]}.",
            f"The DVC stage {stage.name}{aliases}: runs what python -m {stage.entry} runs, on "
            "the --params file (default params.yaml).",
        )
    )


def _version() -> str:
    try:
        return importlib.metadata.version("tactilegcn")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree, not installed
        return "unknown (not installed)"


def _global_options_after(p: argparse.ArgumentParser) -> None:
    """The global options (:func:`~tactilegcn.runner.add_global_options`) on a subcommand's
    parser too: with no default there, an option left out keeps the main parser's value."""
    p.add_argument("--params", default=argparse.SUPPRESS, help="params file (default: params.yaml)")
    p.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging"
    )


def _add_arguments(name: str, p: argparse.ArgumentParser) -> None:
    """The subcommand's own arguments."""
    if name == "export-params":
        p.add_argument("--config-dir", default="conf", help="Hydra config folder")
        p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. train=ci")
    if name == "predict":
        p.add_argument(
            "--model",
            default=DEFAULT_MODEL,
            help="MLflow model URI (default: %(default)s)",
        )
        p.add_argument("input", help="CSV with the 72 reading columns, or - for stdin")
        p.add_argument(
            "--calibrate",
            metavar="SESSION.csv",
            help="unlabeled grasps (the 72 reading columns; at least the model's minimum "
            "number of rows) of the input's recording session: a per-session model "
            "standardises the input by their statistics (default: by the input's own rows)",
        )
        p.add_argument("-o", "--output", help="output CSV (default: stdout)")
    if name == "calibrate":
        p.add_argument(
            "session",
            metavar="SESSION.csv",
            help="unlabeled grasps of one recording session (the 72 reading columns), or - for "
            "stdin",
        )
        p.add_argument("-o", "--output", help="output JSON (default: stdout)")
        p.add_argument(
            "--model",
            metavar="URI",
            help="the per-session MLflow model the calibration is for (read as predict reads "
            "it): its statistic and its minimum number of grasps (default: the registered "
            f"champion, {DEFAULT_MODEL})",
        )
    if name == "restore-runs":
        p.add_argument("--results", help="results folder (default: pipeline.results_dir)")
    if name == "recipe-winner":
        p.add_argument("dirs", nargs="+", help="summary folders (with trials.csv)")
        p.add_argument("--keys", nargs="+", help="recipe keys to print (default: all)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tactilegcn",
        description=__doc__.splitlines()[0],
        epilog="--params and -v go before or after the subcommand; "
        "tactilegcn COMMAND --help describes one.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    add_global_options(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    stages = {s.name: s for s in STAGES}
    for name, (func, help_text, aliases) in COMMANDS.items():
        if name in stages:
            description = _stage_description(stages[name])
        elif name == "predict":
            description = _description(PREDICT_DESCRIPTION)
        elif name == "calibrate":
            description = _description(CALIBRATE_DESCRIPTION)
        else:
            description = _description((f"{help_text[0].upper()}{help_text[1:]}.",))
        p = sub.add_parser(
            name,
            help=help_text,
            aliases=list(aliases),
            description=description,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        _global_options_after(p)
        p.set_defaults(func=func)
        _add_arguments(name, p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_command(args.command, lambda: args.func(args), args.verbose)


if __name__ == "__main__":
    sys.exit(main())
