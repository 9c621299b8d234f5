"""The sweep report's one figure: a heat map for a two-setting grid, else one panel per setting.

Draws from report_sweep's JSON-ready report (its points and its `figure` entry), so the figure
shows exactly the numbers of the table. As pdgn_jax/report/plots.py: matplotlib's object API only
(Agg, no pyplot, no global state).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pdgn_jax.report.plots import save_figure


def is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def value_key(v) -> str:
    return json.dumps(v, sort_keys=True)


def as_given(v) -> str:
    """A value as the sweep gave it (0.001, 1e-05, [64, 64], relu)."""
    return v if isinstance(v, str) else json.dumps(v)


def log_axis(values) -> bool:
    """Numeric, all positive, spanning at least 10×: a learning rate's axis, not a count's."""
    return (
        bool(values)
        and all(is_number(v) and v > 0 for v in values)
        and max(values) >= 10 * min(values)
    )


def heatmap_grid(report: dict) -> tuple[np.ndarray, list[list[dict | None]]]:
    """The mean final value of each (y, x) cell (NaN where no ranked point) and its point."""
    (x, y), values = report["figure"]["settings"], report["figure"]["values"]
    keys = {n: [value_key(v) for v in values[n]] for n in (x, y)}
    grid = np.full((len(values[y]), len(values[x])), np.nan)
    cells: list[list[dict | None]] = [[None] * len(values[x]) for _ in values[y]]
    for p in report["points"]:
        j, i = (
            keys[x].index(value_key(p["settings"].get(x))),
            keys[y].index(value_key(p["settings"].get(y))),
        )
        cells[i][j] = p
        if p["ranked"]:
            grid[i, j] = p["mean"]
    return grid, cells


def _heatmap(fig, report: dict) -> None:
    import matplotlib
    from matplotlib.patches import Rectangle

    (x, y), values = report["figure"]["settings"], report["figure"]["values"]
    grid, cells = heatmap_grid(report)
    ax = fig.subplots()
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, aspect="auto", origin="lower")
    lo, hi = np.nanmin(grid), np.nanmax(grid)
    for i, row in enumerate(cells):
        for j, p in enumerate(row):
            if p is None or not p["ranked"]:
                ax.text(j, i, "—" if p is None else "incomplete", ha="center", va="center")
                continue
            dark = hi == lo or (p["mean"] - lo) / (hi - lo) < 0.5  # viridis is dark at the bottom
            label = f"{p['mean']:.4g}".replace("-", "−") + f"\n#{p['rank']}"
            ax.text(j, i, label, ha="center", va="center", color="white" if dark else "black")
            if p["best"]:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="red", lw=2.5))
    ax.set_xticks(range(len(values[x])), [as_given(v) for v in values[x]])
    ax.set_yticks(range(len(values[y])), [as_given(v) for v in values[y]])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    fig.colorbar(image, ax=ax, label=f"mean final {report['metric']['label']} over seeds")


def _panels(fig, report: dict) -> None:
    names, values = report["figure"]["settings"], report["figure"]["values"]
    ranked = [p for p in report["points"] if p["ranked"]]
    for ax, name in zip(fig.subplots(1, len(names), squeeze=False)[0], names):
        numeric = all(is_number(v) for v in values[name])
        # a numeric setting at its value; any other at its index among the values, in order
        at = {value_key(v): v if numeric else i for i, v in enumerate(values[name])}
        xs = [at[value_key(p["settings"].get(name))] for p in ranked]
        for x, p in zip(xs, ranked):
            finals = list(p["final"].values())
            ax.scatter([x] * len(finals), finals, s=12, color="C0", alpha=0.45, lw=0)
        ax.scatter(xs, [p["mean"] for p in ranked], marker="D", color="C1")
        best = [(x, p["mean"]) for x, p in zip(xs, ranked) if p["best"]]
        ax.scatter(*zip(*best), marker="*", s=220, color="C3")
        if numeric and log_axis(values[name]):
            ax.set_xscale("log")
        elif not numeric:
            ax.set_xticks(range(len(values[name])), [as_given(v) for v in values[name]])
            ax.set_xlim(-0.5, len(values[name]) - 0.5)
        ax.set_xlabel(name)
        ax.set_ylabel(f"final {report['metric']['label']}")
        ax.grid(alpha=0.3)
    fig.legend(
        handles=[
            ax.scatter([], [], s=12, color="C0", alpha=0.45, lw=0, label="one seed"),
            ax.scatter([], [], marker="D", color="C1", label="mean over seeds"),
            ax.scatter([], [], marker="*", s=220, color="C3", label="top 3 (by mean)"),
        ],
        loc="outside lower center",
        ncols=3,
        frameon=False,
    )


def plot_sweep(report: dict, stem: Path) -> list[Path]:
    """Draw the layout report["figure"] names; save stem.png (dpi 150) and stem.svg."""
    from matplotlib.figure import Figure

    fig_info = report["figure"]
    if fig_info["layout"] == "heatmap":
        nx, ny = (len(fig_info["values"][n]) for n in fig_info["settings"])
        fig = Figure(
            figsize=(max(5.0, 1.3 * nx + 2.5), max(3.5, 0.9 * ny + 1.8)), layout="constrained"
        )
        _heatmap(fig, report)
    else:
        fig = Figure(figsize=(max(5.0, 4.5 * len(fig_info["settings"])), 4.5), layout="constrained")
        _panels(fig, report)
    fig.suptitle(
        f"Sweep: {report['env']}, {report['algo']} (preset {report['preset']}), "
        f"{len(report.get('seeds') or [])} seeds"
    )
    return save_figure(fig, stem)
