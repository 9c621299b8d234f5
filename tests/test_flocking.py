"""Olfati-Saber (2006) Algorithm 3 (envs_jax/flocking.py): primitives against their closed forms,
the law against hand-computed cases and its symmetries, and scenario rollouts with the defaults
(Table A2 gains, units of 0.05 m, ε = 0.01, 40 sub-steps per 0.05 s)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_jax import flocking as fl

P = fl.OlfatiSaberParams()
NO_OBS_C, NO_OBS_R = jnp.zeros((1, 2)), jnp.zeros(1)


def np_sigma_norm(z, eps):
    return (np.sqrt(1 + eps * np.sum(np.square(z), -1)) - 1) / eps


def np_sigma1(z):
    return z / np.sqrt(1 + z * z)


def np_rho(z, h):
    return np.where(z < h, 1.0, np.where(z <= 1, 0.5 * (1 + np.cos(np.pi * (z - h) / (1 - h))), 0))


def lattice(n, spacing, seed, jitter=0.15):
    """n agents on a jittered square grid: a connected flock (spacing < r = 1.2 d)."""
    k = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.meshgrid(np.arange(k), np.arange(k)), -1).reshape(-1, 2)[:n]
    noise = np.random.default_rng(seed).uniform(-1, 1, (n, 2))
    return jnp.asarray((ij + jitter * noise) * spacing, jnp.float32)


def min_pair_distance(pos):
    """pos: f[T, N, 2] -> f[T], the smallest inter-agent distance at each step."""
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    d[:, np.arange(d.shape[1]), np.arange(d.shape[1])] = np.inf
    return d.min(axis=(1, 2))


def accel_no_gamma(pos, vel, params=P, **kw):
    params = params.replace(c1_gamma=0.0, c2_gamma=0.0)
    return fl.olfati_saber(pos, vel, NO_OBS_C, NO_OBS_R, jnp.zeros(2), jnp.zeros(2), params, **kw)


# PRIMITIVES
def test_sigma_norm_matches_closed_form_and_gradient_matches_finite_differences():
    z = np.random.default_rng(0).normal(0, 5, (64, 2)).astype(np.float32)
    for eps in (0.03, 0.1, 2.0):
        np.testing.assert_allclose(fl.sigma_norm(z, eps), np_sigma_norm(z, eps), rtol=1e-5)
        grad = np.asarray(fl.sigma_grad(z, eps))
        np.testing.assert_allclose(grad, z / np.sqrt(1 + eps * np.sum(z * z, -1))[:, None], 1e-5)
        h = 1e-2
        for k in range(2):
            e = np.zeros(2, np.float32)
            e[k] = h
            fd = (np_sigma_norm(z.astype(np.float64) + e, eps) - np_sigma_norm(z - e, eps)) / 2 / h
            np.testing.assert_allclose(grad[:, k], fd, atol=1e-3)
    assert float(fl.sigma_norm(jnp.zeros(2), 0.1)) == 0.0
    np.testing.assert_allclose(fl.sigma_grad(jnp.zeros(2), 0.1), 0.0)


def test_rho_h_is_one_then_cosine_taper_then_zero():
    h = 0.5
    z = jnp.array([0.0, 0.2, 0.49, 0.5, 0.75, 1.0, 1.01, 3.0])
    np.testing.assert_allclose(fl.rho_h(z, h), [1, 1, 1, 1, 0.5, 0, 0, 0], atol=1e-6)
    zs = np.linspace(0, 1.2, 241)
    np.testing.assert_allclose(fl.rho_h(jnp.asarray(zs), 0.2), np_rho(zs, 0.2), atol=1e-6)
    assert np.all(np.diff(np.asarray(fl.rho_h(jnp.asarray(zs), 0.2))) <= 1e-7)  # non-increasing


def test_phi_is_an_uneven_sigmoid_through_zero():
    z = jnp.linspace(-50, 50, 1001)
    for a, b in ((5.0, 5.0), (2.0, 8.0), (8.0, 2.0)):
        assert abs(float(fl.phi(jnp.zeros(()), a, b))) < 1e-6  # c = |a−b|/√(4ab) centres it
        f = np.asarray(fl.phi(z, a, b))
        assert np.all(np.diff(f) > 0)
        assert abs(float(fl.phi(jnp.array(1e4), a, b)) - a) < 1e-3  # φ(+∞) = a
        assert abs(float(fl.phi(jnp.array(-1e4), a, b)) + b) < 1e-3  # φ(−∞) = −b
    np.testing.assert_allclose(fl.phi(z, 5.0, 5.0), -np.asarray(fl.phi(-z, 5.0, 5.0)), atol=1e-6)
    np.testing.assert_allclose(float(fl.phi(jnp.array(1.0), 5.0, 5.0)), 5 / np.sqrt(2), 1e-6)


def test_phi_alpha_zero_at_d_alpha_and_beyond_r_alpha():
    eps, h = 0.03, 0.5
    d_a, r_a = np_sigma_norm(np.array([10.0]), eps), np_sigma_norm(np.array([12.0]), eps)
    f = functools.partial(fl.phi_alpha, r_alpha=r_a, d_alpha=d_a, h=h, a=5.0, b=5.0)
    assert abs(float(f(jnp.asarray(d_a)))) < 1e-5
    z = jnp.linspace(0, 2 * r_a, 400)
    vals = np.asarray(f(z))
    assert np.all(vals[np.asarray(z) >= r_a] == 0)
    assert np.all(vals[np.asarray(z) < d_a - 1e-3] < 0)  # repulsive inside d
    assert np.all(vals[(np.asarray(z) > d_a + 1e-3) & (np.asarray(z) < r_a - 1e-3)] > 0)
    # hand value at z = 0: ρ_h(0) = 1, φ(−d_α) = 5·σ1(−d_α)
    np.testing.assert_allclose(float(f(jnp.zeros(()))), 5 * np_sigma1(-d_a), 1e-5)


def test_phi_beta_repulsive_and_zero_beyond_d_beta():
    d_b, h = 6.0, 0.9
    z = jnp.linspace(0, 12, 481)
    vals = np.asarray(fl.phi_beta(z, d_b, h))
    assert np.all(vals <= 0) and np.all(vals[np.asarray(z) >= d_b] == 0)
    assert np.all(vals[np.asarray(z) < d_b - 1e-3] < 0)
    np.testing.assert_allclose(float(fl.phi_beta(jnp.zeros(()), d_b, h)), np_sigma1(-6.0) - 1, 1e-6)
    zz = 5.7  # inside the taper: ρ_0.9(0.95)·(σ1(−0.3) − 1)
    expect = np_rho(np.array(zz / d_b), h) * (np_sigma1(zz - d_b) - 1)
    np.testing.assert_allclose(float(fl.phi_beta(jnp.array(zz), d_b, h)), expect, 1e-5)


def test_beta_agent_projection_hand_case_and_properties():
    q_hat, p_hat = fl.beta_agents(
        jnp.array([[3.0, 0.0]]), jnp.array([[1.0, 2.0]]), jnp.zeros((1, 2)), jnp.array([1.0])
    )
    np.testing.assert_allclose(q_hat[0, 0], [1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(p_hat[0, 0], [0.0, 2.0 / 3.0], atol=1e-6)  # μ P p, μ = 1/3
    rng = np.random.default_rng(1)
    q, p = jnp.asarray(rng.normal(0, 6, (32, 2))), jnp.asarray(rng.normal(0, 3, (32, 2)))
    y, r = jnp.asarray(rng.normal(0, 3, (5, 2))), jnp.asarray(rng.uniform(0.5, 2, 5))
    q_hat, p_hat = fl.beta_agents(q, p, y, r)
    radial = np.asarray(q)[:, None] - np.asarray(y)[None]
    dist = np.linalg.norm(radial, axis=-1)
    a = radial / dist[..., None]
    radii = np.broadcast_to(np.asarray(r), dist.shape)
    np.testing.assert_allclose(np.linalg.norm(q_hat - y[None], axis=-1), radii, rtol=1e-5)
    # on the ray from the centre through the agent: (q̂ − y)·a = R
    np.testing.assert_allclose(np.sum((q_hat - y[None]) * a, -1), radii, rtol=1e-5)
    np.testing.assert_allclose(np.sum(p_hat * a, -1), 0.0, atol=1e-5)  # tangent velocity
    outside = dist > np.asarray(r)[None]
    mu = np.asarray(r)[None] / dist
    p_tan = np.asarray(p)[:, None] - np.sum(np.asarray(p)[:, None] * a, -1, keepdims=True) * a
    expect = mu[..., None] * p_tan
    np.testing.assert_allclose(np.asarray(p_hat)[outside], expect[outside], 1e-4, 1e-5)


# THE LAW
def test_two_agents_hand_computed_forces():
    """Pair along x: zero force at d and beyond r, repulsion below d, attraction in (d, r), and
    the magnitude c1α·φ_α(‖s‖_σ)·|σ_ε(s)| in law units, multiplied back by the length scale."""
    s_unit, eps = P.length_scale, P.epsilon
    d_a = np_sigma_norm(np.array([P.d / s_unit]), eps)
    r_a = np_sigma_norm(np.array([P.r / s_unit]), eps)
    for s in (0.05, 0.3, 0.5, 0.7, 0.77, 0.84, 1.0):
        pos = jnp.array([[0.0, 0.0], [s, 0.0]])
        u = np.asarray(accel_no_gamma(pos, jnp.zeros((2, 2))))
        x = s / s_unit
        z = np_sigma_norm(np.array([x]), eps)
        phi_a = np_rho(z / r_a, P.h_alpha) * 5 * np_sigma1(z - d_a)
        expect = P.c1_alpha * phi_a * x / np.sqrt(1 + eps * x * x) * s_unit
        np.testing.assert_allclose(u[0, 0], expect, rtol=1e-4, atol=1e-2)
        np.testing.assert_allclose(u[1], -u[0], atol=1e-3)  # action = reaction
        assert u[0, 1] == 0
        if s < P.d - 1e-3:
            assert u[0, 0] < 0  # pushed away from its neighbour
        elif P.d + 1e-3 < s < P.r - 1e-3:
            assert u[0, 0] > 0
        else:
            assert abs(u[0, 0]) < 1e-2
    # velocity consensus: a_ij (p_j − p_i) with a_ij = ρ_h(‖q_j − q_i‖_σ / r_α), at distance d
    u = accel_no_gamma(jnp.array([[0.0, 0.0], [P.d, 0.0]]), jnp.array([[0.0, 0.0], [0.0, 1.0]]))
    a_ij = np_rho(d_a / r_a, P.h_alpha)
    np.testing.assert_allclose(u[0], [0.0, P.c2_alpha * a_ij], rtol=1e-4, atol=1e-2)


def test_alpha_term_conserves_momentum():
    """φ_α n_ij is antisymmetric and a_ij symmetric, so without β and γ Σ_i u_i = 0."""
    rng = np.random.default_rng(2)
    pos, vel = jnp.asarray(rng.uniform(0, 4, (30, 2))), jnp.asarray(rng.normal(0, 2, (30, 2)))
    u = np.asarray(accel_no_gamma(pos, vel))
    assert np.abs(u).max() > 10  # the agents interact
    np.testing.assert_allclose(u.sum(0), 0.0, atol=1e-3 * np.abs(u).max())


def test_gamma_term_hand_computed():
    q, p = jnp.array([[1.0, 2.0], [0.01, 0.0]]), jnp.array([[0.5, -1.0], [0.0, 0.0]])
    goal, goal_v = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    params = P.replace(c1_alpha=0.0, c2_alpha=0.0)
    u = fl.olfati_saber(q, p, NO_OBS_C, NO_OBS_R, jnp.asarray(goal), jnp.asarray(goal_v), params)
    z = (np.asarray(q) - goal) / P.length_scale
    expect = -P.c1_gamma * z / np.sqrt(1 + np.sum(z * z, -1, keepdims=True)) * P.length_scale
    expect -= P.c2_gamma * (np.asarray(p) - goal_v)
    np.testing.assert_allclose(u, expect, rtol=1e-5)


def test_beta_term_hand_computed_and_pushes_out_of_obstacles():
    params = P.replace(c1_alpha=0.0, c2_alpha=0.0, c1_gamma=0.0, c2_gamma=0.0)
    ls, eps = P.length_scale, P.epsilon
    center, radius = jnp.array([[0.0, 0.0]]), jnp.array([2.0])
    d_b = np_sigma_norm(np.array([P.d_obs / ls]), eps)
    for gap in (0.05, 0.2, 0.35):
        q = jnp.array([[2.0 + gap, 0.0]])
        p = jnp.array([[-1.0, 0.5]])  # approaching, with a tangential part
        u = np.asarray(fl.olfati_saber(q, p, center, radius, jnp.zeros(2), jnp.zeros(2), params))
        x = gap / ls
        z = np_sigma_norm(np.array([x]), eps)
        phi_b = np_rho(z / d_b, P.h_beta) * (np_sigma1(z - d_b) - 1)
        push = -P.c1_beta * phi_b * x / np.sqrt(1 + eps * x * x) * ls  # along +a, outward
        mu = 2.0 / (2.0 + gap)
        b = np_rho(z / d_b, P.h_beta)
        damp = P.c2_beta * b * (np.array([0.0, mu * 0.5]) - np.array([-1.0, 0.5]))
        np.testing.assert_allclose(u[0], [push + damp[0], damp[1]], rtol=1e-4)
        assert u[0, 0] > 0
    still = (jnp.zeros((1, 2)), center, radius, jnp.zeros(2), jnp.zeros(2), params)
    np.testing.assert_allclose(fl.olfati_saber(jnp.array([[2.5, 0.0]]), *still), 0.0)  # gap > r′
    # inside the disk the literal β-agent would pull the agent deeper; ours pushes it out
    for q in ([1.8, 0.0], [0.0, -1.7]):
        q = jnp.array([q])
        assert float(jnp.sum(fl.olfati_saber(q, *still) * q)) > 0


def test_absent_obstacles_and_agents_change_nothing():
    rng = np.random.default_rng(3)
    pos, vel = jnp.asarray(rng.uniform(0, 3, (12, 2))), jnp.asarray(rng.normal(0, 1, (12, 2)))
    c, r = jnp.array([[1.5, 3.3]]), jnp.array([0.5])
    goal = jnp.array([5.0, 0.0])
    ref = fl.olfati_saber(pos, vel, c, r, goal, jnp.zeros(2))
    # padding: a zero-radius obstacle and a masked one, both on top of the flock
    c_pad = jnp.array([[1.5, 3.3], [1.0, 1.0], [2.0, 2.0]])
    r_pad, mask = jnp.array([0.5, 0.0, 1.0]), jnp.array([True, True, False])
    padded = fl.olfati_saber(pos, vel, c_pad, r_pad, goal, jnp.zeros(2), obstacle_mask=mask)
    np.testing.assert_allclose(padded, ref, rtol=1e-5, atol=1e-2)
    unmasked = fl.olfati_saber(pos, vel, c_pad, r_pad, goal, jnp.zeros(2))
    assert np.abs(np.asarray(unmasked - ref)).max() > 1.0  # the mask is what removed it
    # absent agents: zero acceleration and no influence on the others
    keep = np.arange(12) % 3 != 0
    masked = fl.olfati_saber(pos, vel, c, r, goal, jnp.zeros(2), agent_mask=jnp.asarray(keep))
    sub = fl.olfati_saber(pos[keep], vel[keep], c, r, goal, jnp.zeros(2))
    np.testing.assert_allclose(masked[keep], sub, rtol=1e-5, atol=1e-2)
    np.testing.assert_allclose(masked[~keep], 0.0)
    # one γ-agent broadcast equals the same goal given per agent
    per_agent = fl.olfati_saber(pos, vel, c, r, jnp.tile(goal, (12, 1)), jnp.zeros((12, 2)))
    np.testing.assert_allclose(per_agent, ref, rtol=1e-5, atol=1e-2)


def test_length_scale_is_a_change_of_units():
    """Scaling every length (state, d, d′, obstacles, goal, unit) by k scales u by k."""
    rng = np.random.default_rng(4)
    pos, vel = rng.uniform(0, 3, (10, 2)), rng.normal(0, 1, (10, 2))
    c, r, goal = np.array([[1.0, 4.0]]), np.array([0.9]), np.array([6.0, 1.0])
    k = 10.0
    big = P.replace(d=P.d * k, d_obs=P.d_obs * k, length_scale=P.length_scale * k)
    u = fl.olfati_saber(*map(jnp.asarray, (pos, vel, c, r, goal, np.zeros(2))), P)
    scaled = map(jnp.asarray, (pos * k, vel * k, c * k, r * k, goal * k, np.zeros(2)))
    u_big = fl.olfati_saber(*scaled, big)
    np.testing.assert_allclose(u_big, k * np.asarray(u), rtol=1e-4, atol=1e-2)


def test_float64_end_to_end_under_x64():
    with jax.enable_x64(True):
        pos = jnp.asarray(np.random.default_rng(5).uniform(0, 3, (8, 2)))
        assert pos.dtype == jnp.float64
        u = fl.olfati_saber(
            pos, jnp.zeros_like(pos), NO_OBS_C, NO_OBS_R, jnp.zeros(2), jnp.zeros(2)
        )
        a, omega = fl.accel_to_unicycle(u, jnp.full(8, 6.0), jnp.zeros(8))
        assert u.dtype == a.dtype == omega.dtype == jnp.float64


def test_params_are_hashable_static_and_vmappable():
    assert hash(P) == hash(fl.OlfatiSaberParams()) and P == fl.OlfatiSaberParams()
    pos = lattice(6, 0.6, 0)
    args = (pos, jnp.zeros_like(pos), NO_OBS_C, NO_OBS_R, jnp.array([3.0, 0.0]), jnp.zeros(2))
    static = jax.jit(fl.olfati_saber, static_argnames="params")
    np.testing.assert_allclose(static(*args, params=P), fl.olfati_saber(*args, P), atol=1e-2)
    gains = jnp.array([1000.0, 4000.0])
    batched = jax.vmap(lambda g: fl.olfati_saber(*args, P.replace(c1_gamma=g)))(gains)
    for i, g in enumerate((1000.0, 4000.0)):
        one = fl.olfati_saber(*args, P.replace(c1_gamma=g))
        np.testing.assert_allclose(batched[i], one, rtol=1e-5, atol=1e-4)


# SCENARIOS (defaults; numbers in docs/flocking.md)
def _travel(n, obstacles, params=P, num_steps=600, seed=0, distance=20.0):
    """A connected flock (spacing 0.75 m) flies to a fixed γ point `distance` m to the east.
    obstacles: [(dx, dy, radius, present)] relative to the start centroid."""
    pos = lattice(n, 0.75, seed)
    start = np.asarray(pos).mean(0)
    goal = start + np.array([distance, 0.0])
    c = np.array([start + o[:2] for o in obstacles], np.float32)
    r = np.array([o[2] for o in obstacles], np.float32)
    mask = np.array([o[3] for o in obstacles])
    traj = fl.rollout(
        pos, jnp.zeros_like(pos), jnp.asarray(c), jnp.asarray(r), jnp.asarray(goal, jnp.float32),
        jnp.zeros(2), params, num_steps=num_steps, obstacle_mask=jnp.asarray(mask),
    )  # fmt: skip
    ps, vs = np.asarray(traj.pos), np.asarray(traj.vel)
    gap = np.linalg.norm(ps[:, :, None] - c[None, None], axis=-1) - r
    gap = gap[:, :, mask & (r > 0)]
    return ps, vs, goal, gap.min() if gap.size else np.inf


def test_flock_passes_obstacles_beside_its_path():
    """N = 40 for 30 s past two obstacles beside the path (surfaces 1.8 m above and 2.2 m below
    the centre line), with a zero-radius and a masked obstacle padded across the path."""
    obstacles = [(10, 3.8, 2.0, True), (14, -3.7, 1.5, True), (5, 0, 0.0, True), (7, 0, 2.0, False)]
    ps, vs, goal, clearance = _travel(40, obstacles)
    speed = np.linalg.norm(vs, axis=-1)
    assert np.isfinite(ps).all() and speed.max() < 10.0  # no blow-up (cruise ≈ 1.6 m/s)
    assert min_pair_distance(ps[20:]).min() > 0.6 * P.d  # after the first second
    assert 0.25 * P.d_obs < clearance < P.d_obs  # the obstacle was engaged and held off
    assert np.linalg.norm(ps[-1].mean(0) - goal) < 0.1  # centroid at the γ point
    assert speed[-1].max() < 0.05  # at rest together: velocities agree


def test_flock_tracks_a_moving_gamma_agent_in_alignment():
    """N = 60, γ-agent leaving the centroid at (2, 1) m/s: spacing, cohesion, alignment."""
    pos = lattice(60, 0.75, 0)
    goal_v = np.array([2.0, 1.0], np.float32)
    start = jnp.asarray(np.asarray(pos).mean(0))
    traj = fl.rollout(
        pos, jnp.zeros_like(pos), NO_OBS_C, NO_OBS_R, start, jnp.asarray(goal_v), num_steps=400
    )
    ps, vs, gs = np.asarray(traj.pos), np.asarray(traj.vel), np.asarray(traj.goal_pos)
    assert np.isfinite(ps).all() and np.linalg.norm(vs, axis=-1).max() < 10.0
    assert min_pair_distance(ps[20:]).min() > 0.6 * P.d
    late = slice(-20, None)  # the last second
    assert np.linalg.norm(ps[late].mean(1) - gs[late, 0], axis=-1).max() < 0.1
    mismatch = np.sqrt(np.mean(np.sum((vs[late] - goal_v) ** 2, -1)))
    assert mismatch < 0.01 * np.linalg.norm(goal_v)
    np.testing.assert_allclose(gs[-1, 0], np.asarray(start) + 400 * 0.05 * goal_v, atol=0.01)


def test_sixty_agents_rally_to_a_fixed_point_without_collapse():
    """N = 60, fixed γ point: the case where c1γ = 4·c1α squeezes the lattice hardest (the
    SPEC's ε = 0.1 in units of 0.1 m merges pairs in 11 of 12 seeds; see the slow test)."""
    ps, vs, goal, _ = _travel(60, [(0, 0, 0.0, False)])
    assert np.isfinite(ps).all() and np.linalg.norm(vs, axis=-1).max() < 10.0
    assert min_pair_distance(ps[20:]).min() > 0.5 * P.d  # 0.91 here, 0.53 worst of 12 seeds
    assert np.linalg.norm(ps[-1].mean(0) - goal) < 0.1
    assert np.linalg.norm(vs[-1], axis=-1).max() < 0.05


def test_obstacle_across_the_path_needs_c1_beta_above_c1_gamma():
    """Table A2's c1β = 800 < c1γ = 4000 (SPEC §6): a lone agent is held at d′ in front of an
    obstacle across its path, but with a flock of 20 pressing from behind agents are pushed
    through it. With c1β = 2·c1γ the flock is held off too (and then slides round it or, centred
    on its axis with a fixed γ point, waits in front: a local minimum)."""
    blocking = [(6, 0.0, 1.0, True)]
    _, _, _, alone = _travel(1, blocking, num_steps=300, distance=12.0)
    assert 0.9 * P.d_obs < alone < P.d_obs
    _, _, _, clearance = _travel(20, blocking, num_steps=300, distance=12.0)
    assert clearance < 0
    strong = P.replace(c1_beta=8000.0, c2_beta=2 * np.sqrt(8000.0))
    _, _, _, clearance = _travel(20, blocking, strong, num_steps=300, distance=12.0)
    assert 0.9 * P.d_obs < clearance < P.d_obs


@pytest.mark.parametrize(
    "change",
    [{"substeps": 1}, {"epsilon": 2.0}, {"length_scale": 1.0}],
    ids=["one-explicit-step", "epsilon-as-printed", "metres"],
)
def test_settings_that_fail(change):
    """SPEC §6 facts: one 0.05 s explicit step blows up; ε = 2 as printed and evaluating the law
    in metres collapse the lattice (some pair ends closer than 0.3 d)."""
    ps, vs, _, _ = _travel(20, [(0, 0, 0.0, False)], P.replace(**change), num_steps=400)
    blown = ~np.isfinite(ps).all() or np.nanmax(np.abs(vs)) > 1e3
    collapsed = min_pair_distance(ps[20:]).min() < 0.3 * P.d
    assert blown or collapsed
    if "substeps" in change:
        assert blown


# UNICYCLE (paper Eq. 9-10)
def _random_commands(n, seed):
    rng = np.random.default_rng(seed)
    accel = rng.normal(0, 1, (n, 2)) * 10 ** rng.uniform(-1, 4, (n, 1))
    speed = rng.uniform(0, 12, n)
    heading = rng.uniform(-10, 10, n)
    return accel.astype(np.float32), speed.astype(np.float32), heading.astype(np.float32)


def test_unicycle_commands_respect_eq10_bounds():
    accel, speed, heading = _random_commands(4096, 5)
    accel[:6] = [[np.nan, 1], [np.inf, 0], [-np.inf, 3], [0, 0], [1e30, -1e30], [0, np.nan]]
    a, omega = fl.accel_to_unicycle(jnp.asarray(accel), jnp.asarray(speed), jnp.asarray(heading))
    a, omega = np.asarray(a), np.asarray(omega)
    assert np.isfinite(a).all() and np.isfinite(omega).all()
    assert np.abs(a).max() <= 20.0 + 1e-4
    assert np.all(np.abs(omega) <= np.minimum(5.0, speed / 0.2) + 1e-5)
    # outside [v_min, v_max] the speed command drives it back in
    assert np.all(a[speed < 5.0 - 1e-3] > 0) and np.all(a[speed > 10.0 + 1e-3] < 0)


def test_unicycle_turns_towards_the_desired_velocity():
    accel, speed, heading = _random_commands(4096, 6)
    speed = np.clip(speed, 5.0, 10.0)
    a, omega = map(np.asarray, fl.accel_to_unicycle(*map(jnp.asarray, (accel, speed, heading))))
    t_hat = np.stack([np.cos(heading), np.sin(heading)], -1)
    p_d = speed[:, None] * t_hat + fl.DEFAULT_TAU * accel
    turn = np.angle(np.exp(1j * (np.arctan2(p_d[:, 1], p_d[:, 0]) - heading)))
    clear = np.abs(turn) > 1e-3
    assert np.all(np.sign(omega[clear]) == np.sign(turn[clear]))
    np.testing.assert_allclose(np.abs(omega), np.minimum(np.abs(turn) / 0.05, 5.0), atol=1e-3)
    forward = np.clip(np.sum(p_d * t_hat, -1), 5.0, 10.0)
    np.testing.assert_allclose(a, np.clip((forward - speed) / 0.05, -20, 20), atol=1e-2)
    # closed loop: a constant pull to the north-west brings the heading there
    th, v = jnp.zeros(1), jnp.full(1, 7.0)
    for _ in range(40):
        _, w = fl.accel_to_unicycle(jnp.array([[-300.0, 300.0]]), v, th)
        th = th + 0.05 * w
    np.testing.assert_allclose(float(th[0]), 3 * np.pi / 4, atol=0.05)


def test_unicycle_flock_rallies_within_bounds():
    """N = 20 UAVs spawned in a 10 m box, random headings at v_min, rally 25 m away for 20 s:
    speeds stay in [v_min, v_max] and the flocks end up circling the rally point (they cannot
    hover). The rollout is chaotic (an ulp moves a flock's end by metres), so the rally is read
    over 16 starts, not one: over the last 5 s, on average > 80 % of the agent-steps within 5 m
    of it (none below 50 %), and the flock's centre at most 2.5 m from it in the median start.
    (Measured here, 2026-12-25, at XLA:CPU backend levels 0, 1 and the default: 89-90 %, the
    lowest start 65-81 %, medians 1.5-2.0 m. The one start this test used to read, with a 3 m
    bound on its centre, passed at the default level and failed at level 0 (7.5 m); 1-2 of
    these 16 exceed 3 m at every level.)"""
    rng = np.random.default_rng(0)
    pos = jnp.asarray(rng.uniform(0, 10, (16, 20, 2)), jnp.float32)
    heading = jnp.asarray(rng.uniform(-np.pi, np.pi, (16, 20)), jnp.float32)
    goal = np.array([25.0, 20.0], np.float32)
    rollout = functools.partial(fl.rollout_unicycle, num_steps=400)
    traj = jax.vmap(
        lambda p, h: rollout(p, jnp.full(20, 5.0), h, NO_OBS_C, NO_OBS_R, jnp.asarray(goal),
                             jnp.zeros(2))
    )(pos, heading)  # fmt: skip
    ps, vs = np.asarray(traj.pos), np.asarray(traj.vel)  # [start, step, agent, 2]
    speed = np.linalg.norm(vs, axis=-1)
    assert speed.min() >= 5.0 - 1e-4 and speed.max() <= 10.0 + 1e-4
    step = np.linalg.norm(np.diff(ps, axis=1), axis=-1)
    np.testing.assert_allclose(step, speed[:, 1:] * 0.05, rtol=1e-3, atol=1e-5)
    within = (np.linalg.norm(ps[:, -100:] - goal, axis=-1) < 5.0).mean(axis=(1, 2))
    assert within.mean() > 0.8 and within.min() > 0.5, within
    centre = np.linalg.norm(ps[:, -100:].mean(2) - goal, axis=-1).max(axis=1)
    assert np.median(centre) < 2.5, centre


@pytest.mark.slow
def test_defaults_versus_the_spec_settings_on_sixty_agent_rallies():
    """The evidence for the defaults (docs/flocking.md): N = 60 connected flocks flying 20 m to a
    fixed γ point, 12 seeds. The SPEC's ε = 0.1 in units of 0.1 m merges pairs (< 0.3 d) in most
    seeds; the defaults keep every seed above 0.5 d."""

    def worst_spacing(params, seed):
        ps, _, _, _ = _travel(60, [(0, 0, 0.0, False)], params, num_steps=800, seed=seed)
        return min_pair_distance(ps[20:]).min() / P.d

    spec = P.replace(epsilon=0.1, length_scale=0.1, substeps=20)
    ours = np.array([worst_spacing(P, s) for s in range(12)])
    theirs = np.array([worst_spacing(spec, s) for s in range(12)])
    assert ours.min() > 0.5
    assert (theirs < 0.3).sum() >= 6
