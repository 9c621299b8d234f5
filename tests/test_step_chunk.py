"""The "step" schedule's lock-step chunk (pdgn_jax/learner/step_chunk.py): every seed's numbers
bitwise those of the per-episode chunk it replaced (each seed's episodes one at a time, Trainer's
`episodes_chunk`), across chunks and evaluation segments, and independent of the other seeds."""

import dataclasses

import jax
import numpy as np
import pytest
from bester_helpers import Countdown, bester_config

from pdgn_jax.learner.step_chunk import is_eval, segment_end
from pdgn_jax.learner.trainer import Trainer

# two chunks of 6 episodes (one program); evaluations after episodes 4, 9 and 11 (the last): the
# first chunk has two segments (0-4, 5), the second two (6-9, 10-11)
# the first 2 episodes only collect (warmup_episodes); the lanes differ in a traced step size too,
# as a sweep's points do (hparams.py)
CONFIG = dict(
    reward_scale=0.5,
    episodes=12,
    chunk_episodes=6,
    eval_every=5,
    batch_size=4,
    warmup_episodes=2,
)
CHUNKS = (6, 6)
LR_CRITIC = {0: 1e-3, 1: 3e-3, 2: 1e-2}  # per seed


def train(trainer, seeds, chunk, chunks=CHUNKS):
    configs = [dataclasses.replace(trainer.config, lr_critic=LR_CRITIC[s]) for s in seeds]
    state, out = trainer.init(list(seeds), configs), []
    for n in chunks:
        state, metrics = chunk(state, n)
        out.append(jax.device_get(metrics))
    metrics = {k: np.concatenate([m[k] for m in out]) for k in out[0]}
    return jax.device_get(state), metrics


def assert_same_bits(a, b):
    (state_a, metrics_a), (state_b, metrics_b) = a, b
    assert metrics_a.keys() == metrics_b.keys()
    for key in metrics_a:
        np.testing.assert_array_equal(metrics_a[key], metrics_b[key], err_msg=key)
    for x, y in zip(jax.tree.leaves(state_a), jax.tree.leaves(state_b), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.fixture(scope="module")
def trainer():
    return Trainer(bester_config(**CONFIG), Countdown())


@pytest.fixture(scope="module")
def lockstep(trainer):
    return train(trainer, (0, 1, 2), trainer.train_chunk)


def test_the_lock_step_gives_the_per_episode_chunks_bits(trainer, lockstep):
    per_episode = jax.jit(trainer.episodes_chunk, static_argnums=1)
    assert_same_bits(lockstep, train(trainer, (0, 1, 2), per_episode))
    state, metrics = lockstep
    # the seeds' episodes differ in length (so lanes idled while others finished) ...
    assert len({tuple(col) for col in metrics["train_reward"].T}) == 3
    # ... every evaluation episode has its test reward, no other; no gradient step in warm-up
    tested = np.isfinite(metrics["test_reward"]).all(axis=1)
    np.testing.assert_array_equal(np.flatnonzero(tested), [4, 9, 11])
    assert (metrics["gradient_steps"][:2] == 0).all() and (metrics["gradient_steps"][2:] > 0).any()
    assert int(state.episode) == 12


def test_a_seed_gets_the_same_bits_alone_as_beside_others(trainer, lockstep):
    """Seed 1 beside copies of itself (in the first lane, where it was the second; the same
    program, no compile) against seed 1 beside seeds 0 and 2, whose episodes end elsewhere."""
    state, metrics = lockstep
    alone_state, alone = train(trainer, (1, 1, 1), trainer.train_chunk)
    for key in metrics:
        np.testing.assert_array_equal(alone[key][:, 0], metrics[key][:, 1], err_msg=key)
    for x, y in zip(jax.tree.leaves(alone_state.seeds), jax.tree.leaves(state.seeds)):
        np.testing.assert_array_equal(x[0], y[1])


def test_the_numbers_do_not_depend_on_where_the_chunks_end(trainer, lockstep):
    """What resuming from a checkpoint (at a chunk's end) relies on: one chunk of 12 episodes
    (segments 0-4, 5-9, 10-11) gives the bits of two of 6 (0-4, 5, 6-9, 10-11)."""
    assert_same_bits(lockstep, train(trainer, (0, 1, 2), trainer.train_chunk, (12,)))


@pytest.mark.slow  # two more compiles of the whole schedule
def test_seed_axis_vmap_gives_its_per_episode_chunks_bits():
    trainer = Trainer(bester_config(**CONFIG, seed_axis="vmap"), Countdown())
    per_episode = jax.jit(trainer.episodes_chunk, static_argnums=1)
    assert_same_bits(
        train(trainer, (0, 1, 2), trainer.train_chunk), train(trainer, (0, 1, 2), per_episode)
    )


def test_segments_end_after_each_evaluation_episode_and_at_the_chunk_end():
    config = dataclasses.replace(bester_config(), episodes=12, eval_every=5)
    ends = {start: int(segment_end(config, start, 100)) for start in (0, 4, 5, 9, 10, 11)}
    assert ends == {0: 5, 4: 5, 5: 10, 9: 10, 10: 12, 11: 12}  # 12: the run's last episode
    assert int(segment_end(config, 0, 3)) == 3  # a chunk's end comes first
    assert int(segment_end(config, 12, 100)) == 15  # past the run: every eval_every
    assert [e for e in range(15) if is_eval(config, e)] == [4, 9, 11, 14]
