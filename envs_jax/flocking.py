"""Olfati-Saber (2006) flocking, Algorithm 3: α-lattice, β obstacle agents, γ navigation (SPEC §6).

    u_i = c1α Σ_j φ_α(‖q_j−q_i‖_σ) n_ij + c2α Σ_j a_ij (p_j − p_i)     (α: Algorithm 1)
        + c1β Σ_k φ_β(‖q̂_ik−q_i‖_σ) n̂_ik + c2β Σ_k b_ik (p̂_ik − p_i)   (β: §VII, β-agents)
        − c1γ σ1(q_i − q_r) − c2γ (p_i − p_r)                             (γ: Algorithm 2)

The law is evaluated in units of `length_scale` metres (positions and velocities divided by it,
the acceleration multiplied back), because σ-norm and φ saturate at scale 1 whatever the unit:
with d = 0.7 m in metres the repulsion is too weak against γ and the flock collapses. Defaults
(docs/flocking.md has the evidence): Table A2 gains, units of 0.05 m (d = 14 units), ε = 0.01,
40 sub-steps per 0.05 s. Time scales do not change with the unit; the gains make the law stiff
(√c1γ ≈ 63 rad/s, more inside a packed lattice), so an explicit 0.05 s step diverges.

All functions are pure and jit with fixed shapes: N agents, O obstacles. An obstacle with radius
≤ 0 or `obstacle_mask` False is absent, so obstacle arrays can be padded.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class OlfatiSaberParams:
    """Gains of paper Table A2 (c2 = 2√c1 as printed); the rest is the project's tuned choice.

    Lengths are in metres; the law runs in units of `length_scale` metres. Numeric fields are
    pytree leaves (vmap over them works); `substeps` is static. Hashable, so usable as a default
    or static argument.
    """

    c1_alpha: float = 1000.0  # Table A2, α gradient gain
    c2_alpha: float = 63.25  # Table A2, α velocity-consensus gain
    c1_beta: float = 800.0  # Table A2; < c1γ, so an obstacle across the path can be crossed
    c2_beta: float = 56.57  # Table A2
    c1_gamma: float = 4000.0  # Table A2, navigation
    c2_gamma: float = 126.49  # Table A2
    d: float = 0.7  # m, lattice spacing = Table A2 d_min
    d_obs: float = 0.4  # m, d′ = Table A2 d_s, desired distance to the obstacle surface
    r_ratio: float = 1.2  # α range r = r_ratio·d (2006 paper: κ = 1.2)
    r_obs_ratio: float = 1.2  # β range r′ = r_obs_ratio·d′ (2006 paper)
    h_alpha: float = 0.5  # bump of φ_α and a_ij: Table A2 h, listed among the flocking gains
    h_beta: float = 0.9  # bump of φ_β and b_ik: 2006 paper (Table A2 gives no β bump)
    epsilon: float = 0.01  # σ-norm ε (2006 paper 0.1; Table A2 prints 2): docs/flocking.md
    a: float = 5.0  # φ's uneven sigmoid (2006 paper)
    b: float = 5.0
    length_scale: float = 0.05  # m per unit of the law: d = 14 units (docs/flocking.md)
    substeps: int = struct.field(pytree_node=False, default=40)  # per 0.05 s; 25 oscillates

    @property
    def r(self) -> float:
        return self.r_ratio * self.d

    @property
    def r_obs(self) -> float:
        return self.r_obs_ratio * self.d_obs


@struct.dataclass
class UnicycleBounds:
    """Paper Eq. 10 / Table 2: |a| ≤ a_max, |ω| ≤ min(ω_max, v/R_min), v ∈ [v_min, v_max]."""

    a_max: float = 20.0  # m/s²
    omega_max: float = 5.0  # rad/s
    v_min: float = 5.0  # m/s
    v_max: float = 10.0  # m/s
    r_min: float = 0.2  # m, R_uav,min


# PRIMITIVES (Olfati-Saber 2006 §II, §IV, §VII)
def sigma_norm(z: jax.Array, epsilon) -> jax.Array:
    """σ-norm ‖z‖_σ = (√(1+ε‖z‖²) − 1)/ε, differentiable everywhere. z: f[..., D] -> f[...]"""
    return (jnp.sqrt(1.0 + epsilon * jnp.sum(z * z, axis=-1)) - 1.0) / epsilon


def _sigma_norm_scalar(x, epsilon):
    """σ-norm of a length x (r_α = ‖r‖_σ, d_α = ‖d‖_σ, …)."""
    return (jnp.sqrt(1.0 + epsilon * x * x) - 1.0) / epsilon


def sigma_grad(z: jax.Array, epsilon) -> jax.Array:
    """σ_ε(z) = ∇‖z‖_σ = z/√(1+ε‖z‖²): the direction n_ij. z: f[..., D] -> f[..., D]"""
    return z / jnp.sqrt(1.0 + epsilon * jnp.sum(z * z, axis=-1, keepdims=True))


def sigma1(z: jax.Array) -> jax.Array:
    """σ1(z) = z/√(1+‖z‖²) over the last axis (the γ term). z: f[..., D] -> f[..., D]"""
    return z / jnp.sqrt(1.0 + jnp.sum(z * z, axis=-1, keepdims=True))


def _sigma1_scalar(z):
    return z / jnp.sqrt(1.0 + z * z)


def rho_h(z: jax.Array, h) -> jax.Array:
    """Bump ρ_h: 1 for z < h, ½(1 + cos(π(z−h)/(1−h))) on [h, 1], 0 beyond 1."""
    taper = 0.5 * (1.0 + jnp.cos(jnp.pi * (z - h) / (1.0 - h)))
    return jnp.where(z < h, 1.0, jnp.where(z <= 1.0, taper, 0.0))


def phi(z: jax.Array, a, b) -> jax.Array:
    """Uneven sigmoid φ(z) = ½((a+b)σ1(z+c) + (a−b)) with φ(−∞) = −b, φ(+∞) = a.

    The paper's c = |a−b|/√(4ab) gives φ(0) = 0 only for its 0 < a ≤ b; c = (b−a)/√(4ab) is the
    same there and keeps φ(0) = 0 for a > b too.
    """
    c = (b - a) / jnp.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * _sigma1_scalar(z + c) + (a - b))


def phi_alpha(z: jax.Array, r_alpha, d_alpha, h, a, b) -> jax.Array:
    """Action function φ_α(z) = ρ_h(z/r_α) φ(z − d_α); z, r_α, d_α are σ-norms."""
    return rho_h(z / r_alpha, h) * phi(z - d_alpha, a, b)


def phi_beta(z: jax.Array, d_beta, h) -> jax.Array:
    """Repulsive action φ_β(z) = ρ_h(z/d_β)(σ1(z − d_β) − 1) ≤ 0; z, d_β σ-norms."""
    return rho_h(z / d_beta, h) * (_sigma1_scalar(z - d_beta) - 1.0)


def _safe_unit(v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(v/‖v‖, ‖v‖) over the last axis; the unit vector is (1, 0, …) where v = 0."""
    norm = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))
    e0 = jnp.zeros(v.shape[-1], v.dtype).at[0].set(1.0)
    unit = jnp.where(norm > 0, v / jnp.where(norm > 0, norm, 1.0), e0)
    return unit, norm[..., 0]


def beta_agents(pos, vel, obstacle_center, obstacle_radius):
    """β-agents on circular obstacles (§VII-D): q̂ = μq + (1−μ)y, p̂ = μPp, with μ = R/‖q−y‖,
    a = (q−y)/‖q−y‖, P = I − aaᵀ — the nearest boundary point, moving tangentially at the
    angular rate of the agent about the centre (μ scales it to the surface; the brief's "Pp"
    drops μ, we keep the paper's form). For an agent inside the disk, outside the paper's domain,
    μ is capped at 1 so that p̂ stays bounded near the centre.

    pos, vel: f[N, 2], obstacle_center: f[O, 2], obstacle_radius: f[O]
    -> (q_hat f[N, O, 2], p_hat f[N, O, 2])
    """
    unit, dist = _safe_unit(pos[:, None, :] - obstacle_center[None, :, :])
    q_hat = obstacle_center[None, :, :] + obstacle_radius[None, :, None] * unit
    mu = jnp.minimum(obstacle_radius[None, :] / jnp.maximum(dist, 1e-30), 1.0)[..., None]
    p_tan = vel[:, None, :] - jnp.sum(unit * vel[:, None, :], -1, keepdims=True) * unit
    p_hat = mu * p_tan
    return q_hat, p_hat


# THE LAW
def _alpha_term(q, p, present, prm: OlfatiSaberParams, scale):
    """α-lattice gradient plus velocity consensus (Algorithm 1), in law units. q, p: f[N, 2]."""
    eps = prm.epsilon
    r_alpha = _sigma_norm_scalar(prm.r / scale, eps)
    d_alpha = _sigma_norm_scalar(prm.d / scale, eps)
    diff = q[None, :, :] - q[:, None, :]  # q_j − q_i, [N, N, 2]
    z = sigma_norm(diff, eps)
    n = q.shape[0]
    pair = present[:, None] & present[None, :] & ~jnp.eye(n, dtype=bool)
    # φ_α and a_ij both vanish beyond r_α, so the neighbour set N_i = {‖q_j − q_i‖ < r} is implied.
    grad = jnp.where(pair, phi_alpha(z, r_alpha, d_alpha, prm.h_alpha, prm.a, prm.b), 0.0)
    adj = jnp.where(pair, rho_h(z / r_alpha, prm.h_alpha), 0.0)  # a_ij = ρ_h(‖q_j−q_i‖_σ/r_α)
    u_grad = jnp.einsum("ij,ijd->id", grad, sigma_grad(diff, eps))
    u_cons = jnp.einsum("ij,ijd->id", adj, p[None, :, :] - p[:, None, :])
    return prm.c1_alpha * u_grad + prm.c2_alpha * u_cons


def _beta_term(q, p, center, radius, present, prm: OlfatiSaberParams, scale):
    """β-agent obstacle avoidance (Algorithm 3) in law units. center: f[O, 2], radius: f[O]."""
    eps = prm.epsilon
    d_beta = _sigma_norm_scalar(prm.d_obs / scale, eps)
    _, p_hat = beta_agents(q, p, center, radius)
    unit, dist = _safe_unit(q[:, None, :] - center[None, :, :])  # a_k and ‖q − y_k‖, [N, O, …]
    gap = jnp.abs(dist - radius[None, :])  # distance to the surface
    # Outside, q̂ − q = (R − ‖q−y‖)a = −gap·a. For an agent inside the disk (reachable because
    # c1β < c1γ) the literal q̂ lies outward and φ_β would pull it deeper; keeping the offset
    # −gap·a makes the repulsion push outward on both sides of the surface (continuous at it).
    offset = -gap[..., None] * unit
    z = sigma_norm(offset, eps)
    near = present[None, :] & (gap < prm.r_obs / scale)  # N_i^β: ‖q̂_ik − q_i‖ < r′
    grad = jnp.where(near, phi_beta(z, d_beta, prm.h_beta), 0.0)
    adj = jnp.where(near, rho_h(z / d_beta, prm.h_beta), 0.0)  # b_ik
    u_grad = jnp.einsum("ik,ikd->id", grad, sigma_grad(offset, eps))
    u_damp = jnp.einsum("ik,ikd->id", adj, p_hat - p[:, None, :])
    return prm.c1_beta * u_grad + prm.c2_beta * u_damp


@jax.jit
def olfati_saber(
    pos,
    vel,
    obstacle_center,
    obstacle_radius,
    goal_pos,
    goal_vel,
    params: OlfatiSaberParams = OlfatiSaberParams(),  # noqa: B008 - frozen and hashable
    *,
    obstacle_mask=None,
    agent_mask=None,
) -> jax.Array:
    """Algorithm 3 acceleration (m/s²) for every agent.

    pos, vel: f[N, 2] (m, m/s); obstacle_center: f[O, 2]; obstacle_radius: f[O] (≤ 0: absent);
    goal_pos, goal_vel: f[2] (one γ-agent) or f[N, 2] (one per agent);
    obstacle_mask: bool[O] or None; agent_mask: bool[N] or None (absent agents exert no force and
    get zero acceleration) -> f[N, 2]
    """
    dtype = jnp.result_type(pos, float)
    s = params.length_scale
    q, p = jnp.asarray(pos, dtype) / s, jnp.asarray(vel, dtype) / s
    center = jnp.asarray(obstacle_center, dtype).reshape(-1, 2) / s
    radius = jnp.asarray(obstacle_radius, dtype).reshape(-1) / s
    n = q.shape[0]
    present = jnp.ones(n, bool) if agent_mask is None else jnp.asarray(agent_mask, bool)
    obs_present = radius > 0
    if obstacle_mask is not None:
        obs_present = obs_present & jnp.asarray(obstacle_mask, bool)
    q_r = jnp.broadcast_to(jnp.asarray(goal_pos, dtype) / s, q.shape)
    p_r = jnp.broadcast_to(jnp.asarray(goal_vel, dtype) / s, q.shape)
    u_gamma = -params.c1_gamma * sigma1(q - q_r) - params.c2_gamma * (p - p_r)  # Algorithm 2
    u = (
        _alpha_term(q, p, present, params, s)
        + _beta_term(q, p, center, radius, obs_present, params, s)
        + u_gamma
    )
    return jnp.where(present[:, None], u * s, 0.0)


# UNICYCLE COMMANDS (paper Eq. 9-10)
# τ = 1/c2γ: with the law's velocity damping −c2γ(p − p_r), p + τu is the velocity the law
# steers to (p_r plus the α, β, γ pulls over c2γ); a longer τ, e.g. one 0.05 s step, overshoots
# (τ·c2γ ≈ 6) and turns every UAV against its own motion.
DEFAULT_TAU = 1.0 / 126.49


@jax.jit
def accel_to_unicycle(
    accel,
    speed,
    heading,
    bounds: UnicycleBounds = UnicycleBounds(),  # noqa: B008 - frozen and hashable
    tau: float = DEFAULT_TAU,
    response_time: float = 0.05,
) -> tuple[jax.Array, jax.Array]:
    """Turn a planar acceleration into unicycle commands within Eq. 10.

    The desired velocity is p_d = v·t̂ + τ·u. The UAV turns towards p_d at rate Δθ/T and tracks
    the speed v_d = clip(t̂·p_d, v_min, v_max) at rate (v_d − v)/T (T = response_time; the forward
    part of p_d, so a command behind the UAV slows it to v_min, the tightest turn, instead of
    speeding it up); then a is clipped to ±a_max and ω to ±min(ω_max, v/R_min). NaN
    accelerations count as zero, so a bad input cannot poison the env state.

    accel: f[N, 2] (m/s²), speed: f[N] (m/s), heading: f[N] (rad) -> (a f[N], omega f[N])
    """
    accel = jnp.nan_to_num(jnp.asarray(accel), nan=0.0, posinf=1e30, neginf=-1e30)
    t_hat = jnp.stack([jnp.cos(heading), jnp.sin(heading)], axis=-1)
    p_d = speed[:, None] * t_hat + tau * accel
    wanted = jnp.arctan2(p_d[:, 1], p_d[:, 0])
    has_dir = jnp.sum(jnp.abs(p_d), axis=-1) > 0
    turn = jnp.where(has_dir, jnp.arctan2(jnp.sin(wanted - heading), jnp.cos(wanted - heading)), 0)
    v_d = jnp.clip(jnp.sum(p_d * t_hat, axis=-1), bounds.v_min, bounds.v_max)
    a = jnp.clip((v_d - speed) / response_time, -bounds.a_max, bounds.a_max)
    omega_max = jnp.minimum(bounds.omega_max, jnp.maximum(speed, 0.0) / bounds.r_min)
    return a, jnp.clip(turn / response_time, -omega_max, omega_max)


# SIMULATORS (tests, scripted baseline)
@struct.dataclass
class FlockTrajectory:
    """Per outer step t = 1..T: pos, vel f[T, N, 2]; goal_pos f[T, N, 2]."""

    pos: jax.Array
    vel: jax.Array
    goal_pos: jax.Array


def double_integrator_step(
    pos, vel, obstacle_center, obstacle_radius, goal_pos, goal_vel, params, dt, **masks
):
    """One step of q̇ = p, ṗ = u over dt, as `params.substeps` semi-implicit Euler sub-steps
    (p first, then q with the new p). The γ-agent moves with goal_vel during the step.
    Returns (pos, vel, goal_pos) with the shapes of the inputs."""
    h = dt / params.substeps

    def sub(carry, _):
        q, p, q_r = carry
        u = olfati_saber(q, p, obstacle_center, obstacle_radius, q_r, goal_vel, params, **masks)
        p = p + h * u
        return (q + h * p, p, q_r + h * goal_vel), None

    (pos, vel, goal_pos), _ = jax.lax.scan(sub, (pos, vel, goal_pos), None, params.substeps)
    return pos, vel, goal_pos


@functools.partial(jax.jit, static_argnames=("num_steps",))
def rollout(
    pos,
    vel,
    obstacle_center,
    obstacle_radius,
    goal_pos,
    goal_vel,
    params: OlfatiSaberParams = OlfatiSaberParams(),  # noqa: B008
    *,
    num_steps: int,
    dt: float = 0.05,
    obstacle_mask=None,
    agent_mask=None,
) -> FlockTrajectory:
    """Simulate Algorithm 3 on double integrators for num_steps steps of dt (each with
    params.substeps sub-steps). Shapes as `olfati_saber`; returns f[num_steps, N, 2] states."""
    masks = {"obstacle_mask": obstacle_mask, "agent_mask": agent_mask}
    goal_pos = jnp.broadcast_to(jnp.asarray(goal_pos, pos.dtype), pos.shape)
    goal_vel = jnp.broadcast_to(jnp.asarray(goal_vel, pos.dtype), pos.shape)

    def step(carry, _):
        carry = double_integrator_step(
            *carry[:2], obstacle_center, obstacle_radius, carry[2], goal_vel, params, dt, **masks
        )
        return carry, carry

    _, (ps, vs, gs) = jax.lax.scan(step, (pos, vel, goal_pos), None, num_steps)
    return FlockTrajectory(pos=ps, vel=vs, goal_pos=gs)


@functools.partial(jax.jit, static_argnames=("num_steps",))
def rollout_unicycle(
    pos,
    speed,
    heading,
    obstacle_center,
    obstacle_radius,
    goal_pos,
    goal_vel,
    params: OlfatiSaberParams = OlfatiSaberParams(),  # noqa: B008
    bounds: UnicycleBounds = UnicycleBounds(),  # noqa: B008
    *,
    num_steps: int,
    dt: float = 0.05,
    obstacle_mask=None,
) -> FlockTrajectory:
    """The flocking law driving paper Eq. 9 UAVs: each step converts the law's acceleration with
    `accel_to_unicycle` (response time dt), updates v (clipped to [v_min, v_max]), then θ, then
    the position. pos: f[N, 2], speed, heading: f[N] -> FlockTrajectory (vel = v·t̂)."""
    goal_pos = jnp.broadcast_to(jnp.asarray(goal_pos, pos.dtype), pos.shape)

    def step(carry, _):
        q, v, th, q_r = carry
        vel = v[:, None] * jnp.stack([jnp.cos(th), jnp.sin(th)], -1)
        u = olfati_saber(
            q, vel, obstacle_center, obstacle_radius, q_r, goal_vel, params,
            obstacle_mask=obstacle_mask,
        )  # fmt: skip
        a, omega = accel_to_unicycle(u, v, th, bounds, response_time=dt)
        v = jnp.clip(v + a * dt, bounds.v_min, bounds.v_max)
        th = th + omega * dt
        vel = v[:, None] * jnp.stack([jnp.cos(th), jnp.sin(th)], -1)
        carry = (q + vel * dt, v, th, q_r + goal_vel * dt)
        return carry, (carry[0], vel, carry[3])

    _, (ps, vs, gs) = jax.lax.scan(step, (pos, speed, heading, goal_pos), None, num_steps)
    return FlockTrajectory(pos=ps, vel=vs, goal_pos=gs)
