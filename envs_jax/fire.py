"""Fire control of the engagement env (paper §4.1.1; SPEC §5.2): vectorised ray–circle tests.

A shot is a segment from the shooter along θ + φ of length R_hit. The first circle it meets
decides the outcome: an alive target the shooter is authorised for → hit; another UAV →
fratricide; an obstacle, an unauthorised target or nothing → miss. Every shooter is tested against
every circle at once (fixed shapes: N×M targets, N×N UAVs, N×O obstacles), so the cost is O(N²).
"""

from __future__ import annotations

import jax.numpy as jnp

# Outcome codes of info["fire_outcome"].
NO_FIRE, HIT, FRATRICIDE, MISS = 0, 1, 2, 3


def ray_circle_entry(origin, direction, length, center, radius, valid):
    """Distance along each ray to the first point of each circle, inf where it is not reached.

    origin: f[N, 2], direction: f[N, 2] (unit), length: scalar, center: f[C, 2], radius: f[C] or
    scalar, valid: bool[N, C] -> f[N, C]. A ray that starts inside a circle (|o − c| < r) meets
    it at 0 only if it points into it, u·(c − o) > 0; pointing away (or from the very centre) it
    leaves the circle without hitting it. A ray starting on the rim is the ordinary case: it
    meets the circle at 0 if it points inwards or grazes it, not if it points outwards.
    Solves |o + s·u − c|² = r² for the smaller root s ≥ 0 (u unit, so the quadratic is monic).
    """
    # Per-component arithmetic (no [N, C, 2] intermediate reduced over a size-2 axis) lets XLA
    # fuse the whole test into one loop over N×C: ~10× faster on CPU at N = 1000.
    fx = origin[:, 0, None] - center[None, :, 0]  # f = o − c, [N, C]
    fy = origin[:, 1, None] - center[None, :, 1]
    b = fx * direction[:, 0, None] + fy * direction[:, 1, None]  # f·u
    c = fx * fx + fy * fy - jnp.asarray(radius) ** 2  # |f|² − r²
    disc = b * b - c
    inside = (c < 0) & (b < 0)  # b = −u·(c − o): the ray points into the circle
    # sqrt of a clipped discriminant keeps the gradient-free path NaN-free where there is no root.
    s = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    reached = inside | ((disc >= 0) & (s >= 0) & (s <= length))
    s = jnp.where(inside, 0.0, s)
    inf = jnp.asarray(jnp.inf, s.dtype)
    return jnp.where(valid & reached, s, inf)


def resolve_fire(
    shooting,
    agent_pos,
    aim,
    target_pos,
    target_alive,
    authorized,
    obstacle_pos,
    obstacle_radius,
    *,
    hit_range,
    target_radius,
    agent_radius,
):
    """The outcome of every shot, on one geometry (the one the shooters observed).

    shooting: bool[N], agent_pos: f[N, 2], aim: f[N] (absolute ray angle θ + φ),
    target_pos: f[M, 2], target_alive: bool[M], authorized: bool[N, M], obstacle_pos: f[O, 2],
    obstacle_radius: f[O] -> (outcome i32[N] in {NO_FIRE, HIT, FRATRICIDE, MISS},
    hit_target i32[N]: the target hit, −1 unless outcome == HIT).
    Ties in distance go to the target, then to the UAV (argmin picks the first).
    """
    n, m = agent_pos.shape[0], target_pos.shape[0]
    direction = jnp.stack([jnp.cos(aim), jnp.sin(aim)], axis=-1)
    s_target = ray_circle_entry(
        agent_pos,
        direction,
        hit_range,
        target_pos,
        target_radius,
        jnp.broadcast_to(target_alive[None, :], (n, m)),
    )
    s_uav = ray_circle_entry(
        agent_pos, direction, hit_range, agent_pos, agent_radius, ~jnp.eye(n, dtype=bool)
    )
    if obstacle_pos.shape[0] > 0:
        s_obst = ray_circle_entry(
            agent_pos,
            direction,
            hit_range,
            obstacle_pos,
            obstacle_radius,
            jnp.ones((n, obstacle_pos.shape[0]), bool),
        ).min(axis=1)
    else:
        s_obst = jnp.full((n,), jnp.inf, agent_pos.dtype)
    first_target = jnp.argmin(s_target, axis=1).astype(jnp.int32)
    nearest = jnp.stack([s_target.min(axis=1), s_uav.min(axis=1), s_obst], axis=1)  # [N, 3]
    first = jnp.argmin(nearest, axis=1)
    anything = jnp.isfinite(nearest.min(axis=1))
    allowed = jnp.take_along_axis(authorized, first_target[:, None], axis=1)[:, 0]
    is_hit = anything & (first == 0) & allowed
    is_fratricide = anything & (first == 1)
    outcome = jnp.where(is_hit, HIT, jnp.where(is_fratricide, FRATRICIDE, MISS))
    outcome = jnp.where(shooting, outcome, NO_FIRE).astype(jnp.int32)
    hit_target = jnp.where(outcome == HIT, first_target, -1).astype(jnp.int32)
    return outcome, hit_target
