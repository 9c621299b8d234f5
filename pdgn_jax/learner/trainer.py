"""The collect → replay → update loop, compiled end to end (Algorithm 1).

One training episode per seed = COLLECT a whole episode with `lax.scan`, ADD it to the seed's ring
buffer, UPDATE `epoch` times once past warm-up, EVALUATE greedily every `eval_every` episodes
(update_schedule "episode"); or, with "step" (Bester et al.), one while loop of act, add, update
per env step until the episode's true end (step_schedule.py). A chunk scans many episodes; seeds
are a `vmap` axis. The episode counter is shared by all seeds and
kept outside the vmapped state, so the warm-up and evaluation predicates stay real `lax.cond`s
instead of becoming selects that run both branches for every seed. The "step" schedule's chunk
is instead one loop over env steps with all seeds in lock step, each seed's episodes counted on
its own between shared evaluation points (step_chunk.py): the same numbers per seed.

    trainer = Trainer(config)
    state = trainer.init([0, 1, 2, 3, 4])
    state, metrics = trainer.train_chunk(state, 20)   # metrics: f[20, seeds] per key

    train = make_train(env, config)                   # or: one pure function of a key
    final, metrics = jax.jit(jax.vmap(train))(keys)
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from functools import cached_property, partial
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from envs_jax.core import float_dtype
from pdgn_jax.config import TrainConfig, make_env
from pdgn_jax.learner.hparams import bind, lane_values, switched_on, traced_names
from pdgn_jax.learner.registry import make_agent
from pdgn_jax.learner.replay import ReplayBuffer, Transition, add, buffer_bytes, init_buffer, sample
from pdgn_jax.learner.schedules import epsilon as epsilon_schedule
from pdgn_jax.learner.step_chunk import LockStep
from pdgn_jax.learner.step_schedule import LOSS_KEYS, episode_losses, run_episode

# The per-episode rows of metrics.jsonl (docs/run-format.md). A chunk's metrics also hold
# "gradient_steps" (f32: this episode's updates), which the runner reads but does not write.
METRIC_KEYS = ("train_reward", "test_reward", "test_success", "epsilon", *LOSS_KEYS)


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
    # {name: f[num_seeds]}: each lane's traced settings (hparams.py). Config, not state: a
    # checkpoint leaves them out and a restore takes them from the template.
    hparams: dict = struct.field(default_factory=dict)


class Trainer:
    def __init__(self, config: TrainConfig, env=None):
        config.validate()
        self.config = config
        self.env = env if env is not None else make_env(config)
        self.agent = make_agent(config, self.env)
        # Under the seeds' vmap, "map" runs the updates seed after seed (lax.map in the same
        # program, via sequential_vmap): XLA:CPU runs one seed's 2-D matmuls faster than
        # per-seed batched ones (config.seed_axis).
        updates, step_episode = self._scan_updates, self._step_episode
        mapped = config.seed_axis_for(jax.default_backend()) == "map"
        # the "step" schedule's chunks run every seed in lock step (step_chunk.py)
        self._lockstep = (
            LockStep(self, mapped) if config.learns and config.update_schedule == "step" else None
        )
        if mapped:
            updates = jax.custom_batching.sequential_vmap(updates)
            # `episode` (make_train's, and the per-episode chunk's) of the "step" schedule: the
            # whole episode seed by seed, so its while loop and update cond are real branches
            step_episode = jax.custom_batching.sequential_vmap(step_episode)
        self._updates, self._step_episode_fn = updates, step_episode

    # Trainers with equal configs share compiled chunks (jit keys on the static `self`).
    def _key(self):
        return (self.config, type(self.env), self.env.config)

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, Trainer) and self._key() == other._key()

    # SHAPES
    @cached_property
    def emits_success(self) -> bool:
        """Whether the env's step info has `success` (optional, SPEC §3): traced once, not run."""

        def one_step(key):
            _, state = self.env.reset(key)
            return self.env.step(key, state, self.env.sample_action(key))[4]

        return "success" in jax.eval_shape(one_step, jax.random.PRNGKey(0))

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
        return buffer_bytes(
            self.example_transition(), self.buffer_capacity, self.config.replay_min_run
        )

    def init_seed(self, key: jax.Array) -> SeedState:
        """Independent streams per seed: init and the run's stream are split from the seed key."""
        k_init, k_run = jax.random.split(key)
        example, min_run = self.example_transition(), self.config.replay_min_run
        buffer = init_buffer(example, self.buffer_capacity, min_run)
        return SeedState(agent=self.agent.init(k_init), buffer=buffer, key=k_run)

    def init(self, seeds: Sequence[int], configs: Sequence[TrainConfig] | None = None):
        """The runner state of every seed (a lane each). `configs` (one per lane, default this
        trainer's config for all) supplies each lane's traced settings: a sweep's points share
        one program when they differ only in those (hparams.structure)."""
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        configs = [self.config] * len(seeds) if configs is None else list(configs)
        if len(configs) != len(seeds):
            raise ValueError(f"{len(configs)} configs for {len(seeds)} seeds")
        return RunnerState(
            seeds=self._init_seeds(keys),
            episode=jnp.zeros((), jnp.int32),
            hparams=lane_values(configs, traced_names(self.config)),
        )

    def bound(self, hparams: dict) -> Trainer:
        """This trainer with one lane's traced settings (inside the program: tracers) in its
        config and its agent; the static parts (shapes, structure) are this trainer's."""
        if not hparams:
            return self
        clone = copy.copy(self)
        clone.config = bind(self.config, hparams)
        clone.agent = make_agent(clone.config, self.env)
        return clone

    @partial(jax.jit, static_argnums=0)
    def _init_seeds(self, keys: jax.Array) -> SeedState:
        return jax.vmap(self.init_seed)(keys)

    # COLLECT
    def act_exploring(self, agent_state, obs, neighbors, mask, env_state, key, epsilon):
        """A non-greedy act -> (action, action id, agent state): agents whose exploration has
        state (Bester's OU noise: `explore`) advance it, the others keep theirs."""
        if hasattr(self.agent, "explore"):
            return self.agent.explore(agent_state, obs, neighbors, mask, env_state, key, epsilon)
        action, action_id = self.agent.act(
            agent_state, obs, neighbors, mask, env_state, key, epsilon, False
        )
        return action, action_id, agent_state

    def stored_reward(self, reward: jax.Array) -> jax.Array:
        """What the replay learns from: reward × reward_scale (Goal: 1/50); logged rewards are
        the env's own."""
        scale = self.config.reward_scale
        return reward * jnp.asarray(scale, reward.dtype) if switched_on(scale, 1.0) else reward

    def rollout(self, agent_state, key: jax.Array, epsilon, greedy: bool, record: bool = False):
        """One episode of `max_steps` steps; o′ is the observation the step returned, before any
        reset. A step is `valid` (a transition to learn from) if it came before a true
        termination (fixed shapes) and was the agents' own: an env that drives some steps itself
        (engagement's mission rally, `info["rally"]`) ignored the action there, so those steps are
        not valid, though their rewards count in the episode reward.

        -> (transitions with leading [T], valid bool[T], episode reward = mean over agents of the
        undiscounted return of the steps before a termination); with `record`, also a dict of the
        env states before and after each step, `alive` (bool[T], the steps before a
        termination), `done`, the env's `info` and its `reward` (leading [T]), for rendering
        (the transitions hold reward × reward_scale, what the replay learns from).
        """
        out = self._rollout(agent_state, key, epsilon, greedy, record)
        if record:
            return out["traj"], out["valid"], out["reward"], out["extra"]
        return out["traj"], out["valid"], out["reward"]

    def _rollout(self, agent_state, key, epsilon, greedy: bool, record: bool = False) -> dict:
        """`rollout`'s results by name, plus `success` (bool: info["success"] on a step before
        a termination; None for an env that never sets it) and `agent` (the agent state after
        the episode: an exploring agent with state carries it through the steps)."""
        env = self.env
        carries = not greedy and hasattr(self.agent, "explore")
        k_reset, k_steps = jax.random.split(key)
        obs, env_state = env.reset(k_reset)
        neighbors, mask = env.graph(env_state)

        def step(carry, k):
            state, obs, neighbors, mask, alive, agent = carry
            k_act, k_env = jax.random.split(k)
            if carries:
                action, action_id, agent = self.act_exploring(
                    agent, obs, neighbors, mask, state, k_act, epsilon
                )
            else:  # no agent in the carry (None): the program of the agents without state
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
                reward=self.stored_reward(reward),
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
                "reward": reward,  # the env's, whatever the replay stores
            }
            success = info["success"] & alive if self.emits_success else None
            carry = (
                env_state,
                next_obs,
                info["neighbors"],
                info["neighbor_mask"],
                alive & ~done,
                agent,
            )
            # the env's reward when the replay stores a scaled one; else traj.reward is it
            paid = reward if switched_on(self.config.reward_scale, 1.0) else None
            return carry, (transition, valid, alive, extra if record else None, paid, success)

        init = (
            env_state,
            obs,
            neighbors,
            mask,
            jnp.ones((), bool),
            agent_state if carries else None,
        )
        keys = jax.random.split(k_steps, env.max_steps)
        end, (traj, valid, alive, extra, paid, success) = jax.lax.scan(step, init, keys)
        # the env's rewards, not the stored (scaled) ones
        reward = traj.reward if paid is None else paid
        returns = jnp.sum(reward * alive[:, None], axis=0)
        return {
            "traj": traj,
            "valid": valid,
            "reward": jnp.mean(returns),
            "extra": extra,
            "success": None if success is None else jnp.any(success),
            "agent": end[-1] if carries else agent_state,
        }

    def evaluate(self, agent_state, key: jax.Array, episodes: int | None = None):
        """The paper's "test" reward: mean over `eval_episodes` (or `episodes`) greedy episodes
        (no ε, no noise) -> (test reward, test success: the fraction of those episodes with an
        `info["success"]`, NaN for an env that never sets it). The "step" schedule's
        evaluation episodes end at their true end too (while loops)."""
        keys = jax.random.split(key, episodes or self.config.eval_episodes)
        if self.config.update_schedule == "step":

            def one(k):
                end = run_episode(self, agent_state, k, 0.0, True)
                return jnp.mean(end.returns), end.success

        else:

            def one(k):
                out = self._rollout(agent_state, k, 0.0, True)
                return out["reward"], out["success"]

        rewards, success = jax.vmap(one)(keys)
        if not self.emits_success:
            return jnp.mean(rewards), jnp.full((), jnp.nan, jnp.float32)
        return jnp.mean(rewards), jnp.mean(success.astype(jnp.float32))

    # UPDATE
    def learn(self, agent_state, buffer: ReplayBuffer, key: jax.Array, hparams=None):
        """`epoch` gradient steps, each on `batch_size` transitions sampled uniformly.

        The batches are drawn first (the same draws as sampling before each step), so that with
        `seed_axis = "map"` only the updates, not the buffer, go through the per-seed loop."""
        hparams = hparams or {}
        keys = jax.vmap(jax.random.split)(jax.random.split(key, self.config.epoch))
        c = self.bound(hparams).config  # the lane's γ (n-step returns)
        batches = jax.vmap(lambda k: sample(buffer, k, c.batch_size, c.n_step, c.gamma))(keys[:, 0])
        agent_state, losses = self._updates(agent_state, batches, keys[:, 1], hparams)
        return agent_state, jax.tree.map(jnp.mean, losses)

    def _scan_updates(self, agent_state, batches: Transition, keys: jax.Array, hparams: dict):
        # the lane's settings are an argument, not a closure: sequential_vmap maps its arguments
        agent = self.bound(hparams).agent

        def one(agent_state, batch_key):
            return agent.update(agent_state, *batch_key)

        return jax.lax.scan(one, agent_state, (batches, keys))

    def _step_episode(self, agent_state, buffer, key, epsilon, learn, hparams: dict):
        """One "step"-schedule training episode of one seed -> (agent, buffer, train reward,
        mean losses, gradient steps); mapped seed by seed under seed_axis="map"."""
        end = run_episode(self.bound(hparams), agent_state, key, epsilon, False, buffer, learn)
        return end.agent, end.buffer, jnp.mean(end.returns), episode_losses(end), end.updates

    def _evaluation(self, agent, key, episode):
        """(test reward, test success) f32; the last episode's evaluation runs
        `final_eval_episodes` episodes (a second static shape, chosen by the shared counter)."""
        c = self.config

        def run(episodes):
            return lambda: tuple(x.astype(jnp.float32) for x in self.evaluate(agent, key, episodes))

        if c.final_evaluations == c.eval_episodes:
            return run(c.eval_episodes)()
        return jax.lax.cond(
            episode == c.episodes - 1, run(c.final_evaluations), run(c.eval_episodes)
        )

    def episode(self, seed: SeedState, episode: jax.Array, hparams: dict | None = None):
        """One training episode of one seed; `episode` must be shared (unbatched) across seeds,
        `hparams` are the seed's traced settings (default: the config's, as constants)."""
        hparams = hparams or {}
        bound = self.bound(hparams)
        c = bound.config
        key, k_collect, k_learn, k_eval = jax.random.split(seed.key, 4)
        eps = epsilon_schedule(c, episode)
        nan = jnp.full((), jnp.nan, jnp.float32)  # metrics are logged as float32, even under x64
        nan_losses = {k: nan for k in LOSS_KEYS}
        past_warmup = episode >= c.warmup_episodes
        if c.learns and c.update_schedule == "step":  # COLLECT and UPDATE step by step
            agent, buffer, train_reward, losses, steps = self._step_episode_fn(
                seed.agent, seed.buffer, k_collect, eps, past_warmup, hparams
            )
        elif c.learns:  # COLLECT, then UPDATE past warm-up
            out = bound._rollout(seed.agent, k_collect, eps, False)
            train_reward, collected = out["reward"], out["agent"]
            buffer = add(seed.buffer, out["traj"], out["valid"])
            agent, losses = jax.lax.cond(
                past_warmup,
                lambda: self.learn(collected, buffer, k_learn, hparams),
                lambda: (collected, nan_losses),
            )
            steps = jnp.where(past_warmup, c.epoch, 0)
        else:  # a fixed controller has nothing to learn: only its evaluations are run
            buffer, agent, losses, train_reward = seed.buffer, seed.agent, nan_losses, nan
            steps = jnp.zeros((), jnp.int32)
        is_eval = ((episode + 1) % c.eval_every == 0) | (episode == c.episodes - 1)
        test_reward, test_success = jax.lax.cond(
            is_eval, lambda: bound._evaluation(agent, k_eval, episode), lambda: (nan, nan)
        )
        metrics = {
            "train_reward": train_reward.astype(jnp.float32),
            "test_reward": test_reward,
            "test_success": test_success,
            "epsilon": eps,
            **losses,
            "gradient_steps": steps.astype(jnp.float32),
        }
        return SeedState(agent=agent, buffer=buffer, key=key), metrics

    @partial(jax.jit, static_argnums=(0, 2), donate_argnums=1)
    def train_chunk(self, state: RunnerState, num_episodes: int):
        """`num_episodes` episodes of every seed -> (state, metrics f[num_episodes, seeds]): a
        scan over episodes of the vmapped seeds, or for the "step" schedule one lock-step loop
        over env steps (step_chunk.py)."""
        if self._lockstep is not None:
            return self._lockstep.train_chunk(state, num_episodes)
        return self.episodes_chunk(state, num_episodes)

    def episodes_chunk(self, state: RunnerState, num_episodes: int):
        """The scan over episodes, each seed's `episode` vmapped (the "step" schedule's chunk
        before the lock step: its reference in tests/test_step_chunk.py)."""

        def body(carry, _):
            seeds, episode = carry
            seeds, metrics = jax.vmap(self.episode, in_axes=(0, None, 0))(
                seeds, episode, state.hparams
            )
            return (seeds, episode + 1), metrics

        (seeds, episode), metrics = jax.lax.scan(
            body, (state.seeds, state.episode), None, length=num_episodes
        )
        return state.replace(seeds=seeds, episode=episode), metrics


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
