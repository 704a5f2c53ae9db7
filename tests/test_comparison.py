"""How comparisons are corrected (Holm, against a hand computation) and worded."""

from __future__ import annotations

import math

import pytest

from tactilegcn.evaluation.comparison import Comparison, from_bootstrap, from_corrected_t, holm


def make(p, diff=0.01, **kw):
    return Comparison("A", "B", diff, (diff - 0.01, diff + 0.01), p, "a test", "10 folds", **kw)


def test_holm_by_hand():
    ps = [0.01, 0.04, 0.03, 0.005]
    out = holm([make(p) for p in ps], family="four")
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> 0.06
    assert [c.p_holm for c in out] == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert all(c.family == "four" for c in out)
    capped = holm([make(0.6), make(0.5)], family="two")
    assert [c.p_holm for c in capped] == [1.0, 1.0]
    nan = holm([make(float("nan")), make(0.02)], family="two")
    assert math.isnan(nan[0].p_holm) and nan[1].p_holm == pytest.approx(0.02)


def test_holm_corrects_the_equivalence_tests_of_a_family_too():
    # TOST p's 0.01, 0.02, 0.04 and one comparison without a TOST (m = 3 for the correction):
    # sorted 0.01 x 3 = 0.03, 0.02 x 2 = 0.04, 0.04 x 1 = 0.04.
    tost = [0.02, None, 0.04, 0.01]
    fam = [make(0.5, margin=0.02, p_equivalence=t) for t in tost]
    out = holm(fam, family="four")
    assert out[1].p_equivalence_holm is None
    assert [out[i].p_equivalence_holm for i in (0, 2, 3)] == pytest.approx([0.04, 0.04, 0.03])
    assert [c.verdict for c in out] == ["equivalent", "no significant difference"] + [
        "equivalent"
    ] * 2
    # with a fourth TOST p of 0.03 instead of none (m = 4): 0.01 x 4 = 0.04, 0.02 x 3 = 0.06,
    # 0.03 x 2 = 0.06, 0.04 x 1 -> 0.06: only the smallest stays equivalent.
    four = holm([make(0.5, margin=0.02, p_equivalence=t) for t in (0.02, 0.03, 0.04, 0.01)], "f")
    assert [c.p_equivalence_holm for c in four] == pytest.approx([0.06, 0.06, 0.06, 0.04])
    assert [c.verdict for c in four] == ["no significant difference"] * 3 + ["equivalent"]
    assert "TOST at ±0.02 p = 0.040, Holm p = 0.060" in four[2].numbers()
    # a family without TOST p's has none after the correction either
    assert all(c.p_equivalence_holm is None for c in holm([make(0.1), make(0.2)], "two"))


def test_verdicts_rest_on_the_adjusted_p_and_the_equivalence_test():
    assert make(0.01).verdict == "higher" and make(0.01, diff=-0.02).verdict == "lower"
    assert make(0.01, p_holm=0.08).verdict == "no significant difference"
    assert make(0.5).verdict == "no significant difference"
    assert make(0.5, margin=0.02, p_equivalence=0.01).verdict == "equivalent"
    assert make(0.5, margin=0.02, p_equivalence=0.2).verdict == "no significant difference"
    assert make(float("nan")).verdict == "no significant difference"


def test_sentences_carry_their_numbers():
    c = Comparison("k = 1", "k = 0", 0.0113, (-0.008, 0.031), 0.2217, "corrected resampled t "
                   "(Nadeau-Bengio)", "10 fold-models")  # fmt: skip
    assert c.sentence() == (
        "no significant difference between k = 1 and k = 0 (Δ +0.011, 95 % CI [-0.008, +0.031]; "
        "corrected resampled t (Nadeau-Bengio), n = 10 fold-models, p = 0.222)"
    )
    win = make(0.001, p_holm=0.004)
    assert win.sentence().startswith("A is higher than B (Δ +0.010")
    assert win.sentence().endswith("p = 0.001, Holm p = 0.004)")
    eq = make(0.7, margin=0.02, p_equivalence=0.003)
    assert eq.sentence().startswith("A and B are equivalent within ±0.02 (")
    assert "TOST at ±0.02 p = 0.003" in eq.sentence()
    assert "tie" not in c.sentence() + win.sentence() + eq.sentence()


def test_from_results():
    boot = {"diff": 0.1, "ci95": [0.05, 0.15], "p": 0.0, "n_objects": 10, "n": 1149,
            "n_boot": 2000, "margin": 0.02, "p_equivalence": 1.0}  # fmt: skip
    c = from_bootstrap(boot, "champion", "GCN")
    assert c.verdict == "higher" and "p < 0.0005" in c.sentence()
    assert c.n == "10 objects, 1149 grasps"
    t = {"diff": -0.01, "ci95": [-0.02, 0.0], "p": 0.04, "n": 10}
    assert from_corrected_t(t, "depth 10", "depth 5", "fold-models").verdict == "lower"
