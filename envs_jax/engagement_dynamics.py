"""Motion and layout of the engagement env (paper Eq. 9–10, §4.1.1, §4.1.3; SPEC §5.2):
UAV kinematics, target motion, spawning, agent types. Pure functions of arrays and the config."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax.core import float_dtype

NUM_TYPES = 3


def wrap_angle(x):
    """x wrapped into [−π, π)."""
    return (x + jnp.pi) % (2 * jnp.pi) - jnp.pi


def agent_types(n: int) -> np.ndarray:
    """i32[N]: equal consecutive blocks of types 0, 1, 2 (N = 60: 20 each; SPEC §5.2)."""
    return (np.arange(n) * NUM_TYPES // n).astype(np.int32)


def authorization(agent_type: jax.Array, num_targets: int) -> jax.Array:
    """bool[N, M] which targets each agent may engage. Type 0: all; type 1: target 0 and the
    odd-indexed ones; type 2: target 0 and the even-indexed ones ≥ 2. For M = 3 this is SPEC's
    {0,1,2}, {0,1}, {0,2}; for any M every target is open to type 0 and one other type."""
    k = jnp.arange(num_targets)[None, :]
    typ = jnp.asarray(agent_type)[:, None]
    odd = (k % 2) == 1
    return (typ == 0) | (k == 0) | ((typ == 1) & odd) | ((typ == 2) & ~odd)


def unicycle_step(pos, speed, heading, accel, omega, config):
    """Paper Eq. 9 under the Eq. 10 bounds: v first (clipped to [v_min, v_max]), then θ (with
    |ω| ≤ min(ω_max, v_new/R_min)), then the position with the new v and θ; then the boundary.

    Agents stay in [r, L − r]² (r the UAV radius): a coordinate that leaves is clamped and, if
    the step was heading out through that wall, the heading is mirrored in it (θ → π − θ for x,
    θ → −θ for y), so a UAV, which cannot hover, slides off the wall instead of pressing into it.
    An agent placed outside [r, L − r] by hand is pulled in, and keeps a heading that already
    points inwards (mirroring it would turn it outwards).

    pos: f[N, 2], speed, heading, accel, omega: f[N] -> (pos f[N, 2], speed f[N], heading f[N])
    """
    c = config
    accel = jnp.clip(accel, -c.a_max, c.a_max)
    speed = jnp.clip(speed + accel * c.dt, c.v_min, c.v_max)
    w_max = jnp.minimum(c.omega_max, speed / c.r_min)
    heading = heading + jnp.clip(omega, -w_max, w_max) * c.dt
    step = speed[:, None] * jnp.stack([jnp.cos(heading), jnp.sin(heading)], axis=-1) * c.dt
    raw = pos + step
    lo, hi = c.agent_radius, c.map_size - c.agent_radius
    new = jnp.clip(raw, lo, hi)
    outward = ((raw < lo) & (step < 0)) | ((raw > hi) & (step > 0))  # [N, 2]
    heading = jnp.where(outward[:, 0], jnp.pi - heading, heading)
    heading = jnp.where(outward[:, 1], -heading, heading)
    return new, speed, wrap_angle(heading)


def move_targets(key, config, pos, vel, alive, obstacle_pos, obstacle_radius, agent_pos):
    """Paper §4.1.3: "modified random trajectory dynamics wherein boundary repulsive forces,
    obstacle repulsive forces, and agent avoidance forces experience linear enhancement within
    designated buffer zones". Acceleration = N(0, σ²) per axis + Σ k·(B − gap)/B·(away) over the
    walls, obstacles and UAVs whose gap is below the zone width B (5, 2, 3 m), with the gap from
    the target's edge to the wall, to the obstacle's surface, to the UAV's centre: 0 at the zone's
    edge, k at contact, still growing past it. Then v ← v + a·dt clipped to |v| ≤ target_max_speed,
    p ← p + v·dt; the centre stays in [R_task, L − R_task]² (clamped, the velocity along a clamped
    axis zeroed). Destroyed targets stop where they are.

    pos, vel: f[M, 2], alive: bool[M], obstacle_pos: f[O, 2], obstacle_radius: f[O],
    agent_pos: f[N, 2] -> (pos f[M, 2], vel f[M, 2])
    """
    c = config
    k = c.target_repulsion
    r = c.target_radius

    def ramp(gap, width):
        return k * jnp.maximum(width - gap, 0.0) / width

    def push(centers, gap_offset, width):
        d = pos[:, None, :] - centers[None, :, :]
        dist = jnp.sqrt(jnp.sum(d * d, axis=-1))
        unit = d / jnp.maximum(dist, 1e-9)[..., None]
        return jnp.sum(ramp(dist - gap_offset, width)[..., None] * unit, axis=1)

    force = ramp(pos - r, c.buffer_boundary) - ramp(c.map_size - pos - r, c.buffer_boundary)
    if obstacle_pos.shape[0]:
        force = force + push(obstacle_pos, obstacle_radius[None, :] + r, c.buffer_obstacle)
    force = force + push(agent_pos, r, c.buffer_uav)
    noise = c.target_accel_std * jax.random.normal(key, pos.shape, pos.dtype)
    v_new = vel + (noise + force) * c.dt
    speed = jnp.sqrt(jnp.sum(v_new * v_new, axis=-1, keepdims=True))
    v_new = v_new * jnp.minimum(1.0, c.target_max_speed / jnp.maximum(speed, 1e-12))
    raw = pos + v_new * c.dt
    p_new = jnp.clip(raw, r, c.map_size - r)
    v_new = jnp.where(p_new != raw, 0.0, v_new)
    keep = alive[:, None]
    return jnp.where(keep, p_new, pos), jnp.where(keep, v_new, 0.0)


def _box_distance(points, box_lo, side):
    """Distance f[K] from points f[K, 2] to the axis-aligned square [box_lo, box_lo + side]²."""
    gap = jnp.maximum(jnp.maximum(box_lo - points, points - (box_lo + side)), 0.0)
    return jnp.sqrt(jnp.sum(gap * gap, axis=-1))


def _pick(score):
    """Index of the first candidate with score ≥ 0, else of the best score (bounded rejection)."""
    ok = score >= 0
    return jnp.where(ok.any(), jnp.argmax(ok), jnp.argmax(score))


def spawn(key, config) -> dict:
    """A random layout (SPEC §5.2), the fields of a fresh EngagementState as a dict.

    Agents: uniform in a spawn_box square whose corner is uniform in the map, then clamped to
    [R_agent, L − R_agent]² where step keeps them (moves only agents drawn within R_agent of a
    wall); headings uniform in [−π, π), speed v_min. Targets, then obstacles, are placed one
    after another (static loops over M and O). Each draws `spawn_candidates` candidates at once
    and keeps the first that satisfies its constraints — targets: ≥ target_spawn_dist from the
    box, clear of earlier targets; obstacles (radius U[r_min, r_max]): clear of the box, the
    targets and earlier obstacles, every gap ≥ spawn_margin — and if none does (probability
    < 1e-12 with the defaults: the worst box position leaves ~36% of the map to targets) the
    least-violating candidate. Fixed shapes, no while loop.
    """
    c = config
    dt = float_dtype()
    n, m, o, kc = c.num_agents, c.num_targets, c.num_obstacles, c.spawn_candidates
    keys = jax.random.split(key, 3 + m + o)
    box_lo = jax.random.uniform(keys[0], (2,), dt, 0.0, c.map_size - c.spawn_box)
    agent_pos = box_lo + jax.random.uniform(keys[1], (n, 2), dt) * c.spawn_box
    # The box may touch a wall; unicycle_step keeps agents in [r, L − r], so start them there too.
    agent_pos = jnp.clip(agent_pos, c.agent_radius, c.map_size - c.agent_radius)
    heading = jax.random.uniform(keys[2], (n,), dt, -jnp.pi, jnp.pi)
    rt = c.target_radius
    targets = []
    for k in range(m):
        cand = jax.random.uniform(keys[3 + k], (kc, 2), dt, rt, c.map_size - rt)
        score = _box_distance(cand, box_lo, c.spawn_box) - c.target_spawn_dist
        for prev in targets:
            sep = jnp.linalg.norm(cand - prev, axis=-1) - 2 * rt - c.spawn_margin
            score = jnp.minimum(score, sep)
        targets.append(cand[_pick(score)])
    target_pos = jnp.stack(targets)
    centers, radii = [], []
    for j in range(o):
        k_c, k_r = jax.random.split(keys[3 + m + j])
        r = jax.random.uniform(k_r, (kc,), dt, c.obstacle_radius_min, c.obstacle_radius_max)
        cand = r[:, None] + jax.random.uniform(k_c, (kc, 2), dt) * (c.map_size - 2 * r[:, None])
        score = _box_distance(cand, box_lo, c.spawn_box) - r - c.spawn_margin
        gap_t = jnp.linalg.norm(cand[:, None] - target_pos[None], axis=-1) - r[:, None] - rt
        score = jnp.minimum(score, gap_t.min(axis=1) - c.spawn_margin)
        for pc, pr in zip(centers, radii):
            sep = jnp.linalg.norm(cand - pc, axis=-1) - r - pr - c.spawn_margin
            score = jnp.minimum(score, sep)
        i = _pick(score)
        centers.append(cand[i])
        radii.append(r[i])
    return dict(
        agent_pos=agent_pos,
        agent_speed=jnp.full((n,), c.v_min, dt),
        agent_heading=heading,
        agent_type=jnp.asarray(agent_types(n)),
        target_pos=target_pos,
        target_vel=jnp.zeros((m, 2), dt),
        target_hp=jnp.asarray(c.target_hp, jnp.int32),
        target_alive=jnp.ones((m,), bool),
        obstacle_pos=jnp.stack(centers) if o else jnp.zeros((0, 2), dt),
        obstacle_radius=jnp.stack(radii) if o else jnp.zeros((0,), dt),
    )
