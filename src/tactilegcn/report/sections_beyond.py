"""The report's "beyond the paper" section: baselines, object-grouped validation, test results.

Rendered from the baselines stage's runs (:class:`~tactilegcn.report.collect.BaselineResults`),
the frames built from them (:mod:`tactilegcn.report.frames`), the sensor's baseline drift
between recording sessions (:func:`tactilegcn.data.drift.baseline_drift`) and the per-grasp test
predictions, whose paired tests (:mod:`tactilegcn.report.verdicts`) decide what beats what.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tactilegcn.evaluation.classical import CLASSICAL
from tactilegcn.evaluation.stats import (
    format_p,
    paired_object_bootstrap,
    significant,
    spearman,
    verdict,
)
from tactilegcn.report.frames import REPORT_GROUPS, cross_orientation_frame
from tactilegcn.report.tables import to_markdown
from tactilegcn.report.verdicts import (
    PROTOCOLS,
    cross_orientation_sentence,
    graph_comparisons,
    graph_sentences,
    protocol_agreement,
    protocol_sentence,
)


def baselines_section(
    b: Any,
    frame: Any,
    drift: Mapping[str, float] | None = None,
    predictions: Any = None,
    seed: int = 0,
) -> list[str]:
    """ "Beyond the paper": does the graph help, and what generalizes to new objects.

    ``predictions``: the per-test-grasp predictions table (``results/baselines/
    test_predictions.csv``), None when the baselines stage wrote none; the paired tests of the
    GCN against its graph ablations need it.
    """
    lines = ["## Beyond the paper: baselines, object-grouped validation, honest test results", ""]
    if b is None:
        return lines + [
            "Not run in this checkout (`results/baselines/runs.json` is missing): "
            "`dvc repro baselines`.",
            "",
        ]
    cfg = b.details["config"]
    ours = frame[~frame["method"].str.startswith("paper")].set_index("method")
    lines += [
        "Every method sees the 72 readings of a grasp (index, middle, thumb: 24 electrodes each), "
        "the same folds and the same scaling options, fitted on training parts only "
        "(`baselines` stage, `tactilegcn.evaluation.baselines`; parent run "
        f"`{b.parent_run_id}`, one MLflow run per method, `tactilegcn.kind=baseline`). Each "
        "method is evaluated under every scaling ("
        + ", ".join(f"`{s}`" for s in cfg["scalings"])
        + "): a classical method's hyper-parameters per scaling by "
        f"{cfg['train_folds']}-fold **object-grouped** CV on the training objects (seed "
        f"{cfg['selection_seed']}, folds no number below uses), then its leave-one-session-out "
        "CV (`cv_session`) and its test accuracy (the table *Every method under every scaling* "
        "above); the GCNs keep the profile's recipe and epochs and score their final epoch. "
        "The scaling reported here is the one with the best `cv_session` (never the test "
        "sets). With it fixed: mean "
        f"accuracy over {cfg['rounds']} x {cfg['train_folds']} random folds (the sweeps' first "
        "round) and object-grouped folds, and one model trained on all training grasps scored "
        "on the test sets (10 objects never seen in training); a GCN's test model is the "
        f"ensemble (mean probability) of {cfg['seeds']} models, one per seed. The test "
        f"sets influenced nothing. 95 % intervals: percentile bootstrap ({cfg['bootstrap']} "
        + (
            "resamples) over test objects within each orientation (n = 10 objects per orientation)."
            # the per-grasp predictions come from the same baselines run as the object intervals
            if predictions is not None
            else "resamples) as logged by these runs, which predate the object bootstrap "
            "(they resample test grasps, too narrow: rerun the baselines stage)."
        ),
        "",
        "![baselines](figures/baselines.png)",
        "",
        to_markdown(frame),
        "The paper's `test_all` is the mean of its three orientations weighted by their sizes; its "
        "test accuracies likely take the best epoch on the test set (the paper does not say; "
        "the authors' code logs the maximum test accuracy over epochs). Per test set with "
        "precision, recall and F1: [tables/baselines_test.md](tables/baselines_test.md).",
        "",
    ]
    reading = []
    names = {
        "gcn": "the hand-made graph",
        "gcn_no_edges": "no edges (each node its own electrode)",
        "gcn_complete": "the complete graph (k = 23)",
    }
    ablations = [m for m in ("gcn_no_edges", "gcn_complete") if m in ours.index]
    if "gcn" in ours.index and ablations:
        shown = ["gcn", *ablations]
        reading.append(
            "**Does the graph help?** The GCN on "
            + ", ".join(names[m] for m in shown)
            + ": grouped CV "
            + " / ".join(f"{ours.loc[m, 'cv_grouped']:.3f}" for m in shown)
            + ", test "
            + " / ".join(f"{ours.loc[m, 'test_all']:.3f}" for m in shown)
            + "."
        )
        n_boot = int(cfg["bootstrap"])
        reading += graph_sentences(
            graph_comparisons(predictions, n_boot, seed), predictions is not None
        )
    classical = [m for m in ours.index if m in CLASSICAL]
    session = {m: b.metrics[m].get("cv_session") for m in ours.index}
    if classical and "gcn" in ours.index and all(v is not None for v in session.values()):
        pick = max(classical, key=lambda m: session[m])
        p, g = ours.loc[pick], ours.loc["gcn"]
        text = (
            "**GCN against classical models.** By leave-one-session-out CV (the choice one can "
            f"make without the test, and the protocol that sees the session shift) the top "
            f"classical model is `{pick}` ({session[pick]:.3f}; test {p['test_all']:.3f}); the "
            f"GCN has {session['gcn']:.3f} and test {g['test_all']:.3f}."
        )
        if predictions is not None and f"pred:{pick}" in predictions:
            y = predictions["slipped"].to_numpy()
            boot = paired_object_bootstrap(
                y, predictions["pred:gcn"].to_numpy(), predictions[f"pred:{pick}"].to_numpy(),
                predictions["object"].to_numpy(), predictions["orientation"].to_numpy(),
                int(cfg["bootstrap"]), seed,
            )  # fmt: skip
            text += " On the same test grasps: " + verdict(
                boot["p"], boot["diff"], "the GCN", f"`{pick}`", "paired object bootstrap",
                f"{boot['n_objects']} objects, {boot['n']} grasps", floor=1 / boot["n_boot"],
            )  # fmt: skip
        reading.append(text)
    gap_rg = (ours["cv_random"] - ours["cv_grouped"]).mean()
    gap_gt = (ours["cv_grouped"] - ours["test_all"]).mean()
    reading.append(
        "**What costs generalization.** Random folds put grasps of one object on both sides: "
        f"they score {gap_rg:.3f} higher than object-grouped folds on average over the methods. "
        f"The test sets cost another {gap_gt:.3f}: they are new objects, and they were "
        "recorded in other sessions, whose sensor baseline differs"
        + (
            " (the mean reading of a test file differs from its training file's by up to "
            + ", ".join(f"{v:.0f}" for v in drift.values())
            + " counts for the index, middle and thumb finger)"
            if drift
            else ""
        )
        + ", which no selection on the training objects sees. Per-grasp standardisation, "
        "which removes each grasp's baseline, is the scaling the grouped CV chose for "
        + (
            ", ".join(f"`{m}`" for m in ours.index if ours.loc[m, "scaling"] == "per_grasp")
            or "no method"
        )
        + "."
    )
    per_method = {
        m: {p: float(ours.loc[m, p]) for p in (*PROTOCOLS, "test_all") if p in ours.columns}
        for m in ours.index
    }
    for m in ours.index:  # session CV is logged by the runs, not in the frame
        if b.metrics[m].get("cv_session") is not None:
            per_method[m]["cv_session"] = float(b.metrics[m]["cv_session"])
    agreement = protocol_agreement(per_method)
    reading.append(protocol_sentence(agreement))
    # across every (method, scaling) pair the baselines evaluated: session CV against the test
    pairs = {
        f"{m} {s}": {
            "cv_session": b.metrics[m][f"scaling/{s}/cv_session"],
            "test_all": b.metrics[m][f"scaling/{s}/test/all/acc"],
        }
        for m in ours.index
        for s in cfg["scalings"]
        if f"scaling/{s}/cv_session" in b.metrics[m]
    }
    if len(pairs) >= 3:
        res = spearman(
            [v["cv_session"] for v in pairs.values()], [v["test_all"] for v in pairs.values()]
        )
        reading.append(
            "**Across every method and scaling** (the table *Every method under every scaling*): "
            f"`cv_session` against `test_all`, Spearman rho = {res['rho']:.2f}, n = {res['n']} "
            f"(method, scaling) pairs, {format_p(res['p'])}: leave-one-session-out CV "
            + (
                "ranks the recipes as the test does."
                if significant(res["p"]) and res["rho"] > 0
                else "cannot rank the recipes for the test."
            )
        )
    gcn = b.details["methods"].get("gcn")
    if gcn is not None and gcn.get("test_per_model"):
        per = gcn["test_per_model"]["all"]
        reading.append(
            f"**Ensemble against single models.** The GCN's {len(per)} seed models alone: test "
            + ", ".join(f"{a:.3f}" for a in per)
            + f"; their ensemble {gcn['test']['all']['acc']:.3f}."
        )
    lines += [f"- {r}" for r in reading] + [""]
    if len(agreement):
        lines += [
            "Rank agreement of each validation protocol with `test_all` across methods "
            "(Spearman; n: methods):",
            "",
            to_markdown(agreement),
        ]
    cross = cross_orientation_frame(b)
    if len(cross):
        lines += [
            "**Across orientations**: trained on the training grasps of the other two "
            "orientations, tested on the held-out orientation's test grasps (the last column: "
            "trained on all three, all test grasps).",
            "",
            to_markdown(cross),
            cross_orientation_sentence(
                cross,
                {
                    m: {o: b.metrics[m][f"test/{o}/acc"] for o in REPORT_GROUPS if o != "all"}
                    for m in b.run_ids
                },
            ),
            "",
        ]
    show = [m for m in ("gcn",) if m in b.details["methods"]]
    if classical:
        show.append(max(classical, key=lambda m: ours.loc[m, "cv_grouped"]))
    lines += [
        "Confusion matrices on all test grasps (rows: true stable, slip; columns: "
        "predicted stable, slip):",
        "",
    ]
    for method in show:
        cm = b.details["methods"][method]["test"]["all"]["confusion"]
        lines.append(f"- `{method}`: {cm}")
    lines.append("")
    return lines
