"""The spread drawing (paper Fig. 8): agents, landmarks, trails and the neighbour graph."""

from __future__ import annotations

import numpy as np

from envs_jax.render.common import (
    AGENT_FILL,
    NEIGHBOUR,
    RED,
    Canvas,
    Episode,
    clear_axes,
    graph_edges,
    line_handle,
    marker_handle,
    rect,
    segments,
    set_title,
    side_legend,
    trail_colour,
)


# SPREAD (paper Fig. 8)
def draw_spread(canvas: Canvas, episode: Episode, t: int) -> None:
    """Agents (lavender, to scale, red edge while colliding) with their trails, landmarks (black,
    to scale), the neighbour graph C, and a dotted line from each landmark to its nearest agent
    (the distances of MPE's global coverage term, Fig. 8)."""
    from matplotlib.patches import Circle

    c, s, ax = episode.config, episode.states, clear_axes(canvas)
    pos, landmarks = s["agent_pos"][t], s["landmark_pos"][t]
    n = pos.shape[0]
    everything = np.concatenate([s["agent_pos"].reshape(-1, 2), s["landmark_pos"].reshape(-1, 2)])
    reach = max(c.spawn_range, float(np.max(np.abs(everything)))) + 2 * c.landmark_size
    ax.set_xlim(-reach, reach)  # fixed over the episode
    ax.set_ylim(-reach, reach)
    ax.set_xlabel("x (MPE world units)", fontsize=8)
    ax.set_ylabel("y", fontsize=8)
    ax.grid(alpha=0.25)
    r = c.spawn_range
    ax.add_patch(rect(-r, -r, 2 * r, 2 * r, edgecolor="0.7", lw=0.8, ls=":", fill=False))

    nearest = np.argmin(np.linalg.norm(landmarks[:, None] - pos[None], axis=-1), axis=1)
    segments(ax, landmarks, pos[nearest], colors="0.4", linewidths=0.9, linestyles=":", zorder=1)
    for centre in landmarks:
        ax.add_patch(Circle(centre, c.landmark_size, color="black", alpha=0.85, zorder=2))
    trail = s["agent_pos"][: t + 1]
    for i in range(n):
        ax.plot(trail[:, i, 0], trail[:, i, 1], color=trail_colour(i), lw=1.1, alpha=0.75, zorder=3)
    e = graph_edges(episode.neighbors[t], episode.neighbor_mask[t])
    segments(ax, pos[e[:, 0]], pos[e[:, 1]], colors=NEIGHBOUR, linewidths=1.3, linestyles="--")
    gap = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    np.fill_diagonal(gap, np.inf)
    colliding = np.any(gap < 2 * c.agent_size, axis=1)  # MPE's collision test
    for i in range(n):
        edge = RED if colliding[i] else trail_colour(i)
        ax.add_patch(
            Circle(pos[i], c.agent_size, facecolor=AGENT_FILL, edgecolor=edge, lw=1.6, zorder=5)
        )

    reward = float(np.sum(episode.reward[:t]))
    set_title(canvas, episode, f"step {t}/{episode.num_steps} · episode reward {reward:.2f}")
    side_legend(
        canvas,
        [
            marker_handle(
                "o", AGENT_FILL, "agent (edge: its trail)", edge=trail_colour(0), size=10
            ),
            marker_handle("o", AGENT_FILL, "agent in collision", edge=RED, size=10),
            marker_handle("o", "black", "landmark", size=13),
            line_handle(NEIGHBOUR, f"neighbour link (R_com {c.comm_radius:g})", ls="--"),
            line_handle("0.4", "landmark → nearest agent", ls=":"),
        ],
        "circles to scale",
    )
    canvas.side.text(
        0.0,
        0.0,
        f"collisions now: {int(colliding.sum())} agents\n"
        f"links in C: {len(e)}\nlast step's reward\n(mean over agents): "
        + (f"{float(episode.reward[t - 1]):.3f}" if t else "-"),
        transform=canvas.side.transAxes,
        fontsize=8,
        va="bottom",
    )
