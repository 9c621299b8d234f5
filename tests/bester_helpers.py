"""What tests/test_agents_bester.py and tests/test_trainer_step_schedule.py share: a tiny env whose
episodes end at a random true length shorter than max_steps (Platform's and Goal's shape), with
a kind of two parameters (Goal's kick-to), and optionally `info["success"]`; and a tiny config of
Bester et al.'s agents for it."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_jax.core import Environment, float_dtype
from pdgn_jax.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class CountdownConfig:
    num_agents: int = 1
    max_steps: int = 6
    longest: int = 4  # the true length L of an episode is uniform in 1..longest
    # "end": success on the terminating step; "short": only where L = 1; "after": on the step
    # after the termination (an episode that stops there never sees it); "none": no such key
    success: str = "none"


@struct.dataclass
class CountdownState:
    t: jax.Array  # i32, steps taken
    length: jax.Array  # i32, L


class Countdown(Environment):
    """Each step pays 1 to every agent: an episode's reward is the number of steps it ran."""

    name = "countdown"
    kind_names = ("kick", "shoot")
    param_sizes = property(lambda self: (2, 1))  # kick: two numbers, shoot: one
    obs_dim = 3
    num_neighbors = 0
    param_low = property(lambda self: np.array([-1.0, 0.0, -2.0], np.float32))
    param_high = property(lambda self: np.array([1.0, 4.0, 2.0], np.float32))
    kind_has_param = property(lambda self: np.ones(2, bool))

    def __init__(self, **overrides):
        self.config = CountdownConfig(**overrides)

    def _obs(self, state, key):
        noise = jax.random.uniform(key, (self.num_agents, 2), float_dtype(), -1.0, 1.0)
        left = jnp.full((self.num_agents, 1), (state.length - state.t) / self.config.longest)
        return jnp.concatenate([left.astype(float_dtype()), noise], axis=-1)

    def reset(self, key):
        k_len, k_obs = jax.random.split(key)
        length = jax.random.randint(k_len, (), 1, self.config.longest + 1)
        state = CountdownState(t=jnp.zeros((), jnp.int32), length=length)
        return self._obs(state, k_obs), state

    def graph(self, state):
        n = self.num_agents
        return jnp.zeros((n, 0), jnp.int32), jnp.zeros((n, 0), bool)

    def step(self, key, state, action):
        new = state.replace(t=state.t + 1)
        terminated = new.t >= state.length
        truncated = ~terminated & (new.t >= self.config.max_steps)
        neighbors, mask = self.graph(new)
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "neighbors": neighbors,
            "neighbor_mask": mask,
        }
        mode = self.config.success
        if mode != "none":
            at = {"end": new.t == state.length, "after": new.t == state.length + 1}
            info["success"] = at.get(mode, (new.t == 1) & (state.length == 1))
        reward = jnp.ones((self.num_agents,), float_dtype())
        return self._obs(new, key), new, reward, terminated | truncated, info


def bester_config(algo: str = "bester-mpdqn", **sets) -> TrainConfig:
    """Bester's agents at test size on the step schedule; `sets` override any field."""
    base = dict(
        env="countdown",
        algo=algo,
        preset="test",
        episodes=8,
        warmup_episodes=0,
        update_schedule="step",
        warmup_transitions=5,
        batch_size=4,
        buffer_size=200,
        lr_critic=1e-3,
        lr_actor=1e-4,
        lr_schedule="constant",
        gamma=0.9,
        tau=0.1,
        tau_actor=0.01,
        policy_hidden=(8,),
        critic_hidden=(8,),
        eps_decay=0.1,
        eps_end=0.1,
        eval_every=4,
        eval_episodes=2,
        chunk_episodes=8,
    )
    config = dataclasses.replace(TrainConfig(), **{**base, **sets})
    config.validate()
    return config
