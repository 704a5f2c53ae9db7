"""The report's sections and their helpers on small hand-made inputs with known answers."""

from __future__ import annotations

import dataclasses
import json
import subprocess

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from tactilegcn.evaluation.sweep_analysis import analyse_sweep
from tactilegcn.report.frozen import BudgetResults
from tactilegcn.report.provenance import provenance, run_link
from tactilegcn.report.section import anchor
from tactilegcn.report.sections.connectivity import rise_steps, rises, shape_line, steps_text
from tactilegcn.report.sections.depth import budget_lines, peak_verdict
from tactilegcn.report.sections.differences import lr01_glorot_collapses
from tactilegcn.report.sections.epoch_selection import is_current
from tactilegcn.report.sections.models import summary_of
from tactilegcn.report.sections.protocol import headline_verdict, rounds_of
from tactilegcn.report.sections.test_use import champion_history
from tactilegcn.report.sections.validation import bias_table
from tactilegcn.report.sweep_data import (
    Sweep,
    against_text,
    budget_sweep,
    format_tail_p,
    laptop_sweep,
)
from tactilegcn.report.test_history import scoring_history

NOISE = np.array([0.010, -0.020, 0.015, -0.005, 0.0, 0.020, -0.010, 0.005, -0.015, 0.010])


def peaked_table():
    """10 fold-models x depths 1, 5, 9: depth 5 above depth 1 by 0.05 on every fold-model
    (give or take 0.002), depth 9 equal to depth 5 up to noise of SD 0.002."""
    base = 0.85 + NOISE
    jitter = np.array([0.001, -0.002, 0.002, 0.0, -0.001, 0.001, 0.002, -0.002, 0.0, -0.001])
    return np.column_stack([base - 0.05 + jitter, base, base + jitter[::-1]])


def test_sweep_analysis_pairs_fold_models_and_corrects_for_the_family():
    table = peaked_table()
    a = analyse_sweep(table, [1, 5, 9], "depth", 5, test_share=0.25)
    ref = st.friedmanchisquare(*table.T)
    assert a.friedman["chi2"] == pytest.approx(ref.statistic)
    assert a.friedman["p"] == pytest.approx(ref.pvalue)
    assert [c.a for c in a.against] == ["depth = 1", "depth = 9"]
    # by hand: the corrected t of depth 1 - depth 5, then Holm over the two comparisons
    d = table[:, 0] - table[:, 1]
    t = d.mean() / np.sqrt(d.var(ddof=1) * (1 / 10 + 0.25))
    p1 = 2 * st.t.sf(abs(t), 9)
    assert a.against[0].p == pytest.approx(p1)
    p9 = a.against[1].p
    assert p1 < p9  # Holm by hand: the smaller p times 2, the larger times 1 (monotone)
    assert a.against[0].p_holm == pytest.approx(2 * p1)
    assert a.against[1].p_holm == pytest.approx(max(2 * p1, p9))
    assert a.lower() == [1] and a.higher() == [] and a.not_different() == [9]
    assert peak_verdict(a) == "not reproduced: no peak at 5; lower at 1"
    clear = analyse_sweep(table[:, :2], [1, 5], "depth", 5, test_share=0.25)
    assert peak_verdict(clear) == "reproduced: every other depth is lower"
    assert clear.friedman is None  # two configurations: the pairwise test is the test
    with pytest.raises(ValueError, match="reference"):
        analyse_sweep(table, [1, 5, 9], "depth", 4, test_share=0.25)


def test_sweep_equivalence_is_holm_corrected_over_the_family():
    """Depth 1 = depth 5 up to SD 0.001 (equivalent), depth 7 0.05 below (lower), depth 9 equal
    in mean but spread so that its raw TOST p is 0.03: below 0.05 alone, 0.06 after Holm."""
    ref = 0.85 + NOISE
    z = NOISE - NOISE.mean()
    share, margin = 0.25, 0.02
    scale = margin / (st.t.isf(0.03, 9) * z.std(ddof=1) * np.sqrt(1 / 10 + share))
    tiny = 0.1 * z[::-1]
    table = np.column_stack([ref + tiny, ref, ref - 0.05 + tiny, ref + scale * z])
    a = analyse_sweep(table, [1, 5, 7, 9], "depth", 5, test_share=share, margin=margin)

    def tost(d):  # by hand: the larger of the two one-sided corrected-t p
        se = np.sqrt(d.var(ddof=1) * (1 / 10 + share))
        return max(st.t.sf((d.mean() + margin) / se, 9), st.t.sf((margin - d.mean()) / se, 9))

    raw = [tost(table[:, j] - ref) for j in (0, 2, 3)]
    assert [c.p_equivalence for c in a.against] == pytest.approx(raw)
    assert raw[2] == pytest.approx(0.03)
    # Holm by hand over the three TOST p: depth 1's times 3, depth 9's times 2, depth 7's times 1
    assert raw[0] < raw[2] < raw[1]
    assert a.equivalence_holm == pytest.approx(
        [3 * raw[0], max(3 * raw[0], 2 * raw[2], raw[1]), max(3 * raw[0], 2 * raw[2])]
    )
    assert a.lower() == [7] and a.equivalent() == [1] and a.not_shown_equivalent() == [9]
    assert peak_verdict(a) == (
        "not reproduced: no peak at 5; lower at 7; depth 1 equivalent to it within ±0.02"
    )
    assert against_text(a) == (
        "against depth = 5 (corrected resampled t and TOST at ±0.02, Holm over 3): lower at "
        "depth 7; higher at none; equivalent to depth = 5 within ±0.02 at depth 1; not shown "
        "equivalent at depth 9"
    )
    plain = analyse_sweep(table, [1, 5, 7, 9], "depth", 5, test_share=share)
    assert plain.equivalent() == [] and plain.equivalence_holm is None
    assert against_text(plain).endswith(
        "lower at depth 7; higher at none; no significant difference at 1, 9"
    )


def test_laptop_sweep_pairs_fold_models_in_order():
    points = [
        {
            "depth": d,
            "acc_best_epoch": 0.9,
            "acc_final": 0.88,
            "collapsed": 0,
            "members": 10,
            "fold_final": list(0.88 + NOISE + 0.01 * d),
            "fold_best": list(0.9 + NOISE),
            "test_share": 0.25,
        }
        for d in (3, 1, 2)
    ]
    train = {"rounds": 2, "folds": 5, "epochs": 64, "profile": "laptop"}
    sweep = laptop_sweep(points, "depth", train)
    assert list(sweep.points["x"]) == [1, 2, 3]  # sorted, and the table's columns with them
    np.testing.assert_allclose(sweep.table[:, 0], 0.88 + NOISE + 0.01)
    assert sweep.points["sd_final"].iloc[0] == pytest.approx(np.std(NOISE, ddof=1))
    assert sweep.test_share == 0.25 and sweep.label.startswith("laptop budget (2 x 5 folds")
    unpaired = laptop_sweep([{**points[0], "fold_final": []}, points[1]], "depth", train)
    assert unpaired.table is None


def budget(points_done):
    rows, folds = [], []
    for depth in (1, 2, 5):
        done = depth in points_done
        rows.append(
            {
                "point": f"depth{depth}-k0",
                "figure": "depth",
                "depth": depth,
                "k": 0,
                "status": "done" if done else "pending",
                "acc_best_epoch": 0.9,
                "acc_best_epoch_lo": 0.89,
                "acc_best_epoch_hi": 0.91,
                "acc_final": 0.88,
                "acc_final_lo": 0.87,
                "acc_final_hi": 0.89,
                "best_epoch_mean": 200.0,
                "collapsed": 0,
                "members": 4,
                "rounds": 2,
                "wall_s": 60.0,
                "device": "cpu (2 cores)",
            }
        )
        if done:
            for r in range(2):
                for f in range(2):
                    folds.append(
                        {
                            "point": f"depth{depth}-k0",
                            "depth": depth,
                            "k": 0,
                            "round": r,
                            "fold": f,
                            "acc_final": 0.8 + 0.01 * depth + f,
                            "n_train": 300,
                            "n_val": 100,
                        }
                    )
    return BudgetResults(pd.DataFrame(rows), pd.DataFrame(folds))


def test_budget_sweep_tests_only_a_complete_figure():
    partial = budget_sweep(budget({1, 5}), "depth")
    assert list(partial.points["x"]) == [1, 5] and partial.pending == [2]
    assert partial.table is None  # pending points: no repeated-measures table yet
    full = budget_sweep(budget({1, 2, 5}), "depth")
    assert full.pending == [] and full.table.shape == (4, 3)
    assert full.test_share == pytest.approx(1 / 3)
    np.testing.assert_allclose(full.table[:, 2], [0.85, 1.85, 0.85, 1.85])
    assert full.label == "paper's budget (2 x 5 folds, 512 epochs, `train=paper`)"


def test_pending_depths_are_named_with_their_number():
    one = budget_lines(budget_sweep(budget({1, 5}), "depth"), None, 0.015)[0]
    assert "2 of 3 depths done (best epoch: 1: 0.900, 5: 0.900); *pending:* depth 2 (" in one
    two = budget_lines(budget_sweep(budget({5}), "depth"), None, 0.015)[0]
    assert "1 of 3 depths done" in two and "*pending:* depths 1, 2 (" in two


def test_rises_mark_the_zig_zag():
    assert rises([0, 1, 3, 5], [0.9, 0.8, 0.85, 0.7]) == [3]


def _k_sweep(xs, best, pending=()) -> Sweep:
    frame = pd.DataFrame({"x": xs, "acc_best_epoch": best})
    return Sweep("b", "b", frame, None, None, list(pending))


def test_the_shape_names_each_curves_rises_and_the_k_done():
    laptop = _k_sweep([0, 1, 3, 5], [0.90, 0.91, 0.89, 0.88])
    text = shape_line([3, 11], laptop, None)
    assert text.endswith("rises again at k = 3, 11 (a zig-zag); the laptop curve (best epoch) "
                         "rises at 1.")  # fmt: skip
    partial = _k_sweep([0, 1, 3], [0.91, 0.90, 0.92], pending=[5])
    assert shape_line([3], laptop, partial).endswith(
        "the paper's budget (best epoch over the k done, 0, 1, 3) at 3."
    )
    flat = _k_sweep([0, 1, 3, 5], [0.93, 0.92, 0.91, 0.90])
    assert shape_line([3], laptop, flat).endswith("the paper's budget (best epoch) at no k.")


def test_the_steps_into_the_papers_rises_are_paired_tests_against_the_papers_steps():
    # 5 fold-models; the step 1 -> 3 differs by 0.02, 0.03, 0.01, 0.02, 0.02: mean 0.020, SD^2
    # 0.00005, corrected SE sqrt(0.00005 x (1/5 + 0.25)) = 0.00474, t = 4.22 (df 4, p = 0.013),
    # half-width 2.776 x 0.00474 = 0.0132: [+0.007, +0.033]; the step 3 -> 5 is 0 at every fold.
    k1 = np.array([0.80, 0.81, 0.82, 0.83, 0.84])
    k3 = k1 + [0.02, 0.03, 0.01, 0.02, 0.02]
    table = np.column_stack([k1 + 0.1, k1, k3, k3])
    frame = pd.DataFrame({"x": [0, 1, 3, 5], "acc_best_epoch": table.mean(0)})
    sweep = Sweep("b", "b", frame, table, 0.25, [])
    steps = rise_steps(sweep, [3, 5], [0, 1, 3, 5])
    assert [(c.a, c.b) for c in steps] == [("k = 3", "k = 1"), ("k = 5", "k = 3")]
    assert steps[0].diff == pytest.approx(0.02) and steps[0].p == pytest.approx(0.0135, abs=5e-4)
    assert steps[0].p_holm == pytest.approx(2 * steps[0].p)  # Holm over the two steps
    paper_curve = {0: 0.9, 1: 0.86, 3: 0.866, 5: 0.80}  # the paper's steps +0.006 and -0.066
    text = steps_text("laptop", steps, paper_curve)
    assert text == (
        "laptop 1→3 +0.020 [+0.007, +0.033] (paper +0.006), 3→5 +0.000 [+0.000, +0.000] "
        "(paper -0.066): rises at k = 3; the paper's step outside our interval at k = 3, 5"
    )
    assert rise_steps(Sweep("b", "b", frame, table, 0.25, [7]), [3], [0, 1, 3]) is None  # pending
    assert rise_steps(Sweep("b", "b", frame, None, None, []), [3], [0, 1, 3]) is None  # unpaired
    # a sweep without the paper's k = 7 (or its k = 5 before it) has only the other steps
    grid = [0, 1, 3, 5, 7]
    assert [c.a for c in rise_steps(sweep, [3, 7], grid)] == ["k = 3"]
    assert rise_steps(sweep, [7], grid) is None
    ci = Sweep("b", "b", frame.iloc[[0, 1, 3]], table[:, [0, 1, 3]], 0.25, [])  # k = 0, 1, 5
    assert rise_steps(ci, [3, 5], [0, 1, 3, 5]) is None  # k = 3 missing: neither step


def test_an_underflowed_p_is_a_bound_not_zero():
    from scipy import stats

    p = stats.f.sf(1109.5, 12, 588)  # the paper's-budget k sweep's RM-ANOVA: below a double
    assert p == 0.0 and format_tail_p(p) == "p < 1e-300"
    assert format_tail_p(0.012) == "p = 0.012" and format_tail_p(3.2e-116) == "p = 3.2e-116"


def test_headline_verdict():
    assert headline_verdict([0.91, 0.93], 0.92, 0.927, 0.015).startswith("reproduced")
    assert headline_verdict([0.910, 0.915], 0.912, 0.927, 0.015) == (
        "not reproduced: -0.015, within ±0.015 but outside our interval"
    )
    assert headline_verdict(None, 0.85, 0.927, 0.015) == "not reproduced: -0.077"


def test_rounds_of_by_hand():
    # round 0: fold-models' best 0.8 and 0.9 (mean 0.85); round 1: 0.9 and 1.0; round 2: 0.9
    rows = []
    for rnd, bests in enumerate([(0.8, 0.9), (0.9, 1.0), (0.9, 0.9)]):
        for m, best in enumerate(bests):
            for e, v in enumerate((0.5, best, 0.6)):
                rows.append(
                    {
                        "run": "ours",
                        "round": rnd,
                        "member": 2 * rnd + m,
                        "epoch": 3 - e,
                        "val_acc": v,
                    }
                )
    frame = pd.DataFrame(rows)  # epochs out of order: the last epoch is epoch 3 (0.5)
    res = rounds_of(frame, "ours", "best")
    means = np.array([0.85, 0.95, 0.9])
    half = st.t.ppf(0.975, 2) * means.std(ddof=1) / np.sqrt(3)
    assert res["ci95"] == pytest.approx([0.9 - half, 0.9 + half])
    assert rounds_of(frame, "ours", "final")["mean"] == pytest.approx(0.5)


def test_a_diagnostic_of_another_model_is_stale():
    model = {"scaling": "zscore", "k": 0, "epochs": 64, "augment": "none", "seeds": 2}
    groups = {
        g: {"acc_final": 0.70, "ensemble_final": 0.71}
        for g in ("palm_down", "palm_side", "palm_45", "all")
    }
    entry = {**model, "groups": groups}

    def gen(ensemble, **change):
        test = {"acc_per_seed": [0.68, 0.72], "ensemble": {"acc": ensemble}}
        return {
            "reproduction": {
                **model,
                **change,
                "run_id": "new",
                "test": dict.fromkeys(groups, test),
            }
        }

    assert is_current(entry, gen(0.71), "reproduction")  # new run id, same numbers
    assert not is_current(entry, gen(0.74), "reproduction")
    assert not is_current(entry, gen(0.71, epochs=16), "reproduction")
    assert not is_current(entry, {}, "reproduction")


def test_lr01_glorot_collapses_are_counted_per_scaling():
    trials = [
        {"lr": 0.01, "init": "glorot", "scaling": "zscore", "collapsed": 0},
        {"lr": 0.01, "init": "glorot", "scaling": "none", "collapsed": 2},
        {"lr": 0.01, "init": "glorot", "scaling": "none", "collapsed": 0},
        {"lr": 0.001, "init": "glorot", "scaling": "none", "collapsed": 5},
    ]
    assert lr01_glorot_collapses(trials) == {"none": (1, 2), "zscore": (0, 1)}


def test_bias_table_by_hand_and_against_scipy():
    metrics = {
        f"m{i}": {"cv_random": r, "cv_grouped": g, "cv_session": s, "test/all/acc": t}
        for i, (r, g, s, t) in enumerate(
            [(0.90, 0.80, 0.72, 0.71), (0.92, 0.78, 0.70, 0.73), (0.88, 0.79, 0.75, 0.72)]
        )
    }
    table = bias_table(metrics).set_index("protocol")
    random = table.loc["random folds (the paper's)"]
    assert random["mean_minus_test"] == pytest.approx(np.mean([0.19, 0.19, 0.16]))
    assert random["min"] == pytest.approx(0.16) and random["methods"] == 3
    session = table.loc["leave one session (= orientation) out"]
    ref = st.spearmanr([0.72, 0.70, 0.75], [0.71, 0.73, 0.72])
    assert session["spearman_rho"] == pytest.approx(ref.statistic)


def test_summary_of_a_family_names_each_verdict():
    from tactilegcn.evaluation.comparison import Comparison

    comps = [
        Comparison("`a`", "g", 0.05, (0.01, 0.09), 0.01, "t", "10", p_holm=0.02),
        Comparison(
            "`b`",
            "g",
            0.001,
            (-0.01, 0.01),
            0.9,
            "t",
            "10",
            p_holm=1.0,
            margin=0.02,
            p_equivalence=0.01,
        ),
        Comparison("`c`", "g", 0.01, (-0.05, 0.07), 0.6, "t", "10", p_holm=1.0),
    ]
    assert summary_of(comps, "against g") == (
        "against g: higher: `a`; equivalent: `b`; no significant difference (and not shown "
        "equivalent): `c`"
    )
    flipped = [dataclasses.replace(c, a="the champion", b=c.a) for c in comps]
    assert summary_of(flipped, "the champion", against=True) == (
        "the champion: higher than: `a`; equivalent to: `b`; no significant difference (and not "
        "shown equivalent): `c`"
    )


def test_anchors_follow_github_headings():
    assert anchor("Depth and width (k = 0)") == "#depth-and-width-k--0"
    assert anchor("The paper's protocol in full") == "#the-papers-protocol-in-full"


def git(repo, *args):
    return subprocess.run(
        ["git", "-C", str(repo), *args],
        check=True,
        capture_output=True,
        text=True,
        env={
            "GIT_AUTHOR_NAME": "t",
            "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t",
            "GIT_COMMITTER_EMAIL": "t@t",
            "PATH": "/usr/bin:/bin",
        },
    ).stdout


def champion_metrics(acc, augments, k=1, note=0):
    cands = [{"scaling": "per_session", "augment": a, "k": 1, "epochs": 16} for a in augments]
    test = {
        g: {"acc": acc - 0.01, "ensemble": {"acc": acc}}
        for g in ("all", "palm_down", "palm_45", "palm_side")
    }
    repro = {g: {"acc": 0.66} for g in test}
    return {
        "champion": {
            "scaling": "per_session",
            "augment": augments[-1],
            "k": k,
            "epochs": 16,
            "selection": {"candidates": cands},
            "test": test,
        },
        "reproduction": {"scaling": "zscore", "k": 0, "epochs": 64, "test": repro},
        "note": note,
    }


def test_test_history_reads_every_scoring_from_git(tmp_path):
    repo = tmp_path / "repo"
    path = repo / "results" / "generalization" / "metrics.json"
    path.parent.mkdir(parents=True)
    git(repo, "init", "-q")
    for i, (acc, augments) in enumerate(
        [(0.77, ["none"]), (0.77, ["none"]), (0.78, ["none", "noise"])]
    ):
        path.write_text(json.dumps(champion_metrics(acc, augments, note=i)))
        git(repo, "add", ".")
        git(repo, "commit", "-q", "--allow-empty", "-m", f"scoring {i}")
    path.write_text(json.dumps(champion_metrics(0.79, ["none", "noise"], k=0)))
    h = scoring_history("results", cwd=repo)
    champ = h[h["model"] == "champion"]
    assert list(champ["what changed"]) == [
        "first scoring",
        "rerun, same numbers",
        "candidate space widened: augment none → noise, none",
        "recipe per_session, augment noise, k = 1, 16 epochs → per_session, augment noise, "
        "k = 0, 16 epochs",
    ]
    assert list(champ["commit"])[-1] == "working copy"
    assert list(champ["test_all"]) == pytest.approx([0.77, 0.77, 0.78, 0.79])
    assert list(h[h["model"] == "reproduction"]["statistic"]) == ["per-model mean"] * 4
    shown = champion_history(h)
    assert len(shown) == 3  # the rerun with the same numbers left out
    assert list(champ["commit subject"])[:3] == ["scoring 0", "scoring 1", "scoring 2"]


def test_provenance_names_dirty_code_and_results(tmp_path):
    repo = tmp_path / "repo"
    (repo / "results").mkdir(parents=True)
    git(repo, "init", "-q")
    (repo / "code.py").write_text("x = 1\n")
    (repo / "results" / "r.json").write_text("{}\n")
    git(repo, "add", ".")
    git(repo, "commit", "-q", "-m", "one")
    head = git(repo, "rev-parse", "HEAD").strip()
    p = provenance(repo)
    assert (p.code_commit, p.results_commit, p.clean) == (head, head, True)
    (repo / "results" / "r.json").write_text('{"a": 1}\n')
    p = provenance(repo)
    assert p.results_dirty and not p.code_dirty and not p.clean
    assert p.warnings() == [f"`results/` had uncommitted changes (on top of `{head}`)"]
    (repo / "code.py").write_text("x = 2\n")
    assert provenance(repo).code_dirty
    assert provenance(tmp_path / "nowhere").code_commit == "unknown"


def test_run_links_open_the_machine_learning_view():
    assert run_link("a" * 32, "http://127.0.0.1:5000/") == (
        f"[`aaaaaaaa`](http://127.0.0.1:5000/#/runs/{'a' * 32}?workflowType=machine_learning)"
    )


def calibration_rows():
    """Two models, two held-out files: size rows (n = 5 twice, all once) and mix rows."""
    rows = []
    for model, shift in (("champion", 0.0), ("hist_gb", -0.1)):
        for session, s_shift in (("a", 0.0), ("b", 0.02)):
            for draw, acc in enumerate((0.70, 0.74)):
                rows.append(("size", model, session, "5", np.nan, draw, acc + shift + s_shift))
            rows.append(("size", model, session, "all", np.nan, 0, 0.80 + shift + s_shift))
            for target, acc in ((0.1, 0.60), (0.9, 0.64)):
                rows.append(("mix", model, session, "20", target, 0, acc + shift + s_shift))
    columns = ["study", "model", "session", "n", "slip_target", "draw", "acc"]
    frame = pd.DataFrame(rows, columns=columns)
    frame["slip_fraction"] = frame["slip_target"]
    return frame


def test_calibration_summaries_by_hand():
    from tactilegcn.report.figures_calibration import mix_summary_frame, size_summary

    size = size_summary(calibration_rows())
    champ = size[size.model == "champion"].set_index("n")
    # n = 5: file a (0.70 + 0.74) / 2 = 0.72, file b 0.74; mean 0.73, range 0.72..0.74
    assert champ.loc["5", "acc"] == pytest.approx(0.73)
    assert (champ.loc["5", "low"], champ.loc["5", "high"]) == pytest.approx((0.72, 0.74))
    assert champ.loc["all", "acc"] == pytest.approx(0.81) and list(champ.index) == ["5", "all"]
    mix = mix_summary_frame(calibration_rows()).set_index(["model", "slip_target"])
    assert mix.loc[("hist_gb", 0.9), "acc"] == pytest.approx(0.64 - 0.1 + 0.01)


def test_calibration_figure_draws_every_model(tmp_path):
    from tactilegcn.report.figures_calibration import plot_calibration_study

    path = tmp_path / "cal.png"
    assert plot_calibration_study(calibration_rows(), path) == ["champion", "hist_gb"]
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="plot_calibration_study: row 0 lacks the key 'acc'"):
        plot_calibration_study(calibration_rows().drop(columns=["acc"]), path)


def test_adaptation_comparisons_pair_each_method_with_its_none():
    from types import SimpleNamespace

    from tactilegcn.evaluation.stats import paired_object_bootstrap
    from tactilegcn.report.sections.new_session import adaptation_table, comparisons

    rng = np.random.default_rng(0)
    n = 200
    slipped = rng.integers(0, 2, n)
    objects = np.repeat(np.arange(10), n // 10)
    none = np.where(rng.random(n) < 0.7, slipped, 1 - slipped)
    good = np.where(rng.random(n) < 0.95, slipped, 1 - slipped)
    gen = pd.DataFrame({"slipped": slipped, "object": objects})
    cands = []
    for method, pred in (("none", none), ("coral", good), ("dann", none)):
        gen[f"pred:adapt/per_grasp/gin/{method}"] = pred
        acc = float((pred == slipped).mean())
        cands.append(
            {"scaling": "per_grasp", "family": "gin", "method": method, "cv_session": 0.8,
             "cv_session_folds": [0.8, 0.8, 0.8], "test": {"all": {"acc": acc, "ci95": [0, 1]}}}
        )  # fmt: skip
    settings = SimpleNamespace(n_boot=500, seed=0, margin=0.02)
    comps = comparisons(SimpleNamespace(gen_predictions=gen, settings=settings), cands)
    assert list(comps) == ["pred:adapt/per_grasp/gin/coral", "pred:adapt/per_grasp/gin/dann"]
    coral = comps["pred:adapt/per_grasp/gin/coral"]
    want = paired_object_bootstrap(slipped, good, none, objects, 500, 0, margin=0.02)
    assert coral.diff == pytest.approx(want["diff"]) and coral.p == want["p"]
    assert coral.p_holm == pytest.approx(min(1.0, 2 * want["p"]))  # the smaller of two p's
    assert coral.verdict == "higher"
    dann = comps["pred:adapt/per_grasp/gin/dann"]
    assert dann.diff == 0.0  # the same predictions as none: every resampled difference is 0
    # TOST p: dann 0, coral its draws'; Holm over the two: 2 x 0 and 1 x coral's (the larger)
    assert dann.p_equivalence == 0.0 and dann.p_equivalence_holm == 0.0
    assert coral.p_equivalence_holm == pytest.approx(want["p_equivalence"])
    table = adaptation_table(cands, comps)
    assert list(table["verdict"]) == ["reference", "higher", "equivalent"]
    assert list(table["TOST Holm p"]) == ["–", f"{want['p_equivalence']:.3f}", "0.000"]


def test_calibration_finding_names_the_minimum_and_the_cost_of_a_lopsided_mix():
    from tactilegcn.report.sections.new_session import calibration_finding

    mix = [
        {"model": "champion", "slip_target": 0.1, "acc": 0.78},
        {"model": "champion", "slip_target": 0.5, "acc": 0.81},
        {"model": "champion", "slip_target": 0.9, "acc": 0.75},
        {"model": "hist_gb", "slip_target": 0.9, "acc": 0.10},  # another model's: ignored
    ]
    text = calibration_finding({"minimum": 50, "tolerance": 0.01, "mix": mix}).text
    assert text.startswith("A new session needs 50 unlabeled grasps")
    assert "calibrating with 90% slips instead of 50% costs 0.060 (0.750 against 0.810)" in text


def test_the_families_section_names_the_winner_and_where_the_gcn_stands():
    from types import SimpleNamespace

    from tactilegcn.report.sections import families

    def cand(name, loso, folds):
        return {"name": name, "members": name.split("+"), "eligible": True, "loso": loso,
                "loso_folds": folds, "ci95": [loso - 0.02, loso + 0.02]}  # fmt: skip

    accs = (("palm_down", 0.8), ("palm_45", 0.79), ("palm_side", 0.82), ("all", 0.8))
    test = {g: {"acc": a, "ci95": {"acc": [a - 0.03, a + 0.03]}} for g, a in accs}
    fam = {
        "rule": "the best", "tie_margin": 0.005, "winner": "hist_gb+gcn", "loso": 0.86,
        "ci95": [0.84, 0.88], "minimum": 30, "test": test,
        "members": [{"name": "hist_gb", "classical": "hist_gb", "scaling": "per_session_grasp",
                     "params": {"max_leaf_nodes": 31}},
                    {"name": "gcn", "family": "gcn", "scaling": "per_session_grasp", "params": {}}],
        "candidates": [cand("hist_gb", 0.83, [0.8, 0.84, 0.85]),
                       cand("gcn", 0.81, [0.8, 0.8, 0.83]),
                       cand("hist_gb+gcn", 0.86, [0.85, 0.86, 0.87])],
        "vs_gcn": {"diff": 0.05, "ci95": [0.02, 0.08]},
    }  # fmt: skip
    section = families.render(SimpleNamespace(gen_metrics={"across_families": fam}))
    text = "\n".join(section.lines)
    assert "**Champion: `hist_gb+gcn`**, LOSO 0.860 [0.840, 0.880] (the goal was 0.85, met)" in text
    assert "The GCN alone ranks 3 of 3 at 0.810; the winner is +0.050 above it" in text
    assert "at least 30 grasps" in text and "1 mean ensembles" in text
    table = families.candidate_table(fam)
    assert list(table["candidate"]) == ["`hist_gb+gcn` (winner)", "`hist_gb`", "`gcn`"]
    assert section.findings[0].text.endswith("the GCN alone reaches 0.810 LOSO.")
    pending = families.render(SimpleNamespace(gen_metrics={}))
    assert any("Pending" in line for line in pending.lines)
