"""The engagement rewards of paper Table 1, one function per row (SPEC §5.2).

The paper's text extraction drops minus signs, brackets and summation signs; each docstring gives
the formula as reconstructed here (the full argument is in docs/engagement.md). Every function
returns f[N], one value per agent; the env reports each separately and sums them.
"""

from __future__ import annotations

import jax.numpy as jnp

from envs_jax.fire import HIT


def orientation_reward(delta_theta, valid, scale=0.2):
    """Table 1 "Orientation Reward":  r_to = 0.2 if Δθ < π/4, else 0.2·(1 − 4/(3π)·(Δθ − π/4))
    for π/4 ≤ Δθ ≤ π (extracted as "0.2 × 1 4 3 π Δθ π 4": the bracket and the two minus signs
    are lost). It falls linearly from 0.2 at π/4 to 0 at π, so it is continuous and never negative.

    delta_theta: f[N] in [0, π], the angle between heading and the line to the assigned target;
    valid: bool[N] (the assigned target is alive) -> f[N]
    """
    slope = 1.0 - 4.0 / (3.0 * jnp.pi) * (delta_theta - jnp.pi / 4)
    r = jnp.where(delta_theta < jnp.pi / 4, scale, scale * slope)
    return jnp.where(valid, r, 0.0)


def approach_reward(dist, valid, scale=0.5):
    """Table 1 "Approach Reward":  r_app = −0.5·D(uav_i, task) in metres (the minus is lost in the
    extraction; a positive weight on distance would reward fleeing).

    dist: f[N] distance to the assigned target's centre; valid: bool[N] -> f[N]
    """
    return jnp.where(valid, -scale * dist, 0.0)


def collision_reward(agent_pos, neighbors, mask, radius=1.0, floor=0.2):
    """Table 1 "Collision Avoidance Reward Between UAVs":
    r_dec = −Σ_{j∈B_i} 1/D_ij · I(D_ij ≤ 1), with D_ij floored at 0.2 so that coincident UAVs give
    −5 per pair instead of −∞ (SPEC §5.2). B_i is agent i's neighbour set (the graph C: the 7
    nearest within R_com), as written in the table.

    agent_pos: f[N, 2], neighbors: i32[N, K], mask: bool[N, K] -> f[N]
    """
    delta = agent_pos[neighbors] - agent_pos[:, None, :]
    dist = jnp.sqrt(jnp.sum(delta * delta, axis=-1))
    close = mask & (dist <= radius)
    return -jnp.sum(jnp.where(close, 1.0 / jnp.maximum(dist, floor), 0.0), axis=1)


CLEARANCE_READINGS = ("continuous", "literal")


def clearance_reward(
    agent_pos, centers, radii, valid, hit_range=5.0, penalty=5.0, reading="continuous"
):
    """Table 1 "Collision Avoidance Reward with Targets/Obstacles": for each j in χ (alive targets
    and obstacles), with D = |p_i − c_j| (centre distance), R_j the radius of j and the zone
    R_j ≤ D ≤ (R_hit + R_j)/2 (extracted as "5 j R hit + R j 2 D R hit R j , D ∈ [R j,
    (R hit + R j)/2] ; 5 , D ∈ [0, R j]": minus signs, Σ and the fraction bar are lost):

        reading="continuous" (default):  f_j = −5·(R_hit + R_j − 2D)/(R_hit − R_j) in the zone,
            linear from −5 at the surface to 0 at the zone's edge, meeting the −5 inside the body;
        reading="literal":  f_j = −5·((R_hit + R_j)/2 − D)/(R_hit − R_j) in the zone, the "2"
            dividing R_hit + R_j as in the interval: −2.5 at the surface, jumping to −5 inside;

    f_j = −5 for 0 ≤ D < R_j and 0 beyond the zone in both; r_clear = Σ_j f_j. The text cannot
    tell "R_hit + R_j − 2D" from "(R_hit + R_j)/2 − D"; only the continuous one joins the −5 piece.

    agent_pos: f[N, 2], centers: f[X, 2], radii: f[X], valid: bool[X] -> f[N]
    """
    delta = agent_pos[:, None, :] - centers[None, :, :]
    dist = jnp.sqrt(jnp.sum(delta * delta, axis=-1))  # [N, X]
    outer = (hit_range + radii) / 2
    # R_j ≥ R_hit leaves an empty zone; the floor only keeps the division finite there.
    width = jnp.maximum(hit_range - radii, 1e-6)
    if reading == "continuous":
        ramp = -penalty * 2 * (outer - dist) / width
    elif reading == "literal":
        ramp = -penalty * (outer - dist) / width
    else:
        raise ValueError(f"clearance reading {reading!r}; valid: {', '.join(CLEARANCE_READINGS)}")
    f = jnp.where(dist < radii, -penalty, jnp.where(dist <= outer, ramp, 0.0))
    return jnp.sum(jnp.where(valid[None, :], f, 0.0), axis=1)


def hit_reward(outcome, hit_target, agent_pos, target_pos, assignment, demand, scale=2.0):
    """Table 1 "Target Hit Reward" (azimuth diversity):

        r_hit^r_i = 2 · Σ_{j ∈ T(target_i), j ≠ i} (1 − cos(θazi_i − θazi_j)) / (N_d(target_i) − 1)

    for an agent whose shot hit target_i; T(k) = the agents assigned to k, θazi_j = the azimuth
    of agent j seen from target k. (Extracted as "2 j 1 cos θazi_i θazi_j N_d target_j 1": "2 Σ_j",
    "(1 − cos(·))" and "N_d − 1"; the subscript "target_j" is read as target_i, the table's own
    legend defines only target_i and T_target_i.) One term per other member of T_k, so the scale
    grows with n_k = |T_k|: ≈ 2·(n_k − 1)/(N_d − 1) per hit for independent uniform azimuths,
    exactly 2·n_k/(N_d − 1) for n_k members spread evenly; a shooter alone or in line with all its
    peers earns 0. A shooter hitting an authorised target it is not assigned to is paid too, over
    all n_k members of T_k. N_d = 1 uses the divisor 1.
    Computed as (n_k − [i∈T_k]) − u_i·(S_k − [i∈T_k]·u_i) with u the unit azimuth vectors and
    S_k their sum over T_k: O(N·M) instead of O(N²), and exactly 0 for a shooter alone.

    outcome, hit_target: i32[N] (resolve_fire), agent_pos: f[N, 2] (where the shots were taken),
    target_pos: f[M, 2], assignment: i32[N], demand: i32[M] -> f[N]
    """
    m = target_pos.shape[0]

    def unit(v):
        norm = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))
        return v / jnp.maximum(norm, 1e-12)

    w = unit(agent_pos - target_pos[assignment])  # azimuth of each agent from its own target
    member = assignment[:, None] == jnp.arange(m)[None, :]  # [N, M]
    count = jnp.sum(member, axis=0).astype(agent_pos.dtype)  # n_k
    total = member.T.astype(agent_pos.dtype) @ w  # S_k [M, 2]
    k = jnp.maximum(hit_target, 0)
    u = unit(agent_pos - target_pos[k])
    self_in = (assignment == k).astype(agent_pos.dtype)
    others = total[k] - self_in[:, None] * w
    diversity = (count[k] - self_in) - jnp.sum(u * others, axis=-1)
    denom = jnp.maximum(jnp.asarray(demand)[k] - 1, 1).astype(agent_pos.dtype)
    return jnp.where(outcome == HIT, scale * diversity / denom, 0.0)


def outcome_reward(outcome, code, penalty):
    """Table 1 "Fratricide Reward" (−10) and "Target Miss Reward" (−2): a constant per shot with
    that outcome. outcome: i32[N] -> f[N]"""
    return jnp.where(outcome == code, -penalty, 0.0)


def coordinated_reward(
    outcome, r_hit, hit_target, assignment, demand, neighbors, mask, scale=2.0, own_hit=True
):
    """Table 1 "Coordinated Hit Reward" (team level):

        r_hit^c_i = 2 / N_d(target_i) · Σ_{j ∈ B_i} I(r_hit^r_j > 0)

    (extracted as "2 N_d target_i j I r_hit^r_j > 0, j ∈ B_i"). target_i is the target agent i
    hit, so with own_hit=True (default) only a shooter that hit earns it, 2/N_d per neighbour
    whose hit earned a positive hit reward; own_hit=False pays every agent for its neighbours'
    hits, using its assigned target's N_d (0 for an agent with none). B_i = the graph the shots
    were taken on.

    outcome, hit_target, assignment: i32[N], r_hit: f[N], demand: i32[M], neighbors: i32[N, K],
    mask: bool[N, K] -> f[N]
    """
    helped = jnp.sum(mask & (r_hit[neighbors] > 0), axis=1).astype(r_hit.dtype)
    hit = outcome == HIT
    k = jnp.where(hit, hit_target, assignment)  # −1: a stranded agent, no N_d, no reward
    n_d = jnp.maximum(jnp.asarray(demand)[jnp.maximum(k, 0)], 1).astype(r_hit.dtype)
    r = jnp.where(k >= 0, scale / n_d * helped, 0.0)
    return jnp.where(hit, r, 0.0) if own_hit else r
