"""Ring buffer: wrap-around, dropped invalid steps, (o, o′) pairing across episode boundaries."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_jax import HybridAction
from pdgn_jax.config import resolve
from pdgn_jax.replay import Transition, add, init_buffer, sample
from pdgn_jax.trainer import Trainer

N, D = 2, 3


def transitions(values, terminal=False):
    """T transitions whose obs are filled with `values[t]` and next_obs with values[t] + 0.5."""
    v = jnp.asarray(values, jnp.float32)
    t = v.shape[0]
    return Transition(
        obs=jnp.broadcast_to(v[:, None, None], (t, N, D)),
        action=jnp.zeros((t, N), jnp.int32),
        kind=jnp.zeros((t, N), jnp.int32),
        param=jnp.zeros((t, N, 2)),
        neighbors=jnp.zeros((t, N, 1), jnp.int32),
        neighbor_mask=jnp.zeros((t, N, 1), bool),
        reward=jnp.broadcast_to(v[:, None], (t, N)),
        next_obs=jnp.broadcast_to(v[:, None, None] + 0.5, (t, N, D)),
        terminal=jnp.full((t,), terminal),
    )


def stored(buffer):
    return np.asarray(buffer.data.obs[:, 0, 0])


def test_add_wraps_around_and_keeps_pairs_together():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 5)
    buffer = add(buffer, transitions([1, 2, 3]), jnp.ones(3, bool))
    assert int(buffer.size) == 3 and int(buffer.position) == 3
    buffer = add(buffer, transitions([4, 5, 6]), jnp.ones(3, bool))
    np.testing.assert_array_equal(stored(buffer), [6, 2, 3, 4, 5])  # 6 overwrote the oldest
    assert int(buffer.size) == 5 and int(buffer.position) == 1
    np.testing.assert_array_equal(np.asarray(buffer.data.next_obs[:, 0, 0]), stored(buffer) + 0.5)
    np.testing.assert_array_equal(np.asarray(buffer.data.reward[:, 1]), stored(buffer))


def test_add_drops_invalid_steps_and_keeps_the_newest_when_overfull():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 4)
    buffer = add(buffer, transitions([1, 2, 3, 4, 5]), jnp.array([1, 1, 0, 1, 0], bool))
    np.testing.assert_array_equal(stored(buffer)[:3], [1, 2, 4])
    assert int(buffer.size) == 3
    buffer = add(buffer, transitions([10, 11, 12, 13, 14, 15]), jnp.ones(6, bool))
    assert sorted(stored(buffer)) == [12, 13, 14, 15]  # more than capacity: the last 4 win


def test_sample_is_uniform_over_filled_slots():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 8)
    buffer = add(buffer, transitions([1, 2, 3]), jnp.ones(3, bool))
    batch = sample(buffer, jax.random.PRNGKey(0), 3000)
    values, counts = np.unique(np.asarray(batch.obs[:, 0, 0]), return_counts=True)
    np.testing.assert_array_equal(values, [1, 2, 3])  # never the empty slots
    assert np.all(np.abs(counts / 3000 - 1 / 3) < 0.04)


@pytest.fixture(scope="module")
def trainer():
    return Trainer(resolve("spread", "pdgn", "smoke"))


def test_rollout_pairs_each_obs_with_the_next_and_keeps_the_pre_reset_last(trainer):
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    traj, valid, _ = jax.jit(lambda k: trainer.rollout(agent, k, 1.0, False))(jax.random.PRNGKey(1))
    assert bool(valid.all())
    np.testing.assert_array_equal(traj.next_obs[:-1], traj.obs[1:])
    # replay the episode by hand: each step stores the graph C_t of its own o_t (the reset's, then
    # each step's), the last o′ is the true final observation, and no step is a true termination
    # (spread only hits its time limit)
    env = trainer.env
    k_reset, k_steps = jax.random.split(jax.random.PRNGKey(1))
    obs, state = env.reset(k_reset)
    np.testing.assert_array_equal(obs, traj.obs[0])
    graph = env.graph(state)
    keys = jax.random.split(k_steps, env.max_steps)
    for t in range(env.max_steps):
        np.testing.assert_array_equal(graph[0], traj.neighbors[t])
        np.testing.assert_array_equal(graph[1], traj.neighbor_mask[t])
        k_env = jax.random.split(keys[t])[1]
        obs, state, _, done, info = env.step(
            k_env, state, HybridAction(kind=traj.kind[t], param=traj.param[t])
        )
        np.testing.assert_allclose(obs, traj.next_obs[t], rtol=1e-6, atol=1e-6)
        graph = (info["neighbors"], info["neighbor_mask"])
    assert bool(done) and not bool(traj.terminal.any())
    # the graph does change along the episode, so storing the wrong step's graph would show
    assert not np.array_equal(traj.neighbors[0], traj.neighbors[-1])


def test_episode_boundary_in_the_buffer(trainer):
    """The last transition of one episode keeps its own o′, not the next episode's o_0."""
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    run = jax.jit(lambda k: trainer.rollout(agent, k, 1.0, False))
    first, v1, _ = run(jax.random.PRNGKey(2))
    second, v2, _ = run(jax.random.PRNGKey(3))
    buffer = init_buffer(jax.tree.map(lambda x: x[0], first), 40)
    buffer = add(add(buffer, first, v1), second, v2)
    t = trainer.env.max_steps
    np.testing.assert_array_equal(buffer.data.next_obs[t - 1], first.next_obs[-1])
    np.testing.assert_array_equal(buffer.data.obs[t], second.obs[0])
    assert not np.array_equal(buffer.data.next_obs[t - 1], buffer.data.obs[t])
    # wrapped: the second episode's steps 15..24 went to slots 0..9
    np.testing.assert_array_equal(buffer.data.obs[: 2 * t - 40], second.obs[40 - t :])
