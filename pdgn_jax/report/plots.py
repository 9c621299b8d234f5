"""Learning-curve figure in the style of the paper's Figures 6 and 9.

Two panels (train, test); per algorithm a mean line over seeds and a min–max band over seeds.
The curve arithmetic (`moving_average`, `curve_band`, `algo_curves`) is separate from the drawing
so that tests check the plotted arrays themselves. matplotlib is imported only to draw, through its
object API (no pyplot, no global backend state), so this works headless and in threads.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

SMOOTH = 50  # default train moving-average window, in episodes (train rewards are ε-noisy)


class Band(NamedTuple):
    """Across-seed statistics at common episodes: all f64[T] (episodes i64[T])."""

    episodes: np.ndarray
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class AlgoCurves(NamedTuple):
    label: str
    colour: int  # index into matplotlib's tab10 cycle
    window: int  # the train moving-average window used
    train: Band
    test: Band


def smooth_window(requested: int, episodes: int) -> int:
    """The train window actually used: the requested one, but at most a tenth of the run, so
    that a short (smoke) run keeps its shape."""
    return max(1, min(int(requested), episodes // 10))


def moving_average(values, window: int) -> np.ndarray:
    """Trailing mean over the last `window` points; the first points average what exists so far,
    so the curve starts at episode 0 instead of losing window − 1 points."""
    values = np.asarray(values, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, values.size + 1)
    start = np.maximum(0, idx - window)
    return (c[idx] - c[start]) / (idx - start)


def curve_band(series) -> Band:
    """Mean, min and max over seeds at the episodes every seed has.

    series: list of (episodes i64[T_s], values f64[T_s]) per seed. Using the common episodes only
    (not a mean over whichever seeds reached an episode) keeps the mean from jumping where one seed
    stops early.
    """
    if not series:
        empty = np.array([])
        return Band(empty.astype(np.int64), empty, empty, empty)
    common = series[0][0]
    for eps, _ in series[1:]:
        common = np.intersect1d(common, eps)
    stacked = np.stack([v[np.searchsorted(e, common)] for e, v in series])
    return Band(common, stacked.mean(axis=0), stacked.min(axis=0), stacked.max(axis=0))


def algo_curves(label, colour, train_series, test_series, window: int) -> AlgoCurves:
    """Train: each seed smoothed over `window` episodes, then the band; test: raw evaluations."""
    smoothed = [(e, moving_average(v, window)) for e, v in train_series]
    return AlgoCurves(label, colour, window, curve_band(smoothed), curve_band(test_series))


def plot_learning_curves(
    curves: list[AlgoCurves], stem: Path, title: str, test_label: str = "test reward"
) -> list[Path]:
    """Draw the two panels and save stem.png (dpi 150) and stem.svg; returns the two paths."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5.0), layout="constrained")
    # own y scales: early ε-greedy train rewards can be far below the test ones (engagement)
    ax_train, ax_test = fig.subplots(1, 2)
    palette = [f"C{i % 10}" for i in range(max((c.colour for c in curves), default=0) + 1)]
    for c in curves:
        colour = palette[c.colour]
        for ax, band in ((ax_train, c.train), (ax_test, c.test)):
            if not len(band.episodes):
                continue
            ax.fill_between(band.episodes, band.lo, band.hi, color=colour, alpha=0.2, lw=0)
            marker = "o" if ax is ax_test and len(band.episodes) <= 30 else None
            ax.plot(band.episodes, band.mean, color=colour, lw=1.6, marker=marker, ms=3)
        ax_train.plot([], [], color=colour, lw=1.6, label=c.label)  # one legend entry each
    window = curves[0].window if curves else 1
    ax_train.set_title(f"Train (ε-greedy), moving average over {window} episodes")
    ax_test.set_title("Test (greedy, no ε), at evaluation episodes")
    for ax in (ax_train, ax_test):
        ax.set_xlabel("Episode")
        ax.grid(alpha=0.3)
    ax_train.set_ylabel("Episode reward (mean over agents)")
    ax_test.set_ylabel(
        "Episode reward (mean over agents)" if test_label == "test reward" else test_label
    )
    # below the panels, never over a band (bands of 5 algorithms can fill a whole panel)
    fig.legend(
        loc="outside lower center",
        ncols=max(1, len(curves)),
        title="line: mean over seeds; band: min–max over seeds",
        fontsize=9,
        title_fontsize=9,
        frameon=False,
    )
    fig.suptitle(title)
    return save_figure(fig, stem)


def save_figure(fig, stem) -> list[Path]:
    """stem.png (dpi 150) and stem.svg, the folder made if needed; returns the two paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    return paths
