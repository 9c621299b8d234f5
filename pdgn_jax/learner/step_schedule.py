"""The "step" update schedule (Bester et al. 2019): one gradient step after every env step once
the replay holds max(warmup_transitions, batch_size) transitions, and an episode that ends at its
true end.

Platform's and Goal's episodes are a few macro-steps long but may last max_steps = 100–200: a
fixed max_steps scan with an update inside every step would spend ~20× the compute on steps
that never happen. So the episode is a `lax.while_loop` over steps until `done` (bounded by
max_steps): act, env step, add the one transition to the replay (`collect`), update if past the
threshold (`gradient_step`, `tally`). That is one seed's episode (`run_episode`: `make_train`,
`Trainer.episode`); a training chunk of many seeds runs the same pieces for every seed in one
loop over env steps instead (step_chunk.py), so that seeds never wait for each other's episodes.

The same loop, greedy and without a replay, is the evaluation episode of this schedule.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from envs_jax.core import float_dtype
from pdgn_jax.learner.replay import ReplayBuffer, Transition, add, sample

LOSS_KEYS = ("critic_loss", "actor_loss", "trr_loss")


@struct.dataclass
class LoopState:
    """What one step of the episode loop carries (one seed)."""

    t: jax.Array  # i32, steps taken
    done: jax.Array  # bool, the env said the episode ended (termination or its time limit)
    env_state: Any
    obs: jax.Array  # f[N, obs_dim]
    neighbors: jax.Array  # i32[N, Kn], the graph of obs
    mask: jax.Array  # bool[N, Kn]
    agent: Any  # params, optimiser states, OU noise: updated inside the episode
    buffer: ReplayBuffer | None  # None: an evaluation episode stores nothing
    key: jax.Array
    returns: jax.Array  # f[N], undiscounted rewards so far (as the env paid them, unscaled)
    success: jax.Array  # bool, info["success"] was set on some step
    loss_sums: dict  # f32 per loss key, summed over this episode's gradient steps
    updates: jax.Array  # i32, gradient steps in this episode


def begin(trainer, agent, key, buffer=None) -> LoopState:
    """An episode's first LoopState: env.reset from `key`'s first half, its loop key the second."""
    env = trainer.env
    k_reset, k_loop = jax.random.split(key)
    obs, env_state = env.reset(k_reset)
    neighbors, mask = env.graph(env_state)
    f32 = jnp.float32
    return LoopState(
        t=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        env_state=env_state,
        obs=obs,
        neighbors=neighbors,
        mask=mask,
        agent=agent,
        buffer=buffer,
        key=k_loop,
        returns=jnp.zeros((env.num_agents,), float_dtype()),
        success=jnp.zeros((), bool),
        loss_sums={k: jnp.zeros((), f32) for k in LOSS_KEYS},
        updates=jnp.zeros((), jnp.int32),
    )


def collect(trainer, s: LoopState, epsilon, greedy: bool, store=True):
    """COLLECT one env step of one seed -> (state after it, (k_sample, k_update), valid).

    With a buffer the transition is added (reward × reward_scale, as theirs scales what it
    learns from) where it is valid and `store` (a bool: the lock-step chunk's lane is active);
    an engagement rally step (`info["rally"]`: the action had no effect) is not valid. The
    gradient step, if any, is `gradient_step`'s; `tally` counts it."""
    env, agent_impl = trainer.env, trainer.agent
    key, k_act, k_env, k_sample, k_update = jax.random.split(s.key, 5)
    agent = s.agent
    if greedy:
        action, action_id = agent_impl.act(
            agent, s.obs, s.neighbors, s.mask, s.env_state, k_act, 0.0, True
        )
    else:
        action, action_id, agent = trainer.act_exploring(
            agent, s.obs, s.neighbors, s.mask, s.env_state, k_act, epsilon
        )
    next_obs, env_state, reward, done, info = env.step(k_env, s.env_state, action)
    success = s.success | info.get("success", jnp.zeros((), bool))
    buffer = s.buffer
    valid = ~info.get("rally", jnp.zeros((), bool))
    if buffer is not None:
        transition = Transition(
            obs=s.obs,
            action=action_id,
            kind=action.kind,
            param=action.param,
            neighbors=s.neighbors,
            neighbor_mask=s.mask,
            reward=trainer.stored_reward(reward),
            next_obs=next_obs,
            terminal=info["terminated"],
        )
        stored = valid if store is True else valid & store
        buffer = add(buffer, jax.tree.map(lambda x: x[None], transition), stored[None])
    after = s.replace(
        t=s.t + 1,
        done=done,
        env_state=env_state,
        obs=next_obs,
        neighbors=info["neighbors"],
        mask=info["neighbor_mask"],
        agent=agent,
        buffer=buffer,
        key=key,
        returns=s.returns + reward,
        success=success,
    )
    return after, (k_sample, k_update), valid


def threshold(config) -> int:
    """Transitions the replay holds before the first gradient step (theirs: _step >= both)."""
    return max(config.warmup_transitions, config.batch_size)


def gradient_step(trainer, agent, buffer, keys, ready):
    """UPDATE: one gradient step on a uniform batch where `ready` -> (agent, losses; NaN
    where not). A real branch for one seed (the lock-step chunk maps or selects over seeds)."""
    k_sample, k_update = keys
    c, agent_impl = trainer.config, trainer.agent
    return jax.lax.cond(
        ready,
        lambda: agent_impl.update(
            agent, sample(buffer, k_sample, c.batch_size, c.n_step, c.gamma), k_update
        ),
        lambda: (agent, {k: jnp.full((), jnp.nan, jnp.float32) for k in LOSS_KEYS}),
    )


def tally(s: LoopState, agent, ready, losses) -> LoopState:
    """The episode's loss sums and gradient-step count after one step's `gradient_step`."""
    loss_sums = {k: jnp.where(ready, s.loss_sums[k] + losses[k], s.loss_sums[k]) for k in LOSS_KEYS}
    return s.replace(agent=agent, loss_sums=loss_sums, updates=s.updates + ready.astype(jnp.int32))


def run_episode(trainer, agent, key, epsilon, greedy: bool, buffer=None, learn=None) -> LoopState:
    """One episode of one seed from env.reset to its true end (at most max_steps steps).

    greedy: the evaluation policy (no ε, no noise). With a `buffer`, every valid transition is
    added and, where `learn` (a bool: past warmup_episodes) holds and the replay is full
    enough, one gradient step follows on a uniform batch; an engagement rally step is neither
    stored nor learned from, as in the episode schedule.
    """
    env = trainer.env

    def body(s: LoopState) -> LoopState:
        s, keys, valid = collect(trainer, s, epsilon, greedy)
        if s.buffer is None:
            return s
        ready = learn & valid & (s.buffer.size >= threshold(trainer.config))
        agent, losses = gradient_step(trainer, s.agent, s.buffer, keys, ready)
        return tally(s, agent, ready, losses)

    init = begin(trainer, agent, key, buffer)
    return jax.lax.while_loop(lambda s: (s.t < env.max_steps) & ~s.done, body, init)


def episode_losses(end: LoopState) -> dict:
    """Mean over the episode's gradient steps of each loss; NaN where it had none."""
    n = end.updates.astype(jnp.float32)
    return {
        k: jnp.where(end.updates > 0, v / jnp.maximum(n, 1.0), jnp.nan)
        for k, v in end.loss_sums.items()
    }
