"""The 65-dim engagement observation (paper §4.1.2: "13 × 5"; SPEC §5.2)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs_jax.core import float_dtype
from envs_jax.engagement_dynamics import wrap_angle

OBS_COLUMNS = 5  # x, y, speed, heading, radius
OBS_FIXED_ROWS = 6  # assigned target, 2 obstacles, 2 other targets, ego
ROW_ASSIGNED, ROW_OBSTACLES, ROW_TARGETS, ROW_EGO, ROW_NEIGHBORS = 0, 1, 3, 5, 6
OBS_FRAMES = ("world", "ego")


def assigned_target(state):
    """(index i32[N] clamped to ≥ 0, has bool[N]: the agent has an alive assigned target)."""
    a = state.assignment
    idx = jnp.maximum(a, 0)
    return idx, (a >= 0) & state.target_alive[idx]


def nearest(dist, k):
    """The k smallest finite entries per row: (idx i32[N, k], valid bool[N, k]), nearest first;
    rows with fewer entries are padded with index 0, valid False. dist: f[N, X] (inf = absent)."""
    n, x = dist.shape
    kk = min(k, x)
    if kk == 0:
        return jnp.zeros((n, k), jnp.int32), jnp.zeros((n, k), bool)
    neg, idx = jax.lax.top_k(-dist, kk)
    valid = jnp.isfinite(neg)
    pad = k - kk
    idx = jnp.concatenate([idx.astype(jnp.int32), jnp.zeros((n, pad), jnp.int32)], axis=1)
    valid = jnp.concatenate([valid, jnp.zeros((n, pad), bool)], axis=1)
    return idx, valid


def observe(config, state, neighbors, mask) -> jax.Array:
    """f[N, 5·(6 + K)] (65 for K = 7) = rows × 5 columns, flattened row-major (row r is
    obs[:, 5r:5r+5]).

    Rows: 0 the assigned target; 1–2 the two nearest obstacles (by distance to the surface);
    3–4 the two nearest other alive targets; 5 the ego; 6… the graph C's neighbours, nearest first.
    Columns:
      x, y    the object's position minus the ego's, divided by map_size (ego row: its absolute
              position / map_size, in [0, 1]);
      speed   / v_max (targets: |velocity|; obstacles: 0);
      heading the absolute direction of motion wrapped to [−π, π), divided by π (targets: their
              velocity's direction, 0 at rest; obstacles: 0). Absolute, not ego-relative, because
              x, y are world-frame too and the ego row carries θ;
      radius  / R_hit (UAV 0.02, target 0.3, obstacle 0.2–0.6): never 0 in a present row, so it
              doubles as a presence flag.
    Absent rows (no alive assigned target, fewer obstacles/targets, empty neighbour slots) are 0.

    `config.obs_frame = "ego"` (not the paper's) turns every row but the ego's into the agent's
    own frame: x, y rotated by −θ (x ahead, y to the left) and headings minus θ, wrapped, so
    that an object dead ahead reads (d, 0, ·, 0 if it flies the same way) and the aim φ at it is
    atan2(y, x). A target at rest and an obstacle keep heading 0. The ego row stays absolute
    (position and θ in the world frame: what places the agent against the walls).
    """
    c = config
    dt = float_dtype()
    pos, n = state.agent_pos, state.agent_pos.shape[0]
    scale = jnp.asarray(
        [1 / c.map_size, 1 / c.map_size, 1 / c.v_max, 1 / jnp.pi, 1 / c.hit_range], dt
    )

    ego_frame = c.obs_frame == "ego"

    def rows(rel, speed, heading, radius, present, turn=ego_frame, moving=None):
        """rel f[N, R, 2], speed/heading/radius f[N, R] or broadcastable -> f[N, R, 5]; `turn`:
        into the ego frame (headings only where `moving`, default everywhere)."""
        shape = rel.shape[:2]
        if turn:  # the world frame computes no trigonometry
            cos, sin = jnp.cos(state.agent_heading)[:, None], jnp.sin(state.agent_heading)[:, None]
            x, y = rel[..., 0], rel[..., 1]
            rel = jnp.stack([cos * x + sin * y, cos * y - sin * x], axis=-1)
            relative = jnp.broadcast_to(heading, shape) - state.agent_heading[:, None]
            heading = relative if moving is None else jnp.where(moving, relative, 0.0)
        cols = [rel[..., 0], rel[..., 1]] + [
            jnp.broadcast_to(x, shape).astype(dt) for x in (speed, wrap_angle(heading), radius)
        ]
        out = jnp.stack(cols, axis=-1) * scale
        return jnp.where(present[..., None], out, 0.0)

    t_speed = jnp.sqrt(jnp.sum(state.target_vel**2, axis=-1))
    t_heading = jnp.where(
        t_speed > 0, jnp.arctan2(state.target_vel[:, 1], state.target_vel[:, 0]), 0.0
    )
    t_rel = state.target_pos[None, :, :] - pos[:, None, :]  # [N, M, 2]
    idx, has = assigned_target(state)
    assigned = rows(
        t_rel[jnp.arange(n), idx][:, None],
        t_speed[idx][:, None],
        t_heading[idx][:, None],
        c.target_radius,
        has[:, None],
        moving=t_speed[idx][:, None] > 0,
    )
    o_rel = state.obstacle_pos[None, :, :] - pos[:, None, :]  # [N, O, 2]
    if state.obstacle_pos.shape[0]:
        o_gap = jnp.sqrt(jnp.sum(o_rel**2, axis=-1)) - state.obstacle_radius[None, :]
        o_idx, o_ok = nearest(o_gap, 2)
        o_rows = rows(
            jnp.take_along_axis(o_rel, o_idx[..., None], axis=1),
            0.0,
            0.0,
            state.obstacle_radius[o_idx],
            o_ok,
            moving=False,
        )
    else:
        o_rows = jnp.zeros((n, 2, OBS_COLUMNS), dt)
    t_dist = jnp.sqrt(jnp.sum(t_rel**2, axis=-1))
    m = state.target_pos.shape[0]
    other = state.target_alive[None, :] & (
        jnp.arange(m)[None, :] != jnp.where(has, idx, -1)[:, None]
    )
    ot_idx, ot_ok = nearest(jnp.where(other, t_dist, jnp.inf), 2)
    ot_rows = rows(
        jnp.take_along_axis(t_rel, ot_idx[..., None], axis=1),
        t_speed[ot_idx],
        t_heading[ot_idx],
        c.target_radius,
        ot_ok,
        moving=t_speed[ot_idx] > 0,
    )
    ego = rows(
        pos[:, None],
        state.agent_speed[:, None],
        state.agent_heading[:, None],
        c.agent_radius,
        jnp.ones((n, 1), bool),
        turn=False,
    )
    nb = rows(
        pos[neighbors] - pos[:, None, :],
        state.agent_speed[neighbors],
        state.agent_heading[neighbors],
        c.agent_radius,
        mask,
    )
    obs = jnp.concatenate([assigned, o_rows, ot_rows, ego, nb], axis=1)
    return obs.reshape(n, -1).astype(dt)
