"""A probe environment whose optimal hybrid action and values are known, for learning tests.

Each agent picks a kind k and a parameter x ∈ [−1, 1]; the bandit reward is
    b(k, x) = peak_k − (x − best_param_k)²
whose optimum r* = max(peak) is kind `argmax(peak)` with parameter `best_param` of that kind.
Positions are random at every step (so the graph and the relation kernels are exercised).

`max_steps=1` (default): the episode terminates after one step with r = b(k, x), so
Q*(k, x) = r exactly. Observations are uniform noise, carrying no information.

`max_steps=2` (bootstrapping): step 1 pays 0 and writes b(k₁, x₁) into the next observation;
step 2 pays that carry plus its own bandit, r₂ = b(k₁, x₁) + b(k₂, x₂), then terminates. So
Q*(o₂, k, x) = carry + b(k, x) and Q*(o₁, k, x) = γ·(b(k, x) + r*): the optimal step-1 value
γ·2r* = γ·max r₂ is learned only through the TD target (target actor on o′, γ), and the optimal
return is 2r*. Observations: obs[0] is the phase (−1 on step 1, +1 on step 2), obs[1] the
carry (0 on step 1), the rest uniform noise.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_jax.core import ConfigError, Environment, HybridAction, float_dtype
from envs_jax.graph import knn_graph


@dataclasses.dataclass(frozen=True)
class ProbeConfig:
    num_agents: int = 3
    obs_dim: int = 4
    num_neighbors: int = 2
    comm_radius: float = 1.0
    peak: tuple[float, ...] = (0.2, 1.0, 0.5)  # best reward of each kind
    best_param: tuple[float, ...] = (0.0, 0.5, -0.6)  # where each kind's reward peaks
    max_steps: int = 1  # 1: a bandit; 2: a bandit whose reward is paid one step later

    def validate(self) -> None:
        if len(self.peak) != len(self.best_param) or len(self.peak) < 2:
            raise ConfigError("probe needs len(peak) == len(best_param) >= 2")
        if self.num_agents < 1 or self.obs_dim < 1 or self.num_neighbors < 0:
            raise ConfigError("probe needs num_agents >= 1, obs_dim >= 1 and num_neighbors >= 0")
        if self.max_steps not in (1, 2):
            raise ConfigError(f"probe max_steps must be 1 or 2, not {self.max_steps!r}")
        if self.max_steps == 2 and self.obs_dim < 2:
            raise ConfigError("the two-step probe needs obs_dim >= 2 (phase and carry)")


@struct.dataclass
class ProbeState:
    agent_pos: jax.Array  # f[N, 2]
    obs: jax.Array  # f[N, obs_dim]
    t: jax.Array  # i32


class Probe(Environment):
    name = "probe"

    def __init__(self, config: ProbeConfig | None = None):
        self.config = config or ProbeConfig()
        self.config.validate()
        self.kind_names = tuple(f"kind{k}" for k in range(len(self.config.peak)))

    obs_dim = property(lambda self: self.config.obs_dim)
    num_neighbors = property(lambda self: self.config.num_neighbors)
    param_low = property(lambda self: -np.ones(self.num_kinds, np.float32))
    param_high = property(lambda self: np.ones(self.num_kinds, np.float32))
    kind_has_param = property(lambda self: np.ones(self.num_kinds, bool))

    @property
    def optimum(self) -> tuple[int, float, float]:
        """(best kind, its best parameter, the optimal bandit reward r*)."""
        k = int(np.argmax(self.config.peak))
        return k, self.config.best_param[k], self.config.peak[k]

    def reset(self, key: jax.Array):
        c = self.config
        k_pos, k_obs = jax.random.split(key)
        dt = float_dtype()
        state = ProbeState(
            agent_pos=jax.random.uniform(k_pos, (c.num_agents, 2), dt),
            obs=jax.random.uniform(k_obs, (c.num_agents, c.obs_dim), dt, -1.0, 1.0),
            t=jnp.zeros((), jnp.int32),
        )
        if c.max_steps == 2:
            state = state.replace(obs=self._mark(state.obs, -1.0, jnp.zeros(c.num_agents, dt)))
        return state.obs, state

    @staticmethod
    def _mark(obs: jax.Array, phase: float, carry: jax.Array) -> jax.Array:
        """The two-step probe's observation: phase in obs[0], carry in obs[1]."""
        return obs.at[:, 0].set(phase).at[:, 1].set(carry.astype(obs.dtype))

    def graph(self, state: ProbeState):
        return knn_graph(state.agent_pos, self.config.num_neighbors, self.config.comm_radius)

    def step(self, key: jax.Array, state: ProbeState, action: HybridAction):
        c = self.config
        kind, x = self.clip_action(action)
        peak = jnp.asarray(c.peak, float_dtype())[kind]
        best = jnp.asarray(c.best_param, float_dtype())[kind]
        bandit = peak - (x - best) ** 2
        next_obs, new = self.reset(key)
        new = new.replace(t=state.t + 1)
        if c.max_steps == 1:
            reward, done = bandit, jnp.ones((), bool)
        else:  # step 1 pays 0 and carries b(k₁, x₁) in o₂; step 2 pays carry + b(k₂, x₂)
            first = state.t == 0
            carry = state.obs[:, 1]
            reward = jnp.where(first, jnp.zeros_like(bandit), carry + bandit)
            new = new.replace(obs=self._mark(new.obs, 1.0, jnp.where(first, bandit, 0.0)))
            next_obs, done = new.obs, ~first
        neighbors, mask = self.graph(new)
        info = {
            "terminated": done,
            "truncated": jnp.zeros((), bool),
            "neighbors": neighbors,
            "neighbor_mask": mask,
        }
        return next_obs, new, reward, done, info
