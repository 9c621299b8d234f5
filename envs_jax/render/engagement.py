"""The engagement drawing (paper Fig. 5 and 7): targets with HP, typed agents, fire rays."""

from __future__ import annotations

import numpy as np

from envs_jax.fire import FRATRICIDE, HIT, MISS, NO_FIRE
from envs_jax.render.common import (
    ARROW_FRACTION,
    GREY,
    NEIGHBOUR,
    RED,
    TARGET_COLOURS,
    TYPE_MARKERS,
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
)


# ENGAGEMENT (paper Fig. 5 and 7)
def draw_engagement(canvas: Canvas, episode: Episode, t: int) -> None:
    """Targets (hollow circles of radius R_task coloured by id with their HP beside them;
    destroyed ones grey, dashed and crossed), agents (filled markers shaped by type, coloured by
    their assigned target, heading arrows), neighbour links, the fire rays of a_t, obstacles and
    the map boundary; the side panel has Fig. 7's legend (HP and agents assigned / demand per
    target) and this step's shot outcomes."""
    from matplotlib.patches import Circle

    c, ax = episode.config, clear_axes(canvas)
    s = {k: v[t] for k, v in episode.states.items()}
    m, size = s["target_pos"].shape[0], c.map_size
    pad = 0.02 * size
    ax.set_xlim(-pad, size + pad)
    ax.set_ylim(-pad, size + pad)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.add_patch(rect(0, 0, size, size, edgecolor="black", lw=1.2, fill=False))
    for centre, radius in zip(s["obstacle_pos"], s["obstacle_radius"]):
        ax.add_patch(Circle(centre, radius, color="0.6", alpha=0.85, lw=0, zorder=1))

    alive = s["target_alive"].astype(bool)
    colours = [TARGET_COLOURS[k % len(TARGET_COLOURS)] if alive[k] else GREY for k in range(m)]
    for k in range(m):
        centre = s["target_pos"][k]
        ax.add_patch(
            Circle(
                centre,
                c.target_radius,
                fill=False,
                edgecolor=colours[k],
                lw=2.0,
                ls="-" if alive[k] else "--",
                zorder=4,
            )
        )
        if not alive[k]:
            ax.plot(*centre, marker="x", color=GREY, ms=9, mew=2, zorder=4)
        label = f"T{k}: {int(s['target_hp'][k])}"
        _target_label(ax, s["target_pos"], k, label, colours[k], c, s["agent_pos"])

    pos, heading, speed = s["agent_pos"], s["agent_heading"], s["agent_speed"]
    e = graph_edges(episode.neighbors[t], episode.neighbor_mask[t])
    segments(
        ax,
        pos[e[:, 0]],
        pos[e[:, 1]],
        colors=NEIGHBOUR,
        linewidths=0.7,
        linestyles="--",
        alpha=0.8,
        zorder=2,
    )
    fired = _fired(episode, t)
    if fired.any():
        aim = heading[fired] + episode.steps["param"][t][fired]
        ray = c.hit_range * np.stack([np.cos(aim), np.sin(aim)], axis=-1)
        segments(ax, pos[fired], pos[fired] + ray, colors=RED, linewidths=1.3, zorder=6)

    assigned = s["assignment"]
    has = (assigned >= 0) & alive[np.maximum(assigned, 0)]
    agent_colour = np.array([colours[a] if ok else GREY for a, ok in zip(assigned, has)])
    length = ARROW_FRACTION * size * speed / c.v_max
    arrow = length[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    ax.quiver(
        pos[:, 0],
        pos[:, 1],
        arrow[:, 0],
        arrow[:, 1],
        color=agent_colour,
        angles="xy",
        scale_units="xy",
        scale=1,
        width=0.003,
        headwidth=4,
        headlength=4.5,
        zorder=7,
    )
    for typ, marker in enumerate(TYPE_MARKERS):
        sel = s["agent_type"] == typ
        ax.scatter(
            pos[sel, 0],
            pos[sel, 1],
            s=28,
            marker=marker,
            c=agent_colour[sel],
            edgecolors="black",
            linewidths=0.5,
            zorder=8,
        )

    phase = ""
    if getattr(c, "mission", False):  # Fig. 7: the algorithm phase
        phase = " · rally (CPPC-GS)" if int(s["rally_left"]) > 0 else " · engage"
    reward = float(np.sum(episode.reward[:t]))
    set_title(
        canvas,
        episode,
        f"step {t}/{episode.num_steps} · t = {t * c.dt:.2f} s · targets alive "
        f"{int(alive.sum())}/{m}{phase} · episode reward {reward:.1f}",
    )
    demand, full_hp = np.asarray(c.demand), np.asarray(c.target_hp)
    handles = []
    for k in range(m):
        load = int(np.sum(has & (assigned == k)))
        text = f"HP {int(s['target_hp'][k])}/{full_hp[k]}, agents {load}/{demand[k]}"
        handles.append(
            marker_handle(
                "o", "none", f"T{k}: {text if alive[k] else 'destroyed'}", edge=colours[k], size=11
            )
        )
    for typ, marker in enumerate(TYPE_MARKERS):
        handles.append(marker_handle(marker, "white", f"type {typ}{_may_engage(episode, typ)}"))
    handles += [
        marker_handle("o", GREY, "agent colour: its target (grey: none)"),
        line_handle(NEIGHBOUR, f"neighbour link (R_com {c.comm_radius:g} m)", ls="--"),
        line_handle(RED, f"fire ray (R_hit {c.hit_range:g} m)"),
        marker_handle("o", "0.6", "obstacle", edge="0.6", size=11),
    ]
    side_legend(canvas, handles, "targets: HP, agents assigned/demand")
    if t < episode.num_steps and "fire_outcome" in episode.steps:
        outcome = episode.steps["fire_outcome"][t]
        tally = "\n".join(
            f"  {name}: {int(np.sum(outcome == code))}"
            for code, name in ((HIT, "hit"), (MISS, "miss"), (FRATRICIDE, "fratricide"))
        )
        canvas.side.text(
            0.0,
            0.0,
            f"shots this step:\n{tally}",
            transform=canvas.side.transAxes,
            fontsize=8,
            va="bottom",
        )


def _fired(episode: Episode, t: int) -> np.ndarray:
    """bool[N]: the agents whose action a_t was a shot (none at the final state, none in a
    rally, where the env ignores the actions)."""
    if t >= episode.num_steps or "fire_outcome" not in episode.steps:
        return np.zeros(episode.states["agent_pos"].shape[1], bool)
    return episode.steps["fire_outcome"][t] != NO_FIRE


def _target_label(ax, centres, k, text, colour, config, agents) -> None:
    """Write `text` beside target k: of 8 sides, one inside the map, clear of the other targets,
    covering the fewest agents; upper right unless that covers a crowd (labels that jump every
    frame are hard to read)."""
    angles = np.pi / 4 * np.array([1, 3, 7, 5, 0, 2, 4, 6])  # upper right first
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    anchors = centres[k] + (config.target_radius + 0.02 * config.map_size) * dirs
    ha = np.where(dirs[:, 0] > 0.3, "left", np.where(dirs[:, 0] < -0.3, "right", "center"))
    va = np.where(dirs[:, 1] > 0.3, "bottom", np.where(dirs[:, 1] < -0.3, "top", "center"))
    # the text's box in metres (8 pt on the default figure), from its alignment point
    width, height = 0.13 * config.map_size, 0.04 * config.map_size
    lo = anchors - np.stack(
        [
            np.select([ha == "left", ha == "right"], [0, width], width / 2),
            np.select([va == "bottom", va == "top"], [0, height], height / 2),
        ],
        axis=1,
    )
    hi = lo + [width, height]
    inside = np.all((lo > 0) & (hi < config.map_size), axis=1)

    def covered(points, grow):  # [8]: how many points lie in each box grown by `grow`
        if not len(points):
            return np.zeros(len(dirs))
        within = (points[None] > lo[:, None] - grow) & (points[None] < hi[:, None] + grow)
        return np.sum(np.all(within, axis=-1), axis=1)

    others = np.delete(centres, k, axis=0)
    score = 100.0 * inside - 10.0 * covered(others, config.target_radius)
    score -= covered(agents, 0.01 * config.map_size)
    score[0] += 2.0  # keep the default side unless it hides three agents more
    best = int(np.argmax(score))
    ax.text(
        *anchors[best],
        text,
        ha=ha[best],
        va=va[best],
        fontsize=8,
        color=colour,
        fontweight="bold",
        zorder=9,
        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85},
    )


def _may_engage(episode: Episode, typ: int) -> str:
    if episode.authorized is None:
        return ""
    members = np.flatnonzero(episode.states["agent_type"][0] == typ)
    if not members.size:
        return " (none in this run)"
    allowed = np.flatnonzero(episode.authorized[members[0]])
    return f": may engage {', '.join(f'T{k}' for k in allowed)}"
