"""The Robot Soccer Goal drawing: the half pitch, the goal area and mouth, the keeper (with its
catch radius), the player (with its orientation and kick reach), the ball, their trails over the
episode's decision states, and the target of the action taken in state t."""

from __future__ import annotations

import numpy as np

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

KIND_LABELS = ("kick-to", "shoot goal (left)", "shoot goal (right)")
PITCH = "#e8f2e4"  # pale green, so that the white lines and the trails both read
BALL_TRAIL = "0.25"


def action_target(config, kind: int, param: np.ndarray) -> np.ndarray:
    """Where the macro-action kicks the ball to (envs_jax.goal.Goal.target, in numpy)."""
    if kind == 0:
        x, y = param[0], param[1]
        return np.array([x, y if config.kick_to_uses_y else x])
    y = param[2] if kind == 1 else param[3]
    return np.array([config.half_length + config.ball_size, y])


def describe(config, kind: int, param: np.ndarray) -> str:
    """The action in words, with its parameters (env units, clipped)."""
    if kind == 0:
        x, y = param[0], param[1]
        to = f"({x:.2f}, {y:.2f})" if config.kick_to_uses_y else f"({x:.2f}, {x:.2f})"
        quirk = "" if config.kick_to_uses_y else "\n(the original passes only x on)"
        return f"kick-to x {x:.2f}, y {y:.2f}\n→ towards {to}{quirk}"
    x, y = action_target(config, kind, param)
    return f"{KIND_LABELS[kind]}: y {y:.2f}\n→ at ({x:.2f}, {y:.2f})"


def draw_goal(canvas: Canvas, episode: Episode, t: int) -> None:
    """State t of a Goal episode (sizes to scale), with the action a_t and its target."""
    from matplotlib.patches import Circle

    c, s, ax = episode.config, episode.states, clear_axes(canvas)
    h, w, g = c.half_length, c.pitch_width / 2, c.goal_width / 2
    ax.set_xlim(-1.5, h + c.goal_depth + 1.5)
    ax.set_ylim(-w - 1.5, w + 1.5)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.add_patch(rect(0, -w, h, 2 * w, facecolor=PITCH, edgecolor="0.3", lw=1.2))
    box = c.goal_area_width / 2
    ax.add_patch(rect(h - c.goal_area_length, -box, c.goal_area_length, 2 * box, fill=False,
                      edgecolor="0.5", lw=0.8))  # fmt: skip
    ax.add_patch(rect(h, -g, c.goal_depth, 2 * g, facecolor="0.92", edgecolor="black", lw=1.6,
                      hatch="///"))  # fmt: skip

    player, keeper, ball = s["player_pos"][t], s["keeper_pos"][t], s["ball_pos"][t]
    trail = slice(0, t + 1)
    ax.plot(*s["ball_pos"][trail].T, color=BALL_TRAIL, lw=1.0, ls=":", marker=".", ms=3)
    ax.plot(*s["player_pos"][trail].T, color="C0", lw=1.0, alpha=0.8)
    ax.plot(*s["keeper_pos"][trail].T, color=RED, lw=1.0, alpha=0.8)
    ax.add_patch(Circle(keeper, c.catchable, fill=False, edgecolor=RED, ls="--", lw=0.9))
    ax.add_patch(Circle(keeper, c.player_size, facecolor=RED, edgecolor="black", lw=1.0))
    ax.add_patch(Circle(player, c.kickable, fill=False, edgecolor="C0", ls=":", lw=0.9))
    ax.add_patch(Circle(player, c.player_size, facecolor=AGENT_FILL, edgecolor="C0", lw=1.4))
    for pos, angle, colour in (
        (player, s["player_orientation"][t], "C0"),
        (keeper, s["keeper_orientation"][t], "black"),
    ):
        tip = pos + 1.4 * c.player_size * np.array([np.cos(angle), np.sin(angle)])
        ax.plot([pos[0], tip[0]], [pos[1], tip[1]], color=colour, lw=1.6)
    ax.add_patch(Circle(ball, c.ball_size, facecolor="black", edgecolor="black", zorder=6))

    acting = t < episode.num_steps
    if acting:
        kind = int(episode.steps["kind"][t].reshape(-1)[0])
        param = np.asarray(episode.steps["param"][t]).reshape(-1)
        target = action_target(c, kind, param)
        ax.plot(*np.stack([ball, target]).T, color="C2", lw=1.2, ls="--")
        ax.plot(*target, marker="x", color="C2", ms=9, mew=2.2, ls="none")

    reward = float(np.sum(episode.reward[:t]))
    set_title(canvas, episode, f"action {t}/{episode.num_steps} · return so far {reward:.2f}")
    side_legend(
        canvas,
        [
            marker_handle("o", AGENT_FILL, "player (line: orientation)", edge="C0", size=10),
            line_handle("C0", f"kick reach ({c.kickable:g} m)", ls=":"),
            marker_handle("o", RED, "keeper", size=10),
            line_handle(RED, f"catch radius ({c.catchable:g} m)", ls="--"),
            marker_handle("o", "black", "ball", size=6),
            line_handle(BALL_TRAIL, "ball at each decision", ls=":"),
            marker_handle("x", "C2", "target of the action", edge="C2", size=8),
        ],
        "to scale",
    )
    lines = ["action: " + (describe(c, kind, param) if acting else "- (final state)")]
    if "substeps" in episode.steps and acting:
        lines.append(f"sub-steps it ran: {int(np.asarray(episode.steps['substeps'])[t])}")
    last = f"{float(episode.reward[t - 1]):.2f}" if t else "-"
    lines.append(f"last reward: {last}")
    canvas.side.text(
        0.0, 0.0, "\n".join(lines), transform=canvas.side.transAxes, fontsize=8, va="bottom"
    )
