"""Drawings of recorded episodes: spread (paper Fig. 8) and target engagement (Fig. 5, 7).

Everything here takes numpy arrays (an `Episode`) and computes nothing in JAX: record an episode
with any policy (`pdgn render` replays a run's greedy evaluation), then draw frames, a GIF
(matplotlib's Agg canvas and PillowWriter, no ffmpeg) or a still PNG. matplotlib is used through
its object API (no pyplot, no global backend state), as in `pdgn_jax/plots.py`.

Frame t shows the state s_t and what the agents do in it: the fire rays are the shots of the
action a_t, which the env resolves on exactly this geometry; the reward in the title is the
episode reward so far (Σ_{u<t} of the mean over agents of r_u). The last frame is the final s_T.
Each figure has the map on the left and a side panel (legend, per-step tallies) on the right, so
that no legend covers the action.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from envs_jax.fire import FRATRICIDE, HIT, MISS, NO_FIRE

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


# SPREAD (paper Fig. 8)
def draw_spread(canvas: Canvas, episode: Episode, t: int) -> None:
    """Agents (lavender, to scale, red edge while colliding) with their trails, landmarks (black,
    to scale), the neighbour graph C, and a dotted line from each landmark to its nearest agent
    (the distances of MPE's global coverage term, Fig. 8)."""
    from matplotlib.patches import Circle

    c, s, ax = episode.config, episode.states, _clear(canvas)
    pos, landmarks = s["agent_pos"][t], s["landmark_pos"][t]
    n = pos.shape[0]
    everything = np.concatenate([s["agent_pos"].reshape(-1, 2), s["landmark_pos"].reshape(-1, 2)])
    reach = max(c.spawn_range, float(np.max(np.abs(everything)))) + 2 * c.landmark_size
    ax.set_xlim(-reach, reach)  # fixed over the episode
    ax.set_ylim(-reach, reach)
    ax.grid(alpha=0.25)
    r = c.spawn_range
    ax.add_patch(_rect(-r, -r, 2 * r, 2 * r, edgecolor="0.7", lw=0.8, ls=":", fill=False))

    nearest = np.argmin(np.linalg.norm(landmarks[:, None] - pos[None], axis=-1), axis=1)
    _segments(ax, landmarks, pos[nearest], colors="0.4", linewidths=0.9, linestyles=":", zorder=1)
    for centre in landmarks:
        ax.add_patch(Circle(centre, c.landmark_size, color="black", alpha=0.85, zorder=2))
    trail = s["agent_pos"][: t + 1]
    for i in range(n):
        ax.plot(trail[:, i, 0], trail[:, i, 1], color=_trail(i), lw=1.1, alpha=0.75, zorder=3)
    e = graph_edges(episode.neighbors[t], episode.neighbor_mask[t])
    _segments(ax, pos[e[:, 0]], pos[e[:, 1]], colors=NEIGHBOUR, linewidths=1.3, linestyles="--")
    gap = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    np.fill_diagonal(gap, np.inf)
    colliding = np.any(gap < 2 * c.agent_size, axis=1)  # MPE's collision test
    for i in range(n):
        edge = RED if colliding[i] else _trail(i)
        ax.add_patch(
            Circle(pos[i], c.agent_size, facecolor=AGENT_FILL, edgecolor=edge, lw=1.6, zorder=5)
        )

    reward = float(np.sum(episode.reward[:t]))
    _title(canvas, episode, f"step {t}/{episode.num_steps} · episode reward {reward:.2f}")
    _legend(
        canvas,
        [
            _marker("o", AGENT_FILL, "agent (edge: its trail)", edge=_trail(0), size=10),
            _marker("o", AGENT_FILL, "agent in collision", edge=RED, size=10),
            _marker("o", "black", "landmark", size=13),
            _line(NEIGHBOUR, f"neighbour link (R_com {c.comm_radius:g})", ls="--"),
            _line("0.4", "landmark → nearest agent", ls=":"),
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


# ENGAGEMENT (paper Fig. 5 and 7)
def draw_engagement(canvas: Canvas, episode: Episode, t: int) -> None:
    """Targets (hollow circles of radius R_task coloured by id with their HP beside them;
    destroyed ones grey, dashed and crossed), agents (filled markers shaped by type, coloured by
    their assigned target, heading arrows), neighbour links, the fire rays of a_t, obstacles and
    the map boundary; the side panel has Fig. 7's legend (HP and agents assigned / demand per
    target) and this step's shot outcomes."""
    from matplotlib.patches import Circle

    c, ax = episode.config, _clear(canvas)
    s = {k: v[t] for k, v in episode.states.items()}
    m, size = s["target_pos"].shape[0], c.map_size
    pad = 0.02 * size
    ax.set_xlim(-pad, size + pad)
    ax.set_ylim(-pad, size + pad)
    ax.add_patch(_rect(0, 0, size, size, edgecolor="black", lw=1.2, fill=False))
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
    _segments(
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
        _segments(ax, pos[fired], pos[fired] + ray, colors=RED, linewidths=1.3, zorder=6)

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
    _title(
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
            _marker(
                "o", "none", f"T{k}: {text if alive[k] else 'destroyed'}", edge=colours[k], size=11
            )
        )
    for typ, marker in enumerate(TYPE_MARKERS):
        handles.append(_marker(marker, "white", f"type {typ}{_may_engage(episode, typ)}"))
    handles += [
        _marker("o", GREY, "agent colour: its target (grey: none)"),
        _line(NEIGHBOUR, f"neighbour link (R_com {c.comm_radius:g} m)", ls="--"),
        _line(RED, f"fire ray (R_hit {c.hit_range:g} m)"),
        _marker("o", "0.6", "obstacle", edge="0.6", size=11),
    ]
    _legend(canvas, handles, "targets: HP, agents assigned/demand")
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


# SHARED PIECES
def _clear(canvas: Canvas):
    canvas.map.cla()
    canvas.side.cla()
    canvas.side.axis("off")
    canvas.map.set_aspect("equal")
    canvas.map.tick_params(labelsize=8)
    return canvas.map


def _title(canvas: Canvas, episode: Episode, line: str) -> None:
    # a figure title, centred over map and side panel: a long run label fits the figure's width
    canvas.fig.suptitle(f"{episode.label}\n{line}" if episode.label else line, fontsize=9.5)


def _legend(canvas: Canvas, handles, title: str) -> None:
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


def _segments(ax, starts, ends, **style) -> None:
    from matplotlib.collections import LineCollection

    if len(starts):
        ax.add_collection(LineCollection(np.stack([starts, ends], axis=1), **style))


def _rect(x, y, w, h, **style):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, zorder=0, **style)


def _marker(marker, fill, label, edge="black", size=7):
    from matplotlib.lines import Line2D

    return Line2D(
        [], [], ls="none", marker=marker, ms=size, mfc=fill, mec=edge, mew=1.5, label=label
    )


def _line(colour, label, ls="-"):
    from matplotlib.lines import Line2D

    return Line2D([], [], color=colour, ls=ls, lw=1.3, label=label)


def _trail(i: int) -> str:
    return TRAIL_COLOURS[i % len(TRAIL_COLOURS)]


# FIGURES, GIF, PNG
DRAW = {"spread": draw_spread, "engagement": draw_engagement}
FIGSIZE = {"spread": (8.0, 5.6), "engagement": (10.0, 6.8)}  # inches: map + side panel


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
