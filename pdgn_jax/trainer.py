"""The collect → replay → update loop, compiled end to end (Algorithm 1).

One training episode per seed = COLLECT a whole episode with `lax.scan`, ADD it to the seed's ring
buffer, UPDATE `epoch` times once past warm-up, EVALUATE greedily every `eval_every` episodes. A
chunk scans many episodes; seeds are a `vmap` axis. The episode counter is shared by all seeds and
kept outside the vmapped state, so the warm-up and evaluation predicates stay real `lax.cond`s
instead of becoming selects that run both branches for every seed.

    trainer = Trainer(config)
    state = trainer.init([0, 1, 2, 3, 4])
    state, metrics = trainer.train_chunk(state, 20)   # metrics: f[20, seeds] per key

    train = make_train(env, config)                   # or: one pure function of a key
    final, metrics = jax.jit(jax.vmap(train))(keys)
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from envs_jax.core import float_dtype
from pdgn_jax.agents import make_agent
from pdgn_jax.config import TrainConfig, make_env
from pdgn_jax.replay import ReplayBuffer, Transition, add, buffer_bytes, init_buffer, sample
from pdgn_jax.schedules import epsilon as epsilon_schedule

METRIC_KEYS = ("train_reward", "test_reward", "epsilon", "critic_loss", "actor_loss", "trr_loss")


@struct.dataclass
class SeedState:
    """Everything one seed carries between episodes."""

    agent: Any  # the agent's params, targets, optimiser states
    buffer: ReplayBuffer
    key: jax.Array  # u32[2], this seed's stream for envs, exploration and sampling


@struct.dataclass
class RunnerState:
    seeds: SeedState  # every leaf has a leading [num_seeds] axis
    episode: jax.Array  # i32 scalar: episodes done, shared by all seeds


class Trainer:
    def __init__(self, config: TrainConfig, env=None):
        config.validate()
        self.config = config
        self.env = env if env is not None else make_env(config)
        self.agent = make_agent(config, self.env)
        # Under the seeds' vmap, "map" runs the updates seed after seed (lax.map in the same
        # program, via sequential_vmap): XLA:CPU runs one seed's 2-D matmuls faster than
        # per-seed batched ones (config.seed_axis).
        updates = self._scan_updates
        if config.seed_axis == "map":
            updates = jax.custom_batching.sequential_vmap(updates)
        self._updates = updates

    # Trainers with equal configs share compiled chunks (jit keys on the static `self`).
    def _key(self):
        return (self.config, type(self.env), self.env.config)

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, Trainer) and self._key() == other._key()

    # SHAPES
    def example_transition(self) -> Transition:
        """The replay stores the env's float dtype: float64 under `jax_enable_x64` (SPEC §3:
        observations and rewards are float64 end to end), never a silent downcast."""
        env, n, f = self.env, self.env.num_agents, float_dtype()
        return Transition(
            obs=jnp.zeros((n, env.obs_dim), f),
            action=jnp.zeros((n,), jnp.int32),
            kind=jnp.zeros((n,), jnp.int32),
            param=jnp.zeros((n, env.param_dim), f),
            neighbors=jnp.zeros((n, env.num_neighbors), jnp.int32),
            neighbor_mask=jnp.zeros((n, env.num_neighbors), bool),
            reward=jnp.zeros((n,), f),
            next_obs=jnp.zeros((n, env.obs_dim), f),
            terminal=jnp.zeros((), bool),
        )

    @property
    def buffer_capacity(self) -> int:
        """Transitions stored per seed; a fixed controller stores nothing (one dummy slot)."""
        return self.config.buffer_size if self.config.learns else 1

    def buffer_bytes_per_seed(self) -> int:
        return buffer_bytes(self.example_transition(), self.buffer_capacity)

    def init_seed(self, key: jax.Array) -> SeedState:
        """Independent streams per seed: init and the run's stream are split from the seed key."""
        k_init, k_run = jax.random.split(key)
        buffer = init_buffer(self.example_transition(), self.buffer_capacity)
        return SeedState(agent=self.agent.init(k_init), buffer=buffer, key=k_run)

    def init(self, seeds: Sequence[int]) -> RunnerState:
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        return RunnerState(seeds=self._init_seeds(keys), episode=jnp.zeros((), jnp.int32))

    @partial(jax.jit, static_argnums=0)
    def _init_seeds(self, keys: jax.Array) -> SeedState:
        return jax.vmap(self.init_seed)(keys)

    # COLLECT
    def rollout(self, agent_state, key: jax.Array, epsilon, greedy: bool, record: bool = False):
        """One episode of `max_steps` steps; o′ is the observation the step returned, before any
        reset. A step is `valid` (a transition to learn from) if it came before a true
        termination (fixed shapes) and was the agents' own: an env that drives some steps itself
        (engagement's mission rally, `info["rally"]`) ignored the action there, so those steps are
        not valid, though their rewards count in the episode reward.

        -> (transitions with leading [T], valid bool[T], episode reward = mean over agents of the
        undiscounted return of the steps before a termination); with `record`, also a dict of the
        env states before and after each step, `alive` (bool[T], the steps before a
        termination), `done` and the env's `info` (leading [T]), for rendering.
        """
        env = self.env
        k_reset, k_steps = jax.random.split(key)
        obs, env_state = env.reset(k_reset)
        neighbors, mask = env.graph(env_state)

        def step(carry, k):
            state, obs, neighbors, mask, alive = carry
            k_act, k_env = jax.random.split(k)
            action, action_id = self.agent.act(
                agent_state, obs, neighbors, mask, state, k_act, epsilon, greedy
            )
            next_obs, env_state, reward, done, info = env.step(k_env, state, action)
            transition = Transition(
                obs=obs,
                action=action_id,
                kind=action.kind,
                param=action.param,
                neighbors=neighbors,
                neighbor_mask=mask,
                reward=reward,
                next_obs=next_obs,
                terminal=info["terminated"],
            )
            valid = alive & ~info.get("rally", jnp.zeros((), bool))
            extra = {
                "state": state,
                "next_state": env_state,
                "alive": alive,
                "done": done,
                "info": info,
            }
            carry = (env_state, next_obs, info["neighbors"], info["neighbor_mask"], alive & ~done)
            return carry, (transition, valid, alive, extra if record else None)

        init = (env_state, obs, neighbors, mask, jnp.ones((), bool))
        keys = jax.random.split(k_steps, env.max_steps)
        _, (traj, valid, alive, extra) = jax.lax.scan(step, init, keys)
        returns = jnp.sum(traj.reward * alive[:, None], axis=0)
        if record:
            return traj, valid, jnp.mean(returns), extra
        return traj, valid, jnp.mean(returns)

    def evaluate(self, agent_state, key: jax.Array) -> jax.Array:
        """The paper's "test" reward: mean over `eval_episodes` greedy episodes (no ε)."""
        keys = jax.random.split(key, self.config.eval_episodes)
        rewards = jax.vmap(lambda k: self.rollout(agent_state, k, 0.0, True)[2])(keys)
        return jnp.mean(rewards)

    # UPDATE
    def learn(self, agent_state, buffer: ReplayBuffer, key: jax.Array):
        """`epoch` gradient steps, each on `batch_size` transitions sampled uniformly.

        The batches are drawn first (the same draws as sampling before each step), so that with
        `seed_axis = "map"` only the updates, not the buffer, go through the per-seed loop."""
        keys = jax.vmap(jax.random.split)(jax.random.split(key, self.config.epoch))
        batches = jax.vmap(lambda k: sample(buffer, k, self.config.batch_size))(keys[:, 0])
        agent_state, losses = self._updates(agent_state, batches, keys[:, 1])
        return agent_state, jax.tree.map(jnp.mean, losses)

    def _scan_updates(self, agent_state, batches: Transition, keys: jax.Array):
        def one(agent_state, batch_key):
            return self.agent.update(agent_state, *batch_key)

        return jax.lax.scan(one, agent_state, (batches, keys))

    def episode(self, seed: SeedState, episode: jax.Array):
        """One training episode of one seed; `episode` must be shared (unbatched) across seeds."""
        c = self.config
        key, k_collect, k_learn, k_eval = jax.random.split(seed.key, 4)
        eps = epsilon_schedule(c, episode)
        nan = jnp.full((), jnp.nan, jnp.float32)  # metrics are logged as float32, even under x64
        nan_losses = {k: nan for k in METRIC_KEYS[3:]}
        if c.learns:  # COLLECT, then UPDATE past warm-up
            traj, valid, train_reward = self.rollout(seed.agent, k_collect, eps, False)
            buffer = add(seed.buffer, traj, valid)
            agent, losses = jax.lax.cond(
                episode >= c.warmup_episodes,
                lambda: self.learn(seed.agent, buffer, k_learn),
                lambda: (seed.agent, nan_losses),
            )
        else:  # a fixed controller has nothing to learn: only its evaluations are run
            buffer, agent, losses, train_reward = seed.buffer, seed.agent, nan_losses, nan
        is_eval = ((episode + 1) % c.eval_every == 0) | (episode == c.episodes - 1)
        test_reward = jax.lax.cond(
            is_eval,
            lambda: self.evaluate(agent, k_eval).astype(jnp.float32),
            lambda: nan,
        )
        metrics = {
            "train_reward": train_reward.astype(jnp.float32),
            "test_reward": test_reward.astype(jnp.float32),
            "epsilon": eps,
            **losses,
        }
        return SeedState(agent=agent, buffer=buffer, key=key), metrics

    @partial(jax.jit, static_argnums=(0, 2), donate_argnums=1)
    def train_chunk(self, state: RunnerState, num_episodes: int):
        """Scan `num_episodes` episodes of every seed -> (state, metrics f[num_episodes, seeds])."""

        def body(carry, _):
            seeds, episode = carry
            seeds, metrics = jax.vmap(self.episode, in_axes=(0, None))(seeds, episode)
            return (seeds, episode + 1), metrics

        (seeds, episode), metrics = jax.lax.scan(
            body, (state.seeds, state.episode), None, length=num_episodes
        )
        return RunnerState(seeds=seeds, episode=episode), metrics


def make_train(env, config: TrainConfig):
    """A pure `train(key) -> (SeedState, metrics f[episodes])` running the whole schedule of one
    seed in one program; vmap it over keys for several seeds."""
    trainer = Trainer(config, env)

    def train(key: jax.Array):
        def body(carry, _):
            seed, episode = carry
            seed, metrics = trainer.episode(seed, episode)
            return (seed, episode + 1), metrics

        init = (trainer.init_seed(key), jnp.zeros((), jnp.int32))
        (seed, _), metrics = jax.lax.scan(body, init, None, length=config.episodes)
        return seed, metrics

    return train
