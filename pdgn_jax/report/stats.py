"""Statistics for the report: the paper's table, Kruskal–Wallis, post-hoc tests, IQM, bootstrap.

numpy/scipy only (no jax): the report runs on any machine in a second. Every function takes plain
per-algorithm samples (one final test reward per seed) and returns plain floats/arrays, so the
report and the tests share exactly one implementation of each statistic.
"""

from __future__ import annotations

import itertools
import math
import warnings
import zlib
from typing import NamedTuple

import numpy as np
from scipy import stats as sps

ALPHA = 0.05
N_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


def summary_row(x) -> dict:
    """The paper's Tables 3/5 for one algorithm: mean, std, best, median, worst over seeds.

    Rewards are negative costs, so best = max and worst = min. The std is the *sample* standard
    deviation (ddof = 1), what "standard deviation of 5 runs" conventionally means; with one seed
    it is undefined (nan), not 0.
    """
    x = np.asarray(x, dtype=float)
    return {
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else math.nan,
        "best": float(np.max(x)),
        "median": float(np.median(x)),
        "worst": float(np.min(x)),
        "n": int(x.size),
    }


def _finite_groups(groups) -> list[np.ndarray]:
    """The groups as float arrays; a NaN or ±inf is an error, never a silent "all tie" or a
    rank: the report leaves non-finite final rewards out before it calls a test."""
    out = [np.asarray(g, dtype=float) for g in groups]
    if not all(np.all(np.isfinite(g)) for g in out):
        raise ValueError("rank tests need finite samples; a group holds NaN or inf")
    return out


class KruskalResult(NamedTuple):
    H: float
    df: int
    p: float


def kruskal_wallis(groups) -> KruskalResult:
    """Kruskal–Wallis H test (scipy; tie-corrected H, chi-square p). nan when all values tie."""
    with warnings.catch_warnings():  # all-identical data: scipy warns and returns nan; we say so
        warnings.simplefilter("ignore", RuntimeWarning)
        h, p = sps.kruskal(*_finite_groups(groups))
    return KruskalResult(float(h), len(groups) - 1, float(p))


def kruskal_min_p(sizes) -> float:
    """The smallest p the (chi-square) Kruskal–Wallis test can report for these group sizes.

    H is largest when the groups occupy disjoint blocks of ranks; the best block order is found by
    trying every order (k ≤ 8 algorithms). With 5 seeds per group this is the power limit a reviewer
    asks about: no data, however separated, gives a smaller p.
    """
    sizes = [int(n) for n in sizes]
    big_n = sum(sizes)
    best = 0.0
    for order in itertools.permutations(range(len(sizes))):
        start, s = 0, 0.0
        for i in order:
            n = sizes[i]
            rank_sum = n * (2 * start + n + 1) / 2  # ranks start+1 … start+n
            s += rank_sum**2 / n
            start += n
        best = max(best, 12.0 / (big_n * (big_n + 1)) * s - 3 * (big_n + 1))
    return float(sps.chi2.sf(best, len(sizes) - 1))


def mann_whitney_min_p(n1: int, n2: int) -> float:
    """Smallest two-sided Mann–Whitney p for these sizes, as scipy's method='auto' computes it.

    Exact (min(n) ≤ 8, no ties): 2 / C(n1+n2, n1) — with 5 vs 5 seeds, 2/252 ≈ 0.0079.
    """
    if min(n1, n2) <= 8:
        return min(1.0, 2.0 / math.comb(n1 + n2, n1))
    u = n1 * n2 / 2 - 0.5  # continuity-corrected, as scipy's asymptotic branch
    return float(2 * sps.norm.sf(u / math.sqrt(n1 * n2 * (n1 + n2 + 1) / 12)))


def holm(p) -> np.ndarray:
    """Holm's step-down adjusted p-values (nan entries stay nan and do not count in m).

    Sorted ascending p_(1..m): adjusted p_(j) = max_{i ≤ j} min(1, (m − i + 1) p_(i)).
    """
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    valid = ~np.isnan(p)
    pv = p[valid]
    m = pv.size
    order = np.argsort(pv, kind="stable")
    adjusted = np.empty(m)
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * pv[order]))
    out[valid] = adjusted
    return out


def holm_matrix(p: np.ndarray) -> np.ndarray:
    """Holm over the k(k−1)/2 distinct pairs of a symmetric p matrix; diagonal nan."""
    k = p.shape[0]
    iu = np.triu_indices(k, 1)
    out = np.full((k, k), np.nan)
    out[iu] = holm(p[iu])
    out.T[iu] = out[iu]
    return out


def dunn(groups) -> tuple[np.ndarray, np.ndarray]:
    """Dunn's (1964) pairwise test on the ranks of the pooled sample, tie-corrected.

    z[i, j] = (R̄_i − R̄_j) / sqrt((N(N+1)/12 − Σ(t³ − t)/(12(N − 1))) (1/n_i + 1/n_j)),
    two-sided p = 2 Φ(−|z|). z > 0: algorithm i ranks higher (larger reward). Unadjusted; apply
    `holm_matrix` to p. Using the pooled ranks (not re-ranking each pair) is what makes it the
    post-hoc of Kruskal–Wallis: with two groups z² equals scipy's H.
    """
    groups = _finite_groups(groups)
    sizes = np.array([g.size for g in groups])
    pooled = np.concatenate(groups)
    big_n = pooled.size
    ranks = sps.rankdata(pooled)
    mean_ranks = np.array([r.mean() for r in np.split(ranks, np.cumsum(sizes)[:-1])])
    _, t = np.unique(pooled, return_counts=True)
    sigma2 = big_n * (big_n + 1) / 12 - np.sum(t**3 - t) / (12 * (big_n - 1))
    k = len(groups)
    z = np.full((k, k), np.nan)
    for i, j in itertools.permutations(range(k), 2):
        se = math.sqrt(sigma2 * (1 / sizes[i] + 1 / sizes[j])) if sigma2 > 0 else 0.0
        z[i, j] = (mean_ranks[i] - mean_ranks[j]) / se if se > 0 else np.nan
    p = 2 * sps.norm.sf(np.abs(z))
    return z, p


def pairwise_mann_whitney(groups) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided Mann–Whitney U per pair (scipy, method='auto': exact when min(n) ≤ 8 and no ties).

    U[i, j] is the U statistic of algorithm i against j (U[i, j] + U[j, i] = n_i n_j). Unadjusted.
    """
    groups = _finite_groups(groups)
    k = len(groups)
    u = np.full((k, k), np.nan)
    p = np.full((k, k), np.nan)
    for i, j in itertools.combinations(range(k), 2):
        res = sps.mannwhitneyu(groups[i], groups[j], alternative="two-sided")
        u[i, j] = res.statistic
        u[j, i] = len(groups[i]) * len(groups[j]) - res.statistic
        p[i, j] = p[j, i] = res.pvalue
    return u, p


def iqm(x, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle 50 % of the empirical distribution.

    As defined by Agarwal et al. 2021 ("Deep RL at the edge of the statistical precipice"): each of
    the n sorted samples holds mass 1/n, and the samples straddling the 25 % and 75 % quantiles
    count with the fraction of their mass inside [0.25, 0.75]. With 5 seeds: weights
    (0, .3, .4, .3, 0). rliable's code uses scipy.stats.trim_mean(x, 0.25), which trims whole
    samples (the mean of the middle 3 of 5); the two agree whenever n is a multiple of 4.
    """
    x = np.sort(np.asarray(x, dtype=float), axis=axis)
    n = x.shape[axis]
    k = np.arange(n)
    w = np.clip(np.minimum((k + 1) / n, 0.75) - np.maximum(k / n, 0.25), 0, None) / 0.5
    out = np.tensordot(np.moveaxis(x, axis, -1), w, axes=([-1], [0]))
    return float(out) if np.ndim(out) == 0 else out


def bootstrap_ci(
    x,
    statistic=iqm,
    *,
    key: str = "",
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile-bootstrap CI of `statistic` over seeds (resampled with replacement).

    Stratified as in rliable: each algorithm is resampled on its own (its seeds only). The RNG is
    seeded by (seed, crc32(key)), so an algorithm's CI is reproducible and does not change when
    other algorithms are added to the report. `statistic` must accept an `axis` argument.
    """
    x = np.asarray(x, dtype=float)
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    samples = x[rng.integers(0, x.size, size=(n_resamples, x.size))]
    return _percentile_ci(statistic(samples, axis=1), level)


def _percentile_ci(values: np.ndarray, level: float) -> tuple[float, float]:
    tail = (1 - level) / 2 * 100
    lo, hi = np.percentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def bootstrap_diff_ci(
    x,
    y,
    *,
    key: str = "",
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile-bootstrap CI of mean(x) − mean(y), each sample resampled on its own (two
    independent sets of seeds), with the RNG seeded by (seed, crc32(key)) as bootstrap_ci."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    mx = x[rng.integers(0, x.size, size=(n_resamples, x.size))].mean(axis=1)
    my = y[rng.integers(0, y.size, size=(n_resamples, y.size))].mean(axis=1)
    return _percentile_ci(mx - my, level)
