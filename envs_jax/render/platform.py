"""The Platform drawing: platforms, enemies, the player and its trail, the goal edge."""

from __future__ import annotations

import numpy as np

from envs_jax.platform import KIND_NAMES
from envs_jax.render.common import (
    AGENT_FILL,
    RED,
    Canvas,
    Episode,
    clear_axes,
    line_handle,
    marker_handle,
    rect,
    set_title,
    side_legend,
)

PLATFORM_FILL = "#8c6d46"  # earth brown
GOAL = "#2ca02c"
TRAIL = "C0"


# PLATFORM (Masson et al. 2016)
def draw_platform(canvas: Canvas, episode: Episode, t: int) -> None:
    """Platforms (brown), enemies (red boxes with an arrow along their walk), the player (a
    lavender box, to scale) and its positions after each macro-action so far (a dotted trail),
    the goal (the right edge of platform 3, green). The side panel names the action a_t taken in
    s_t, with its (clipped) parameter and range, and the player's progress."""
    from matplotlib.patches import Rectangle

    c, s, ax = episode.config, episode.states, clear_axes(canvas)
    pos, enemies, enemy_dx = s["player_pos"][t], s["enemy_pos"][t], s["enemy_dx"][t]
    top = c.platform_height + max(c.platform_y)
    high = max(top + 90.0, float(np.max(s["player_pos"][:, 1])) + c.player_size[1] + 10)
    low = min(0.0, c.lower_bound, float(np.min(s["player_pos"][:, 1])) - 5)
    ax.set_xlim(-15, c.total_width + 15)  # fixed over the episode
    ax.set_ylim(low, high)
    ax.set_xlabel("x (the original's pixels)", fontsize=8)
    ax.set_ylabel("y", fontsize=8)
    ax.grid(alpha=0.2)
    for x, y, w in zip(c.platform_x, c.platform_y, c.platform_width):
        ax.add_patch(rect(x, y, w, c.platform_height, facecolor=PLATFORM_FILL, edgecolor="black"))
    ax.axvline(c.right_bound, color=GOAL, lw=2.0, zorder=1)
    ax.text(c.right_bound - 4, high - 6, "goal", color=GOAL, fontsize=8, ha="right", va="top")
    ew, eh = c.enemy_size
    for (x, y), dx in zip(enemies, enemy_dx):
        ax.add_patch(Rectangle((x, y), ew, eh, facecolor=RED, edgecolor="black", lw=0.8, zorder=3))
        step = np.sign(dx) * ew  # an arrow one enemy wide, along its walk
        ax.annotate(
            "", (x + ew / 2 + step, y + eh + 6), (x + ew / 2, y + eh + 6),
            arrowprops=dict(arrowstyle="->", color=RED, lw=1.2),
        )  # fmt: skip
    trail = s["player_pos"][: t + 1] + np.asarray(c.player_size) / 2  # box centres
    ax.plot(trail[:, 0], trail[:, 1], ls=":", marker=".", color=TRAIL, lw=1.2, zorder=4)
    pw, ph = c.player_size
    ax.add_patch(Rectangle(pos, pw, ph, facecolor=AGENT_FILL, edgecolor=TRAIL, lw=1.6, zorder=5))

    reward = float(np.sum(episode.reward[:t]))
    set_title(canvas, episode, f"step {t}/{episode.num_steps} · episode reward {reward:.3f}")
    side_legend(
        canvas,
        [
            marker_handle("s", AGENT_FILL, "player", edge=TRAIL, size=9),
            marker_handle("s", RED, "enemy (arrow: its heading)", size=9),
            marker_handle("s", PLATFORM_FILL, "platform", size=9),
            line_handle(TRAIL, "player after each action", ls=":"),
            line_handle(GOAL, "goal: right edge"),
        ],
        "boxes to scale",
    )
    canvas.side.text(
        0.0, 0.0, _action_text(episode, t) + f"\nx = {pos[0]:.1f} of {c.right_bound:g}",
        transform=canvas.side.transAxes, fontsize=8, va="bottom",
    )  # fmt: skip


def _action_text(episode: Episode, t: int) -> str:
    """a_t as 'hop 300.0 (range 0–720)', or the end of the episode at the final state."""
    c = episode.config
    if t >= episode.num_steps:
        reached = episode.states["player_pos"][t][0] >= c.right_bound
        return "final state: " + ("goal reached" if reached else "episode over")
    kind = int(np.asarray(episode.steps["kind"])[t].ravel()[0])
    param = float(np.asarray(episode.steps["param"])[t].ravel()[0])
    low, high = c.param_min[kind], c.param_max[kind]
    return f"action: {KIND_NAMES[kind]} {param:.1f}\n(range {low:g}–{high:g})"
