"""Section "Baselines and model families": every method of the baselines stage on the same folds
and test grasps, the graph ablations, the model families against the GCN, and GIN against the
GCN over k (is the fall with k GCN's over-smoothing?).

Test-set comparisons: the paired bootstrap over the 10 physical test objects (primary; McNemar
on the grasps where a per-grasp test is wanted), Holm within each family of comparisons, and
the two one-sided tests at ``pipeline.statistics.equivalence_margin`` before anything is
called equivalent. Comparisons on the CV folds: the overlap-corrected resampled t-test.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.evaluation.comparison import Comparison, from_bootstrap, from_corrected_t, holm
from tactilegcn.evaluation.repeated import corrected_t
from tactilegcn.evaluation.stats import paired_object_bootstrap
from tactilegcn.report import paper
from tactilegcn.report.figures_baselines import baseline_rows, plot_baselines
from tactilegcn.report.figures_common import pyplot, save_png
from tactilegcn.report.frames import baselines_frame, baselines_test_frame
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "Baselines and model families"
REFERENCE = "gcn"  # the paper's GCN on the hand-made graph (the baselines stage's row)
ABLATIONS = {"gcn_no_edges": "the GCN without edges", "gcn_complete": "the GCN on k = 23"}


def compare(
    predictions: pd.DataFrame,
    a: str,
    b: str,
    inp: ReportInputs,
    names: Mapping[str, str] | None = None,
) -> Comparison:
    """Method ``a`` against ``b`` on the same test grasps (paired object bootstrap, TOST)."""
    names = names or {}
    s = inp.settings
    res = paired_object_bootstrap(
        predictions["slipped"].to_numpy(),
        predictions[f"pred:{a}"].to_numpy(),
        predictions[f"pred:{b}"].to_numpy(),
        predictions["object"].to_numpy(),
        s.n_boot,
        s.seed,
        margin=s.margin,
    )
    return from_bootstrap(res, names.get(a, f"`{a}`"), names.get(b, f"`{b}`"))


def summary_of(comps: Sequence[Comparison], family: str, against: bool = False) -> str:
    """How a family's comparisons came out, after Holm: who is higher, lower, equivalent. A
    family of one model against many (``against``: the same ``a`` in every comparison) names
    each ``b`` instead: what ``a`` is higher than, lower than, equivalent to."""
    out = []
    for word in ("higher", "lower", "equivalent"):
        hit = [c.b if against else c.a for c in comps if c.verdict == word]
        if hit:
            label = f"{word} {'to' if word == 'equivalent' else 'than'}" if against else word
            out.append(f"{label}: {', '.join(hit)}")
    rest = [c.b if against else c.a for c in comps if c.verdict == "no significant difference"]
    if rest:
        out.append(f"no significant difference (and not shown equivalent): {', '.join(rest)}")
    return f"{family}: " + "; ".join(out)


def family_finding(fam: Sequence[Comparison], margin: float) -> str:
    """What the families against the GCN say, by their verdicts (after Holm)."""
    apart = [
        f"{c.a} ({c.verdict}, Δ {c.diff:+.3f})" for c in fam if c.verdict in ("higher", "lower")
    ]
    same = [c.a for c in fam if c.verdict == "equivalent"]
    half = np.mean([(c.ci95[1] - c.ci95[0]) / 2 for c in fam])
    head = (
        f"Against the paper's GCN on the test, {'; '.join(apart)}"
        if apart
        else "No graph family differs significantly from the paper's GCN on the test"
    )
    tail = (
        f"equivalent within ±{margin:g}: {', '.join(same)}"
        if same
        else f"none is shown equivalent within ±{margin:g}: the intervals (about "
        f"±{half:.2f}) are too wide to say the network does not matter"
    )
    return f"{head} ({len(fam)} families, paired object bootstrap, Holm); {tail}."


def champion_against(pred: pd.DataFrame, inp: ReportInputs, methods: Sequence[str]):
    """The champion against every method of the baselines stage on the same test grasps."""
    gen = inp.gen_predictions
    if gen is None or not (gen["slipped"].to_numpy() == pred["slipped"].to_numpy()).all():
        return []
    both = pred.assign(**{"pred:champion": gen["pred"].to_numpy()})
    return holm(
        [compare(both, "champion", m, inp, {"champion": "the champion"}) for m in methods],
        family="the champion against every method",
    )


def gin_over_k(inp: ReportInputs) -> list[str]:
    """GIN's k sweep against the GCN's, fold-model by fold-model (the same folds)."""
    gcn = {int(p["k"]): p for p in inp.points("sweep_connectivity") if p.get("fold_final")}
    gin = {int(p["k"]): p for p in inp.points("sweep_gin_connectivity") if p.get("fold_final")}
    ks = sorted(set(gcn) & set(gin))
    if len(ks) < 2:
        return []
    share = float(np.mean([p["test_share"] for p in gcn.values() if p.get("test_share")]))
    lo, hi = ks[0], ks[-1]
    drop = {
        n: np.subtract(p[hi]["fold_final"], p[lo]["fold_final"])
        for n, p in (("gcn", gcn), ("gin", gin))
    }
    did = from_corrected_t(
        corrected_t(drop["gin"], drop["gcn"], share, inp.settings.margin),
        f"GIN's change from k = {lo} to {hi}",
        "the GCN's",
        "fold-models",
    )
    at_k = holm(
        [
            from_corrected_t(
                corrected_t(gin[k]["fold_final"], gcn[k]["fold_final"], share),
                f"GIN at k = {k}",
                f"the GCN at k = {k}",
                "fold-models",
            )
            for k in ks
        ],
        family="GIN vs GCN per k",
    )
    rows = pd.DataFrame(
        {
            "k": ks,
            "gcn": [np.mean(gcn[k]["fold_final"]) for k in ks],
            "gin": [np.mean(gin[k]["fold_final"]) for k in ks],
            "gin_minus_gcn": [c.diff for c in at_k],
            "holm_p": [c.p_holm for c in at_k],
        }
    )
    write_table(rows, inp.tables / "gin_vs_gcn_k")
    plot_gin_vs_gcn(rows, gcn, gin, inp.figures / "gin_vs_gcn_k.png")
    g_drop, i_drop = float(drop["gcn"].mean()), float(drop["gin"].mean())
    gin_fall = corrected_t(gin[hi]["fold_final"], gin[lo]["fold_final"], share)
    if gin_fall["p"] < 0.05 and gin_fall["diff"] < 0 and did.verdict not in ("higher", "lower"):
        head = (
            "the fall with k is not the GCN's averaging (over-smoothing): GIN, which does "
            "not average, falls as the GCN does"
        )
    elif did.verdict == "higher":
        head = "GIN falls significantly less than the GCN with k: part of the fall is averaging"
    else:
        head = f"GIN's change with k against the GCN's: {did.verdict}"
    lines = [
        "**Over-smoothing?** At k = 23 the GCN's first layer gives every node the mean of all "
        "24 electrodes. GIN (sum of neighbours plus (1 + ε) times the node, then an MLP) does "
        "not average, so if the fall with k were over-smoothing, GIN would not fall. Both at "
        f"depth 5, the laptop profile, the same folds (sweep runs: GCN "
        f"{inp.link(inp.sweep_parent('sweep_connectivity'))}, GIN "
        f"{inp.link(inp.sweep_parent('sweep_gin_connectivity'))}): from k = {lo} to {hi} the GCN "
        f"changes by {g_drop:+.3f}, GIN by {i_drop:+.3f} (GIN's fall: corrected resampled t, "
        f"p = {gin_fall['p']:.1e}). **Verdict:** {head} (difference of the falls: "
        f"{did.numbers()}). Per k: [tables/gin_vs_gcn_k.md](tables/gin_vs_gcn_k.md).",
        "",
        "![GIN against GCN over k](figures/gin_vs_gcn_k.png)",
        "",
    ]
    return lines


def plot_gin_vs_gcn(
    rows: pd.DataFrame, gcn: Mapping[int, Any], gin: Mapping[int, Any], path: Any
) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    for name, points, color in (("GCN", gcn, "tab:blue"), ("GIN", gin, "tab:orange")):
        sd = [np.std(points[k]["fold_final"], ddof=1) for k in rows["k"]]
        ax.errorbar(
            rows["k"],
            rows[name.lower()],
            yerr=sd,
            marker="o",
            capsize=3,
            color=color,
            label=f"{name} (bars: SD over fold-models)",
        )
    ax.set_xlabel("Connectivity [k nearest neighbours; 0 = hand-made graph]")
    ax.set_ylabel("Validation accuracy, final epoch")
    ax.set_title("GIN against the GCN over k (laptop profile)")
    ax.set_xticks(list(rows["k"]))
    ax.grid(alpha=0.3)
    ax.legend()
    save_png(fig, path)


def _write_baselines(inp: ReportInputs, b: Any) -> pd.DataFrame:
    """Write the baselines tables and figure; the baselines frame (the paper's row last)."""
    frame = baselines_frame(b)
    write_table(frame, inp.tables / "baselines")
    write_table(baselines_test_frame(b), inp.tables / "baselines_test")
    paper_row = frame.iloc[-1]
    plot_baselines(
        baseline_rows(b),
        inp.figures / "baselines.png",
        paper_cv=paper.BEST_VALIDATION_ACC,
        paper_test=float(paper_row["test_all"]),
    )
    return frame


def _intro(inp: ReportInputs, b: Any) -> list[str]:
    """What every method sees and how it is chosen, and the baselines figure."""
    cfg = b.details["config"]
    return [
        f"Every method sees the 72 readings of a grasp, the same folds and test grasps "
        f"(the `baselines` stage, parent run {inp.link(b.parent_run_id)}). Classical models "
        f"choose their hyper-parameters by object-grouped CV on the training objects (seed "
        f"{cfg['selection_seed']}, folds no reported number uses); every method its scaling by "
        "session CV (never the test). The networks train with the profile's recipe and "
        f"epochs, their test model the ensemble of {cfg['seeds']} seeds. The families "
        "(`conf/model/<name>.yaml`) keep the GCN's depth, widths and head; the tactile-image "
        "CNN reads each finger as a 12 × 11 image. All per-session scalings are transductive "
        "(*The session shift*). Table: [tables/baselines.md](tables/baselines.md) and the "
        "appendix.",
        "",
        "![baselines](figures/baselines.png)",
        "",
    ]


def _champion_finding(
    champ: Sequence[Comparison],
    against_best: Comparison,
    best: str,
    best_acc: float,
    margin: float,
) -> Finding:
    """Whether any method beats the champion on the test, and which are equivalent to it."""
    beats = [c.b for c in champ if c.verdict == "lower"]
    same = [c.b for c in champ if c.verdict == "equivalent"]
    head = (
        f"{', '.join(beats)} beat the champion significantly on the test"
        if beats
        else "No method is significantly better than the champion on the test"
    )
    return Finding(
        f"{head} ({len(champ)} methods, paired object bootstrap, Holm): `{best}` "
        f"({best_acc:.3f}) is numerically best, "
        f"{-against_best.diff:+.3f} over the champion; "
        + (
            f"equivalent within ±{margin:g}: {', '.join(same)}."
            if same
            else f"none is shown equivalent within ±{margin:g}."
        ),
        TITLE,
    )


def _appendix(frame: pd.DataFrame) -> list[str]:
    """The appendix: every method's test accuracy, a link to the per-file table."""
    return [
        "### Every method of the baselines stage",
        "",
        "Test accuracy with its 95 % interval (bootstrap over the 10 physical objects); the "
        "paper's row: its test table weighted by file size.",
        "",
        to_markdown(frame),
        "Per test file, with precision, recall and F1: [tables/baselines_test.md]"
        "(tables/baselines_test.md).",
        "",
    ]


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    b, pred = inp.baselines, inp.base_predictions
    if b is None or pred is None:
        return Section(
            TITLE, lines + pending("the baselines stage has not run", "`dvc repro baselines`")
        )
    frame = _write_baselines(inp, b)
    methods = list(b.run_ids)
    families = [m for m in methods if m in inp.params.get("models", {})]
    graph = holm(
        [
            compare(pred, REFERENCE, a, inp, {REFERENCE: "the GCN", **ABLATIONS})
            for a in ABLATIONS
            if a in methods
        ],
        family="the graph ablations",
    )
    fam = holm(
        [compare(pred, m, REFERENCE, inp, {REFERENCE: "the GCN"}) for m in families],
        family="the families against the GCN",
    )
    ours = frame[~frame["method"].str.startswith("paper")].set_index("method")
    best = ours["test_all"].idxmax()
    champ = champion_against(pred, inp, methods)
    lines += _intro(inp, b)
    lines += [
        f"- **Numerically best on the test:** `{best}` ({ours.loc[best, 'test_all']:.3f}); "
        f"the GCN {ours.loc[REFERENCE, 'test_all']:.3f}.",
        "- **Does the graph help?** " + "; ".join(c.sentence() for c in graph) + ".",
        f"- **Model families** ({summary_of(fam, 'against the GCN, Holm over ' + str(len(fam)))}). "
        f"Largest difference: {max(fam, key=lambda c: abs(c.diff)).sentence()}.",
    ]
    against_best = next((c for c in champ if c.b == f"`{best}`"), None)
    if against_best is not None:
        family = summary_of(champ, f"the champion, Holm over {len(champ)}", against=True)
        lines.append(
            f"- **The champion against every method** ({family}). Against the best, "
            f"{against_best.sentence()}."
        )
    lines.append("")
    lines += gin_over_k(inp)
    findings = [Finding(family_finding(fam, inp.settings.margin), TITLE)]
    if against_best is not None:
        best_acc = ours.loc[best, "test_all"]
        margin = inp.settings.margin
        findings.append(_champion_finding(champ, against_best, best, best_acc, margin))
    return Section(TITLE, lines, findings=findings, appendix=_appendix(frame))
