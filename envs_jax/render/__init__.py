"""Drawings of recorded episodes: spread (paper Fig. 8), target engagement (Fig. 5, 7) and
Platform (Masson et al. 2016).

Everything here takes numpy arrays (an `Episode`) and computes nothing in JAX: record an episode
with any policy (`pdgn render` replays a run's greedy evaluation), then draw frames, a GIF
(matplotlib's Agg canvas and PillowWriter, no ffmpeg) or a still PNG. matplotlib is used through
its object API (no pyplot, no global backend state), as in `pdgn_jax/report/plots.py`.

Frame t shows the state s_t and what the agents do in it: the fire rays are the shots of the
action a_t, which the env resolves on exactly this geometry; the reward in the title is the
episode reward so far (Σ_{u<t} of the mean over agents of r_u). The last frame is the final s_T.
Each figure has the map on the left and a side panel (legend, per-step tallies) on the right, so
that no legend covers the action.
"""

from __future__ import annotations

from pathlib import Path

from envs_jax.render.common import RED, Canvas, Episode, frame_indices, graph_edges
from envs_jax.render.engagement import draw_engagement
from envs_jax.render.goal import draw_goal
from envs_jax.render.platform import draw_platform
from envs_jax.render.spread import draw_spread

__all__ = [
    "RED",
    "Canvas",
    "Episode",
    "canvas",
    "draw",
    "draw_engagement",
    "draw_platform",
    "draw_goal",
    "draw_spread",
    "frame_indices",
    "graph_edges",
    "save_animation",
    "save_still",
]


# FIGURES, GIF, PNG
DRAW = {
    "spread": draw_spread,
    "engagement": draw_engagement,
    "platform": draw_platform,
    "goal": draw_goal,
}
FIGSIZE = {  # inches: map + side panel
    "spread": (8.0, 5.6),
    "engagement": (10.0, 6.8),
    "platform": (12.0, 2.9),
    "goal": (8.4, 6.4),
}


def canvas(episode: Episode) -> Canvas:
    """A figure on an Agg canvas with the map and side-panel axes for `episode`'s env."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if episode.env not in DRAW:
        raise ValueError(f"no drawing for env {episode.env!r}; valid: {', '.join(DRAW)}")
    fig = Figure(figsize=FIGSIZE[episode.env], layout="constrained")
    FigureCanvasAgg(fig)
    ax_map, ax_side = fig.subplots(1, 2, width_ratios=[2.6, 1])
    return Canvas(fig, ax_map, ax_side)


def draw(canvas: Canvas, episode: Episode, t: int) -> None:
    """Draw state t of `episode` (0 … T) onto `canvas`, replacing what it showed."""
    if not 0 <= t <= episode.num_steps:
        raise ValueError(f"frame {t} outside 0..{episode.num_steps}")
    DRAW[episode.env](canvas, episode, t)


def save_still(episode: Episode, path: Path, t: int | None = None, dpi: int = 110) -> Path:
    """State t (default: the final state s_T) as an image (PNG by the suffix of `path`)."""
    figure = canvas(episode)
    draw(figure, episode, episode.num_steps if t is None else t)
    figure.fig.savefig(path, dpi=dpi)
    return Path(path)


def save_animation(
    episode: Episode, path: Path, every: int = 1, fps: float = 10.0, dpi: int = 80
) -> list[int]:
    """A GIF of the states `frame_indices(T, every)`, at `fps`; returns those state indices."""
    from matplotlib.animation import PillowWriter

    frames = frame_indices(episode.num_steps, every)
    figure = canvas(episode)
    writer = PillowWriter(fps=fps)
    with writer.saving(figure.fig, str(path), dpi):
        for i, t in enumerate(frames):
            draw(figure, episode, t)
            writer.grab_frame()
            if i == 0:  # keep the first frame's layout: axes that move between frames jitter
                figure.fig.set_layout_engine("none")
    return frames
