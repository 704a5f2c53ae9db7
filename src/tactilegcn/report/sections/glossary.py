"""Appendix "Glossary": every term the report uses before or without defining it."""

from __future__ import annotations

from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Section

TITLE = "Glossary"
TERMS = {
    "fold-model": "one network trained on one fold's training part and scored on its "
    "validation part; r rounds of k-fold CV make r x k fold-models per configuration",
    "round": "one complete k-fold partition of the training grasps (rounds differ by seed)",
    "best epoch": "per fold-model the maximum validation accuracy over all epochs, averaged "
    "(the paper's statistic; it selects on the validation folds)",
    "final epoch": "the last epoch's validation accuracy (selects nothing)",
    "profile": "a training budget (`conf/train/`): `laptop` (2 x 5 folds, 64 epochs), `paper` "
    "(10 x 5, 512), `ci`, `authors` (the authors' protocol)",
    "laptop budget / paper's budget": "the pipeline's default profile / the paper's 10 x 5 "
    "folds and 512 epochs",
    "session": "one recording session = one file = one orientation (palm down, 45, side)",
    "zscore, per_grasp, per_session, per_session_grasp": "input scalings: per finger from the "
    "training part; each grasp's fingers over their 24 electrodes; each file by its own "
    "readings (transductive on test files); both",
    "reproduction GCN": "the paper's network and graph (depth 5, k = 0) with our recipe and "
    "z-score scaling, trained on all training grasps",
    "champion": "the registered model, chosen by leave-one-session-out CV among fixed candidates",
    "ensemble": "the mean slip probability of a model's seeds; 'seeds (mean ± SD)' is the "
    "single seeds' accuracies",
    "collapsed": "a fold-model no better than guessing (final accuracy at most the majority "
    "rate + 0.02, or one class for 95 % of its grasps)",
    "object bootstrap": "resampling the 10 physical test objects with replacement, each with "
    "all its grasps in every test file",
    "corrected resampled t (Nadeau-Bengio)": "a paired t-test over fold-models whose variance is "
    "inflated by 1/n + n_val/n_train for their overlapping training sets",
    "Friedman / repeated-measures ANOVA / Page's trend": "tests over fold-models shared by every "
    "configuration of a sweep (does the factor matter / is there a monotone trend)",
    "Holm": "step-down correction of a family of p-values (family-wise error 0.05)",
    "TOST": "two one-sided tests: 'equivalent within ±m' when both reject a difference as large "
    "as m",
    "Δ": "A minus B",
}


def render(inp: ReportInputs) -> Section:
    lines = [f"### {TITLE}", ""] + [f"- **{t}**: {d}." for t, d in TERMS.items()] + [""]
    return Section(TITLE, [], appendix=lines)
