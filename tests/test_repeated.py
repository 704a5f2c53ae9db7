"""Repeated-measures statistics against scipy, hand computations and textbook identities."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as st

from tactilegcn.evaluation.repeated import (
    corrected_t,
    friedman,
    page_trend,
    rm_anova,
    round_interval,
)

# 4 fold-models x 3 configurations (hand-made): configuration 2 is best on every fold-model
TABLE = np.array(
    [
        [0.80, 0.82, 0.85],
        [0.78, 0.77, 0.83],
        [0.81, 0.84, 0.86],
        [0.79, 0.80, 0.84],
    ]
)


def test_friedman_against_scipy_and_a_hand_rank_sum():
    res = friedman(TABLE)
    assert res["chi2"] == pytest.approx(st.friedmanchisquare(*TABLE.T).statistic)
    assert res["p"] == pytest.approx(st.friedmanchisquare(*TABLE.T).pvalue)
    # ranks per row: [1,2,3], [2,1,3], [1,2,3], [1,2,3] -> rank sums 5, 7, 12
    # chi2 = 12 / (n k (k + 1)) * sum R^2 - 3 n (k + 1) = 12/48 * 218 - 48 = 6.5
    assert res["chi2"] == pytest.approx(6.5)
    assert res["mean_ranks"] == pytest.approx([5 / 4, 7 / 4, 3.0])
    assert (res["n"], res["k"], res["df"]) == (4, 3, 2)


def test_rm_anova_with_two_configurations_is_the_paired_t_squared():
    a, b = TABLE[:, 0], TABLE[:, 1]
    res = rm_anova(np.c_[a, b])
    t = st.ttest_rel(a, b)
    assert res["F"] == pytest.approx(t.statistic**2)
    assert res["p"] == pytest.approx(t.pvalue)
    assert res["df"] == [1, 3]


def test_rm_anova_by_hand_on_three_configurations():
    # grand mean, configuration and fold-model means by hand
    x = TABLE
    grand = x.mean()
    ss_c = 4 * ((x.mean(0) - grand) ** 2).sum()
    ss_e = sum((x[i, j] - x[i].mean() - x[:, j].mean() + grand) ** 2 for i in range(4)
               for j in range(3))  # fmt: skip
    f_value = (ss_c / 2) / (ss_e / 6)
    res = rm_anova(x)
    assert res["F"] == pytest.approx(f_value) and res["p"] == pytest.approx(st.f.sf(f_value, 2, 6))


def test_repeated_measures_see_what_a_oneway_anova_misses():
    # fold-models differ a lot from each other, the configurations by a small shift on each
    rng = np.random.default_rng(0)
    folds = rng.normal(0.85, 0.03, size=(10, 1))
    table = folds + np.array([0.0, -0.004, -0.008]) + rng.normal(0, 0.001, size=(10, 3))
    assert st.f_oneway(*table.T).pvalue > 0.5
    assert friedman(table)["p"] < 0.001 and rm_anova(table)["p"] < 0.001


def test_page_trend_against_scipy_in_both_directions():
    falling = TABLE[:, ::-1]
    res = page_trend(falling, decreasing=True)
    assert res["p"] == pytest.approx(st.page_trend_test(TABLE).pvalue)
    assert page_trend(TABLE)["p"] == pytest.approx(res["p"])
    assert page_trend(falling)["p"] > 0.9


def test_corrected_t_by_hand():
    a = [0.90, 0.88, 0.91, 0.85, 0.87]
    b = [0.89, 0.86, 0.90, 0.86, 0.87]
    d = np.subtract(a, b)  # 0.01, 0.02, 0.01, -0.01, 0.0: mean 0.006
    var = d.var(ddof=1)
    # 5-fold CV: n_test / n_train = 1/4; the corrected variance of the mean is var (1/5 + 1/4)
    t = 0.006 / np.sqrt(var * (1 / 5 + 1 / 4))
    res = corrected_t(a, b, test_share=0.25)
    assert res["diff"] == pytest.approx(0.006)
    assert res["t"] == pytest.approx(t)
    assert res["p"] == pytest.approx(2 * st.t.sf(t, 4))
    half = st.t.ppf(0.975, 4) * np.sqrt(var * 0.45)
    assert res["ci95"] == pytest.approx([0.006 - half, 0.006 + half])
    # the uncorrected test is the plain paired t: smaller p
    plain = st.ttest_rel(a, b).pvalue
    assert plain < res["p"]
    assert corrected_t(a, b, test_share=1e-12)["p"] == pytest.approx(plain, rel=1e-6)
    assert (res["wins"], res["losses"]) == (3, 1)


def test_corrected_t_equivalence_is_the_two_one_sided_tests():
    a = np.array([0.850, 0.852, 0.849, 0.851, 0.848, 0.853, 0.850, 0.851, 0.849, 0.852])
    b = a - np.array([0.001, -0.001, 0.002, 0.0, 0.001, -0.002, 0.001, 0.0, 0.001, 0.0])
    res = corrected_t(a, b, test_share=0.25, margin=0.02)
    se = np.sqrt(np.var(a - b, ddof=1) * (0.1 + 0.25))
    lower = st.t.sf((res["diff"] + 0.02) / se, 9)
    upper = st.t.cdf((res["diff"] - 0.02) / se, 9)
    assert res["p_equivalence"] == pytest.approx(max(lower, upper))
    assert res["p_equivalence"] < 1e-6  # differences of +-0.002 against a margin of 0.02
    far = corrected_t(a + 0.05, a, test_share=0.25, margin=0.02)
    assert far["p_equivalence"] == 0.0 or far["p_equivalence"] > 0.5


def test_corrected_t_with_constant_differences_and_bad_input():
    assert corrected_t([0.5, 0.6], [0.5, 0.6], 0.25)["p"] == 1.0
    res = corrected_t([0.75, 0.5, 0.25], [0.5, 0.25, 0.0], 0.25, margin=0.5)  # exact: +0.25 each
    assert res["p"] == 0.0 and res["p_equivalence"] == 0.0
    with pytest.raises(ValueError, match="equal-length"):
        corrected_t([0.1, 0.2], [0.1], 0.25)
    with pytest.raises(ValueError, match="test_share"):
        corrected_t([0.1, 0.2], [0.1, 0.3], 0)
    with pytest.raises(ValueError, match="table"):
        friedman([[0.1, 0.2]])


def test_round_interval_over_round_means():
    values = [0.90, 0.92, 0.88, 0.90, 0.91, 0.93]
    rounds = [0, 0, 1, 1, 2, 2]
    means = np.array([0.91, 0.89, 0.92])
    half = st.t.ppf(0.975, 2) * means.std(ddof=1) / np.sqrt(3)
    res = round_interval(values, rounds)
    assert res["mean"] == pytest.approx(np.mean(values))
    assert res["ci95"] == pytest.approx([np.mean(values) - half, np.mean(values) + half])
    assert round_interval([0.9, 0.8], [0, 0])["ci95"] is None
