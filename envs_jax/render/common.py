"""What the drawings share: colours, the recorded `Episode`, the figure `Canvas`, small artists."""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

# Fig. 5: targets in yellow, blue and green (a darker yellow, to read on white); then more.
TARGET_COLOURS = ("#e0b000", "#1f77b4", "#2ca02c", "#9467bd", "#17becf", "#e377c2", "#bcbd22")
GREY = "#9a9a9a"  # agents without an alive assigned target; destroyed targets
NEIGHBOUR = "#8c564b"  # Fig. 5: brown dashed neighbour links
RED = "#d62728"  # Fig. 5: fire rays; spread: agents in collision
TYPE_MARKERS = ("o", "^", "s")  # agent types 0, 1, 2 (their authorisation masks)
AGENT_FILL = "#b4a7d6"  # Fig. 8: lavender agents
TRAIL_COLOURS = ("C0", "C1", "C2", "C4", "C6", "C8", "C9", "C7")  # tab10 without red, brown
# An engagement heading arrow is this fraction of the map side at v_max and proportionally
# shorter when slower, so its length shows the speed: 3 m at 10 m/s on the 50 m map.
ARROW_FRACTION = 0.06


@dataclasses.dataclass(frozen=True)
class Episode:
    """One recorded episode of T steps and T + 1 states, numpy only.

    env: "spread" | "engagement"; config: the env's config dataclass (sizes, map, R_hit, …)
    states: the env state's fields with a leading [T+1] axis (s_0 … s_T): agent_pos f[T+1, N, 2], …
    neighbors i[T+1, N, K], neighbor_mask b[T+1, N, K]: the graph C of each state
    reward f[T]: the mean over agents of each step's reward
    steps: per-step arrays [T, …] of the action taken in s_t and what the env reported for it:
        kind i[T, N], param f[T, N] (the clipped parameter of the chosen kind), and for the
        engagement fire_outcome i[T, N] (the codes of envs_jax.fire)
    authorized: engagement b[N, M], which targets each agent may engage (labels the types)
    label: the first title line (e.g. run, seed and checkpoint)
    """

    env: str
    config: Any
    states: dict[str, np.ndarray]
    neighbors: np.ndarray
    neighbor_mask: np.ndarray
    reward: np.ndarray
    steps: dict[str, np.ndarray]
    authorized: np.ndarray | None = None
    label: str = ""

    @property
    def num_steps(self) -> int:
        return int(self.reward.shape[0])


class Canvas(NamedTuple):
    fig: Any  # matplotlib Figure on an Agg canvas
    map: Any  # the axes with the env
    side: Any  # the axes (frame off) holding the legend and tallies


def frame_indices(num_steps: int, every: int) -> list[int]:
    """The states an animation draws: every `every`-th from s_0, and always the final s_T."""
    if every < 1:
        raise ValueError(f"every={every} must be >= 1")
    frames = list(range(0, num_steps + 1, every))
    return frames if frames[-1] == num_steps else [*frames, num_steps]


def graph_edges(neighbors: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """i[E, 2]: each link of the (directed, K-nearest) graph C once, as an unordered pair."""
    n, k = neighbors.shape
    i = np.repeat(np.arange(n), k)[mask.ravel()]
    j = neighbors.ravel()[mask.ravel()]
    pairs = np.unique(np.sort(np.stack([i, j], axis=1), axis=1), axis=0)
    return pairs[pairs[:, 0] != pairs[:, 1]]


def clear_axes(canvas: Canvas):
    canvas.map.cla()
    canvas.side.cla()
    canvas.side.axis("off")
    canvas.map.set_aspect("equal")
    canvas.map.tick_params(labelsize=8)
    return canvas.map


def set_title(canvas: Canvas, episode: Episode, line: str) -> None:
    # a figure title, centred over map and side panel: a long run label fits the figure's width
    canvas.fig.suptitle(f"{episode.label}\n{line}" if episode.label else line, fontsize=9.5)


def side_legend(canvas: Canvas, handles, title: str) -> None:
    canvas.side.legend(
        handles=handles,
        loc="upper left",
        fontsize=8,
        frameon=False,
        title=title,
        title_fontsize=8,
        alignment="left",
        borderaxespad=0,
    )


def segments(ax, starts, ends, **style) -> None:
    from matplotlib.collections import LineCollection

    if len(starts):
        ax.add_collection(LineCollection(np.stack([starts, ends], axis=1), **style))


def rect(x, y, w, h, **style):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, zorder=0, **style)


def marker_handle(marker, fill, label, edge="black", size=7):
    from matplotlib.lines import Line2D

    return Line2D(
        [], [], ls="none", marker=marker, ms=size, mfc=fill, mec=edge, mew=1.5, label=label
    )


def line_handle(colour, label, ls="-"):
    from matplotlib.lines import Line2D

    return Line2D([], [], color=colour, ls=ls, lw=1.3, label=label)


def trail_colour(i: int) -> str:
    return TRAIL_COLOURS[i % len(TRAIL_COLOURS)]
