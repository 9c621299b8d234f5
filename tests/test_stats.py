"""The report's statistics against hand-computed values and independent implementations."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from pdgn_jax.report import stats


def test_summary_row_by_hand():
    # mean -3, deviations (2, 1, 0, -1, -2): Σd² = 10, sample variance 10/4
    row = stats.summary_row([-1.0, -2.0, -3.0, -4.0, -5.0])
    assert row == {
        "mean": -3.0,
        "std": pytest.approx(math.sqrt(2.5)),
        "best": -1.0,
        "median": -3.0,
        "worst": -5.0,
        "n": 5,
    }
    assert math.isnan(stats.summary_row([1.0])["std"])  # one seed: no spread, not 0


def test_kruskal_matches_scipy():
    groups = [[-25.1, -24.3, -26.0, -25.7], [-27.0, -26.9, -28.1, -26.5], [-31.0, -33.2, -30.1]]
    h, p = sps.kruskal(*groups)
    res = stats.kruskal_wallis(groups)
    assert (res.H, res.df, res.p) == (pytest.approx(h), 2, pytest.approx(p))


def test_kruskal_all_tied_is_nan():
    assert math.isnan(stats.kruskal_wallis([[1.0, 1.0], [1.0, 1.0]]).p)


def test_kruskal_min_p_by_hand_and_brute_force():
    # 2 groups of 5, ranks 1–5 | 6–10: H = 12/110 · (15² + 40²)/5 − 33 = 6.8182
    assert stats.kruskal_min_p([5, 5]) == pytest.approx(sps.chi2.sf(12 / 110 * 365 - 33, 1))
    # unequal sizes: the block formula equals the max of scipy's H over every partition
    # (all 7!/(2!·2!·3!) = 210 ways to split ranks 0–6 into groups of 2, 2, 3)
    best = 1.0
    for a in itertools.combinations(range(7), 2):
        rest = [r for r in range(7) if r not in a]
        for b in itertools.combinations(rest, 2):
            c = [r for r in rest if r not in b]
            best = min(best, sps.kruskal(a, b, c).pvalue)
    assert stats.kruskal_min_p((2, 2, 3)) == pytest.approx(best)


def test_mann_whitney_min_p():
    assert stats.mann_whitney_min_p(5, 5) == pytest.approx(2 / 252)
    # scipy reaches it on fully separated samples
    p = sps.mannwhitneyu([1, 2, 3, 4, 5], [6, 7, 8, 9, 10]).pvalue
    assert stats.mann_whitney_min_p(5, 5) == pytest.approx(p)


def test_holm_known_vector():
    # sorted 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 = 0.04 → running max 0.06
    np.testing.assert_allclose(stats.holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(stats.holm([0.5, 0.9]), [1.0, 1.0])  # capped at 1
    out = stats.holm([0.01, np.nan, 0.02])  # nan does not count in m
    np.testing.assert_allclose(out, [0.02, np.nan, 0.02])


def test_holm_matrix_symmetric():
    p = np.array([[np.nan, 0.01, 0.04], [0.01, np.nan, 0.03], [0.04, 0.03, np.nan]])
    adj = stats.holm_matrix(p)
    np.testing.assert_allclose(adj, adj.T)
    assert (adj[0, 1], adj[0, 2], adj[1, 2]) == pytest.approx((0.03, 0.06, 0.06))


def test_dunn_hand_computed_with_ties():
    # pooled 1,1,2,2,3,3,3,4,5 → ranks 1.5,1.5,3.5,3.5,6,6,6,8,9; mean ranks 13/6, 31/6, 23/3.
    # ties t = 2, 2, 3: Σ(t³ − t) = 36; σ² = 9·10/12 − 36/(12·8) = 7.125; se = √(7.125·2/3) = √4.75
    groups = [[1, 1, 2], [2, 3, 3], [3, 4, 5]]
    z, p = stats.dunn(groups)
    se = math.sqrt(4.75)
    assert z[0, 1] == pytest.approx(-3 / se)
    assert z[0, 2] == pytest.approx(-5.5 / se)
    assert z[1, 2] == pytest.approx(-2.5 / se)
    np.testing.assert_allclose(z, -z.T)
    assert p[0, 2] == pytest.approx(2 * sps.norm.sf(5.5 / se))
    # 2Φ(−2.5236): table Φ(−2.52) = .005868, Φ(−2.53) = .005703, interpolated ×2 = .011618
    assert p[0, 2] == pytest.approx(0.011618, abs=1e-5)


def test_dunn_two_groups_equals_kruskal():
    # independent check: with two groups Dunn's z² is the tie-corrected Kruskal–Wallis H
    a, b = [1.0, 2.0, 2.0, 5.0, 7.0], [3.0, 4.0, 6.0, 7.0, 8.0, 9.0]
    z, p = stats.dunn([a, b])
    h, p_kw = sps.kruskal(a, b)
    assert z[0, 1] ** 2 == pytest.approx(h)
    assert p[0, 1] == pytest.approx(p_kw)


def test_pairwise_mann_whitney_matches_scipy():
    groups = [[1.0, 2.0, 3.5], [2.5, 4.0, 5.0, 6.0], [0.5, 7.0, 8.0]]
    u, p = stats.pairwise_mann_whitney(groups)
    res = sps.mannwhitneyu(groups[0], groups[1], alternative="two-sided")
    assert (u[0, 1], p[0, 1]) == (res.statistic, pytest.approx(res.pvalue))
    assert u[0, 1] + u[1, 0] == 12
    np.testing.assert_allclose(p, p.T)


def test_iqm_fractional_weights():
    # 5 samples: weights 0, .3, .4, .3, 0 → (0.3·1 + 0.4·2 + 0.3·4) = 2.3 (trim_mean gives 2.333)
    assert stats.iqm([100.0, 0.0, 4.0, 2.0, 1.0]) == pytest.approx(2.3)
    x = np.array([5.0, -1.0, 3.0, 8.0, 2.0, 9.0, 0.0, 4.0])  # n = 8: equals the trimmed mean
    assert stats.iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))
    batch = np.array([[100.0, 0.0, 4.0, 2.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(stats.iqm(batch, axis=1), [2.3, 1.0])


def test_bootstrap_ci_contains_estimate_and_is_deterministic():
    x = [-25.1, -24.3, -26.0, -25.7, -23.9]
    lo, hi = stats.bootstrap_ci(x, key="pdgn")
    assert lo <= stats.iqm(x) <= hi
    assert min(x) <= lo < hi <= max(x)
    assert stats.bootstrap_ci(x, key="pdgn") == (lo, hi)
    # per-algorithm streams (few resamples, so the interpolated percentiles differ)
    assert stats.bootstrap_ci(x, np.mean, key="a", n_resamples=20) != stats.bootstrap_ci(
        x, np.mean, key="b", n_resamples=20
    )
    lo_m, hi_m = stats.bootstrap_ci(x, np.mean, key="pdgn")
    assert lo_m <= np.mean(x) <= hi_m


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_rank_tests_refuse_non_finite_samples(bad):
    """A NaN must never be read as "all tie" (scipy's nan) nor ranked as a number."""
    groups = [[1.0, 2.0, bad], [3.0, 4.0, 5.0]]
    for test in (stats.kruskal_wallis, stats.dunn, stats.pairwise_mann_whitney):
        with pytest.raises(ValueError, match="finite"):
            test(groups)
