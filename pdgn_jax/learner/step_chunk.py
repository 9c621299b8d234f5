"""The "step" schedule's chunk with every seed in lock step: one loop over env steps, not one
loop per episode per seed.

Each seed runs exactly the episodes of the chunk, in order, with the keys, updates and
evaluations that `run_episode` gives it one episode at a time (step_schedule.py; `make_train`
still runs that, one seed), so a seed's numbers do not depend on how many seeds share the
program. What changes is how the seeds share it: every loop step is one env step of every seed
(vmapped: act, env step, replay add), then one gradient step of every seed whose replay is
ready, then each seed whose episode just ended writes its metrics row and, if its budget of the
segment is not spent, resets into its next episode on the next step. A seed never waits for the
others' episode ends; a seed that has spent its budget idles (its steps are masked: nothing is
stored, learnt or carried) until the slowest seed catches up.

Evaluations need every seed's agent at the same episode, so a chunk runs in *segments* that end
after each evaluation episode ((e + 1) % eval_every == 0, and the run's last): all seeds start a
segment at the same episode (a shared counter), the lock-step loop runs until each has finished
the segment's episodes, then one evaluation of every seed follows under a `lax.cond` on that
shared counter. The cost of the sync is the idle tail of each segment (the sum of a few hundred
episode lengths differs little between seeds).

Why (docs/benchmarks/step_schedule_profile.md): before, `seed_axis = "map"` ran each seed's whole
episode loop in turn (the replay and agent state sliced out of the stacked seeds and written back
every episode, each seed's few-step episode with its own loop overheads), and `"vmap"` ran each
episode until the longest seed's end. Here the env steps, acts and replay adds of all seeds are
one vmapped step; the gradient step is `seed_axis`'s: "vmap", one batched update under a
`lax.cond` on "any seed ready" (a shared scalar, a real branch) whose result each seed takes
where it was ready; "map", each seed's update in turn with its own real `cond`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from pdgn_jax.learner.schedules import epsilon as epsilon_schedule
from pdgn_jax.learner.step_schedule import (
    LOSS_KEYS,
    LoopState,
    begin,
    collect,
    episode_losses,
    gradient_step,
    tally,
    threshold,
)

ROW_KEYS = ("train_reward", "epsilon", *LOSS_KEYS, "gradient_steps")


@struct.dataclass
class Lane:
    """One seed in the lock-step loop (inside the chunk, every leaf has a leading [seeds] axis).
    The seeds' replays travel beside the lanes (never selected: a select would copy them)."""

    loop: LoopState  # the current episode (buffer None); its agent is the seed's, carried over
    key: jax.Array  # the seed's stream between episodes (SeedState.key)
    episode: jax.Array  # i32, the episode `loop` plays (episodes finished, counted from 0)
    active: jax.Array  # bool: that episode belongs to the segment (else the lane idles)
    epsilon: jax.Array  # f32, ε of this episode
    learn: jax.Array  # bool, this episode is past warmup_episodes
    k_eval: jax.Array  # the key of this episode's evaluation, if it has one


def is_eval(config, episode):
    """Whether a greedy evaluation follows `episode` (the trainer's rule)."""
    return ((episode + 1) % config.eval_every == 0) | (episode == config.episodes - 1)


def segment_end(config, start, stop):
    """One past the first evaluation episode from `start` on, at most `stop`."""
    next_eval = (start // config.eval_every + 1) * config.eval_every
    last = jnp.where(start < config.episodes, config.episodes, next_eval)
    return jnp.minimum(jnp.minimum(next_eval, last), stop)


def _where(pred, new, old):
    """Per lane: `new` where pred bool[lanes] (or a scalar inside a vmap), else `old`."""

    def take(a, b):
        return jnp.where(jnp.reshape(pred, pred.shape + (1,) * (a.ndim - pred.ndim)), a, b)

    return jax.tree.map(take, new, old)


class LockStep:
    """`Trainer.train_chunk` for the "step" schedule of a learning agent (module docstring).
    `mapped`: each seed's gradient step in turn (seed_axis "map"), else all at once."""

    def __init__(self, trainer, mapped: bool):
        self.trainer, self.mapped = trainer, mapped

    # ONE LANE (vmapped over the lanes)
    def _start(self, agent, key, episode, hparams) -> Lane:
        """The lane of `episode`: the trainer's per-episode key split, env.reset, ε, warm-up."""
        bound = self.trainer.bound(hparams)
        key, k_collect, _, k_eval = jax.random.split(key, 4)  # _: k_learn, the episode schedule's
        return Lane(
            loop=begin(bound, agent, k_collect),
            key=key,
            episode=episode,
            active=jnp.ones((), bool),
            epsilon=epsilon_schedule(bound.config, episode),
            learn=episode >= bound.config.warmup_episodes,
            k_eval=k_eval,
        )

    def _collect(self, lane: Lane, buffer, hparams):
        """COLLECT one env step -> (loop, buffer, keys, ready); an idle lane stays as it was."""
        bound = self.trainer.bound(hparams)
        loop, keys, valid = collect(
            bound, lane.loop.replace(buffer=buffer), lane.epsilon, False, lane.active
        )
        buffer = loop.buffer
        loop = _where(lane.active, loop.replace(buffer=None), lane.loop)
        ready = lane.active & lane.learn & valid & (buffer.size >= threshold(bound.config))
        return loop, buffer, keys, ready

    def _update(self, agent, buffer, keys, ready, hparams):
        return gradient_step(self.trainer.bound(hparams), agent, buffer, keys, ready)

    def _finish(self, lane: Lane, rows: dict, first, stop):
        """A lane whose episode just ended writes its metrics row; -> (lane, rows, ended, next
        episode, whether the segment has it)."""
        loop = lane.loop
        ended = lane.active & (loop.done | (loop.t >= self.trainer.env.max_steps))
        row = {
            "train_reward": jnp.mean(loop.returns).astype(jnp.float32),
            "epsilon": lane.epsilon,
            **episode_losses(loop),
            "gradient_steps": loop.updates.astype(jnp.float32),
        }
        num = rows["train_reward"].shape[0]
        at = jnp.where(ended, lane.episode - first, num)  # out of range: dropped
        rows = {k: rows[k].at[at].set(row[k], mode="drop") for k in ROW_KEYS}
        episode = lane.episode + ended.astype(jnp.int32)
        return rows, ended, episode, episode < stop

    # ALL LANES
    def _step(self, lanes: Lane, buffers, rows, first, stop, hp):
        """One env step of every lane, its gradient steps, its episode ends."""
        loop, buffers, keys, ready = jax.vmap(self._collect)(lanes, buffers, hp)
        if self.mapped:  # UPDATE seed by seed, each its own real cond
            update = jax.vmap(jax.custom_batching.sequential_vmap(self._update))
            agent, losses = update(loop.agent, buffers, keys, ready, hp)
        else:  # UPDATE all at once where any is ready; a lane keeps its result where ready

            def skip():
                nan = jnp.full(ready.shape, jnp.nan, jnp.float32)
                return loop.agent, {k: nan for k in LOSS_KEYS}

            agent, losses = jax.lax.cond(
                jnp.any(ready),
                lambda: jax.vmap(self._update)(loop.agent, buffers, keys, ready, hp),
                skip,
            )
        lanes = lanes.replace(loop=jax.vmap(tally)(loop, agent, ready, losses))
        rows, ended, episode, more = jax.vmap(self._finish, in_axes=(0, 0, None, None))(
            lanes, rows, first, stop
        )
        restart = ended & more
        start = jax.vmap(self._start)
        lanes = jax.lax.cond(
            jnp.any(restart),
            lambda: _where(restart, start(lanes.loop.agent, lanes.key, episode, hp), lanes),
            lambda: lanes,
        )
        return lanes.replace(episode=episode, active=lanes.active & ~(ended & ~more)), buffers, rows

    def train_chunk(self, state, num: int):
        """`num` episodes of every seed -> (state, metrics f[num, seeds]), as the trainer's."""
        trainer, c, hp = self.trainer, self.trainer.config, state.hparams
        first = state.episode
        stop_chunk = first + num
        lanes_count = state.seeds.key.shape[0]
        f32 = jnp.float32

        def segment(carry):
            seeds, at, rows, tests = carry
            stop = segment_end(c, at, stop_chunk)
            lanes = jax.vmap(self._start, in_axes=(0, 0, None, 0))(seeds.agent, seeds.key, at, hp)

            def step(inner):
                return self._step(*inner, first, stop, hp)

            lanes, buffers, rows = jax.lax.while_loop(
                lambda inner: jnp.any(inner[0].active), step, (lanes, seeds.buffer, rows)
            )
            seeds = seeds.replace(agent=lanes.loop.agent, buffer=buffers, key=lanes.key)
            # EVALUATE every seed after episode stop - 1 (shared: a real cond), as the trainer
            last = stop - 1

            def evaluate():
                def one(agent, key, hparams):
                    return trainer.bound(hparams)._evaluation(agent, key, last)

                return jax.vmap(one)(seeds.agent, lanes.k_eval, hp)

            nan = jnp.full((lanes_count,), jnp.nan, f32)
            test = jax.lax.cond(is_eval(c, last), evaluate, lambda: (nan, nan))
            tests = tuple(t.at[last - first].set(v) for t, v in zip(tests, test))
            return seeds, stop, rows, tests

        rows = {k: jnp.full((lanes_count, num), jnp.nan, f32) for k in ROW_KEYS}
        tests = tuple(jnp.full((num, lanes_count), jnp.nan, f32) for _ in range(2))
        seeds, _, rows, tests = jax.lax.while_loop(
            lambda carry: carry[1] < stop_chunk, segment, (state.seeds, first, rows, tests)
        )
        metrics = {k: rows[k].T for k in ROW_KEYS}
        metrics["test_reward"], metrics["test_success"] = tests
        return state.replace(seeds=seeds, episode=stop_chunk), metrics
