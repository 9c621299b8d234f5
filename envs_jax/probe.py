"""A one-step probe environment whose optimal hybrid action is known, for learning tests.

Each agent picks a kind k and a parameter x ∈ [−1, 1]; the reward is
    r = peak_k − (x − best_param_k)²
and the episode terminates after one step, so Q*(k, x) = r exactly. The optimum is kind
`argmax(peak)` with parameter `best_param` of that kind. Observations are uniform noise and
positions random (so the graph and the relation kernels are exercised), carrying no information.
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
    max_steps: int = 1

    def validate(self) -> None:
        if len(self.peak) != len(self.best_param) or len(self.peak) < 2:
            raise ConfigError("probe needs len(peak) == len(best_param) >= 2")
        if self.max_steps != 1:
            raise ConfigError("probe episodes are one step long (max_steps=1)")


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
        """(best kind, its best parameter, the optimal reward)."""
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
        return state.obs, state

    def graph(self, state: ProbeState):
        return knn_graph(state.agent_pos, self.config.num_neighbors, self.config.comm_radius)

    def step(self, key: jax.Array, state: ProbeState, action: HybridAction):
        c = self.config
        kind, x = self.clip_action(action)
        peak = jnp.asarray(c.peak, float_dtype())[kind]
        best = jnp.asarray(c.best_param, float_dtype())[kind]
        reward = peak - (x - best) ** 2
        next_obs, new = self.reset(key)
        new = new.replace(t=state.t + 1)
        neighbors, mask = self.graph(new)
        info = {
            "terminated": jnp.ones((), bool),
            "truncated": jnp.zeros((), bool),
            "neighbors": neighbors,
            "neighbor_mask": mask,
        }
        return next_obs, new, reward, jnp.ones((), bool), info
