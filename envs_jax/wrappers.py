"""Wrappers over the environment contract."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs_jax.core import Environment, HybridAction


class AutoReset:
    """Resets the wrapped env whenever an episode ends (terminated or truncated).

    The returned observation, state and graph are those of the new episode; the pre-reset ones are
    kept in info["final_obs"], info["final_neighbors"] and info["final_neighbor_mask"] so that a
    time-limit end can still bootstrap from the true last observation. Attributes of the wrapped
    env (num_agents, num_kinds, param_low, …) pass through.
    """

    def __init__(self, env: Environment):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, key: jax.Array):
        return self.env.reset(key)

    def graph(self, state):
        return self.env.graph(state)

    def step(self, key: jax.Array, state, action: HybridAction):
        k_step, k_reset = jax.random.split(key)
        obs, state, reward, done, info = self.env.step(k_step, state, action)
        reset_obs, reset_state = self.env.reset(k_reset)
        reset_neighbors, reset_mask = self.env.graph(reset_state)

        def pick(new, old):
            return jnp.where(done, new, old)

        info = dict(info)
        info["final_obs"] = obs
        info["final_neighbors"] = info["neighbors"]
        info["final_neighbor_mask"] = info["neighbor_mask"]
        info["neighbors"] = pick(reset_neighbors, info["neighbors"])
        info["neighbor_mask"] = pick(reset_mask, info["neighbor_mask"])
        state = jax.tree.map(pick, reset_state, state)
        obs = pick(reset_obs, obs)
        return obs, state, reward, done, info

    def __repr__(self) -> str:
        return f"AutoReset({self.env!r})"
