"""Modified simple spread (paper §4.2, Table 4; SPEC §5.1).

Physics are MPE `simple_spread_v3`'s (reference: the PyPI package mpe2 1.1.1) step for step:
position moves with the old velocity, the velocity is damped, then force·dt/mass is added; the
contact force between every pair of agents is a softplus of their penetration. The paper's changes:
a hybrid action (five kinds, one force magnitude each), an 18-dim local observation with the two
nearest agents within R_com, and the reward w_base·r_mpe + w_local·(−distance to nearest landmark).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_jax.core import ConfigError, Environment, HybridAction, float_dtype
from envs_jax.graph import gather_relative, knn_graph, pairwise_sq_dist

KIND_NAMES = ("no_action", "move_left", "move_right", "move_down", "move_up")
# The unit force direction of each kind: MPE's u = (a2 − a1, a4 − a3) for the action vector with
# only component `kind` set.
_DIRECTIONS = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], np.float64)


# Up to this many agents the contact forces are computed on the N(N−1)/2 unordered pairs and
# summed per agent by an incidence matmul; beyond it on dense N×N planes. On CPU the pair list
# is 3.6× faster at N = 5 (the dense planes' rows of 5 vectorise poorly) and the dense planes
# win from N ≈ 16 on (measured); the incidence matrix also grows as N³.
PAIR_LIST_MAX_AGENTS = 12


def _incidence(n: int) -> np.ndarray:
    """f[N, P] with +1 at (i, p) and −1 at (j, p) for the p-th pair (i < j) of np.triu_indices."""
    i, j = np.triu_indices(n, 1)
    out = np.zeros((n, i.size))
    out[i, np.arange(i.size)] = 1.0
    out[j, np.arange(i.size)] = -1.0
    return out


@dataclasses.dataclass(frozen=True)
class SpreadConfig:
    """Paper Table 4 defaults; MPE constants from mpe2 1.1.1 (`_mpe_utils/core.py`)."""

    num_agents: int = 5  # N
    num_landmarks: int = 5
    agent_size: float = 0.05  # R_agent (mpe2 default 0.15)
    landmark_size: float = 0.1  # R_mark; landmarks never collide, so this only draws them
    local_ratio: float = 0.2  # weight of MPE's collision term (mpe2 default 0.5)
    w_base: float = 0.4  # weight of MPE's reward in the paper's mix
    w_local: float = 0.6  # weight of −(distance to the nearest landmark)
    comm_radius: float = 0.5  # R_com
    num_neighbors: int = 2  # K: neighbours in the observation and the graph
    max_steps: int = 25
    dt: float = 0.1
    damping: float = 0.25
    mass: float = 1.0
    sensitivity: float = 5.0  # MPE's force per unit action
    contact_force: float = 100.0
    contact_margin: float = 1e-3
    spawn_range: float = 1.0  # agents and landmarks uniform in [−spawn_range, spawn_range]²
    # The observation's layout of the landmarks (not the paper's; the ladder's lever, issue 18):
    # "index" lists them in the env's order, the same for every agent (the paper's); "nearest"
    # lists each agent's landmarks nearest first. observed_landmarks > 0 keeps at most that many
    # (the nearest; needs "nearest"); 0 keeps all.
    landmark_order: str = "index"
    observed_landmarks: int = 0

    def validate(self) -> None:
        if self.num_agents < 1 or self.num_landmarks < 1:
            raise ConfigError("spread needs num_agents >= 1 and num_landmarks >= 1")
        if self.num_neighbors < 0 or self.max_steps < 1:
            raise ConfigError("spread needs num_neighbors >= 0 and max_steps >= 1")
        if not 0.0 <= self.local_ratio <= 1.0:
            raise ConfigError(f"local_ratio={self.local_ratio} must lie in [0, 1]")
        if self.contact_margin <= 0 or self.mass <= 0:
            raise ConfigError("contact_margin and mass must be positive")
        if self.landmark_order not in ("index", "nearest"):
            raise ConfigError(f"landmark_order={self.landmark_order!r}: valid index, nearest")
        if self.observed_landmarks < 0:
            raise ConfigError(f"observed_landmarks={self.observed_landmarks} must be >= 0")
        if self.observed_landmarks and self.landmark_order != "nearest":
            raise ConfigError("observed_landmarks > 0 needs landmark_order=nearest")


@struct.dataclass
class SpreadState:
    agent_pos: jax.Array  # f[N, 2]
    agent_vel: jax.Array  # f[N, 2]
    landmark_pos: jax.Array  # f[L, 2]
    t: jax.Array  # i32, steps taken this episode


class Spread(Environment):
    """N agents must cover L landmarks without colliding; hybrid action per agent."""

    name = "spread"
    kind_names = KIND_NAMES

    def __init__(self, config: SpreadConfig | None = None):
        self.config = config or SpreadConfig()
        self.config.validate()

    # attributes of the SPEC §3 contract
    @property
    def obs_dim(self) -> int:
        return 4 + 2 * self.observed_landmarks + 2 * self.config.num_neighbors

    @property
    def observed_landmarks(self) -> int:
        c = self.config
        return (
            min(c.observed_landmarks, c.num_landmarks) if c.observed_landmarks else c.num_landmarks
        )

    @property
    def num_neighbors(self) -> int:
        return self.config.num_neighbors

    @property
    def param_low(self) -> np.ndarray:
        return np.zeros(self.num_kinds, np.float32)

    @property
    def param_high(self) -> np.ndarray:
        return np.ones(self.num_kinds, np.float32)

    @property
    def kind_has_param(self) -> np.ndarray:
        return np.array([False, True, True, True, True])

    @property
    def noop_param(self) -> np.ndarray:
        return np.zeros(self.num_kinds, np.float32)  # no_action, and a move of magnitude 0

    # dynamics
    def reset(self, key: jax.Array):
        c = self.config
        dt = float_dtype()
        r = c.spawn_range
        # one draw for agents and landmarks: on CPU a threefry call costs more than its numbers
        spawn = jax.random.uniform(key, (c.num_agents + c.num_landmarks, 2), dt, -r, r)
        state = SpreadState(
            agent_pos=spawn[: c.num_agents],
            agent_vel=jnp.zeros((c.num_agents, 2), dt),
            landmark_pos=spawn[c.num_agents :],
            t=jnp.zeros((), jnp.int32),
        )
        return self._observe(state, *self.graph(state)), state

    def graph(self, state: SpreadState):
        return knn_graph(state.agent_pos, self.config.num_neighbors, self.config.comm_radius)

    def action_force(self, action: HybridAction) -> jax.Array:
        """MPE's action force f[N, 2] = sensitivity · direction(kind) · param (no_action: 0)."""
        kind, param = self.clip_action(action)
        direction = jnp.asarray(_DIRECTIONS, float_dtype())[kind]
        return self.config.sensitivity * direction * param[:, None]

    def contact_forces(self, pos: jax.Array) -> jax.Array:
        """Sum over all other agents j of MPE's softplus contact force on agent i, f[N, 2]:
        contact_force · δ/|δ| · k·log(1 + exp(−(|δ| − 2·size)/k)), δ = p_i − p_j."""
        n = pos.shape[0]
        x, y = pos[:, 0], pos[:, 1]  # separate planes: a trailing axis of 2 vectorises poorly
        if n <= PAIR_LIST_MAX_AGENTS:
            # each unordered pair once, as MPE's loop over b > a does: +f on i, −f on j
            i, j = np.triu_indices(n, 1)
            dx, dy = x[i] - x[j], y[i] - y[j]  # f[P]
            scale = self._contact_scale(dx, dy, True)
            incidence = jnp.asarray(_incidence(n), pos.dtype)  # f[N, P]

            def per_agent(f):  # HIGHEST: no reduced-precision matmul passes on accelerators
                return jnp.matmul(incidence, f, precision=jax.lax.Precision.HIGHEST)

            return jnp.stack([per_agent(scale * dx), per_agent(scale * dy)], axis=-1)
        dx = x[:, None] - x[None, :]  # f[N, N]
        dy = y[:, None] - y[None, :]
        scale = self._contact_scale(dx, dy, ~jnp.eye(n, dtype=bool))
        return jnp.stack([jnp.sum(scale * dx, axis=1), jnp.sum(scale * dy, axis=1)], axis=-1)

    def _contact_scale(self, dx: jax.Array, dy: jax.Array, valid) -> jax.Array:
        """contact_force · penetration / |δ| for offsets δ = (dx, dy), 0 where not `valid`."""
        c = self.config
        dist = jnp.sqrt(dx * dx + dy * dy)
        k = c.contact_margin
        penetration = jnp.logaddexp(0.0, -(dist - 2 * c.agent_size) / k) * k
        # Coincident agents (|δ| = 0, where MPE divides by zero) and i = j get no force.
        valid = valid & (dist > 0)
        safe = jnp.where(valid, dist, 1.0)
        return jnp.where(valid, c.contact_force * penetration / safe, 0.0)

    def step(self, key: jax.Array, state: SpreadState, action: HybridAction):
        del key  # deterministic dynamics
        c = self.config
        force = self.action_force(action) + self.contact_forces(state.agent_pos)
        pos = state.agent_pos + state.agent_vel * c.dt
        vel = state.agent_vel * (1 - c.damping) + force / c.mass * c.dt
        t = state.t + 1
        new = state.replace(agent_pos=pos, agent_vel=vel, t=t)
        mpe, local, collisions = self._rewards(new)
        reward = c.w_base * mpe + c.w_local * local
        neighbors, mask = self.graph(new)
        obs = self._observe(new, neighbors, mask)
        truncated = t >= c.max_steps
        terminated = jnp.zeros((), bool)
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "neighbors": neighbors,
            "neighbor_mask": mask,
            "mpe_reward": mpe,
            "local_reward": local,
            "collisions": collisions,
        }
        return obs, new, reward, terminated | truncated, info

    def _rewards(self, state: SpreadState):
        """(r_mpe f[N], r_local f[N], collisions i32[N]) on post-step positions."""
        c = self.config
        n = c.num_agents
        d_agents = jnp.sqrt(pairwise_sq_dist(state.agent_pos))
        collide = (d_agents < 2 * c.agent_size) & ~jnp.eye(n, dtype=bool)
        collisions = jnp.sum(collide, axis=1)
        d_land = jnp.sqrt(pairwise_sq_dist(state.agent_pos, state.landmark_pos))  # [N, L]
        global_term = -jnp.sum(jnp.min(d_land, axis=0))  # each landmark's nearest agent
        mpe = c.local_ratio * -collisions.astype(d_land.dtype) + (1 - c.local_ratio) * global_term
        local = -jnp.min(d_land, axis=1)  # the paper's term: distance to my nearest landmark
        return mpe, local, collisions

    def _observe(self, state: SpreadState, neighbors: jax.Array, mask: jax.Array) -> jax.Array:
        """f[N, obs_dim]: own velocity, own position, landmarks relative to the agent (in the
        env's order, or nearest first: `landmark_order`), then the K nearest agents within R_com
        relative to the agent (the graph C), nearest first, zero-padded."""
        pos = state.agent_pos
        landmarks = state.landmark_pos[None, :, :] - pos[:, None, :]  # [N, L, 2]
        if self.config.landmark_order == "nearest":
            order = jnp.argsort(jnp.sum(landmarks**2, -1), axis=1)[:, : self.observed_landmarks]
            landmarks = jnp.take_along_axis(landmarks, order[..., None], axis=1)
        others = gather_relative(pos, neighbors, mask)
        n = pos.shape[0]
        return jnp.concatenate(
            [state.agent_vel, pos, landmarks.reshape(n, -1), others.reshape(n, -1)], axis=1
        )
