"""n-step TD targets (config n_step): the replay's n-step returns and bootstrap points, worked by
hand, and the learners' targets that read them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_jax.core import ConfigError
from pdgn_jax.config import resolve
from pdgn_jax.learner.losses import td_target
from pdgn_jax.learner.replay import (
    NStepTransition,
    Transition,
    add,
    bootstrap,
    init_buffer,
    n_step_transitions,
    sample,
)

N, D, GAMMA = 2, 3, 0.5


def episode(start, rewards, terminal_last=False):
    """One episode's steps: o_t = start + t in every entry, o′ = o_{t+1} (so the replay shares
    the frames), reward r_t for both agents, neighbour index t (to see whose graph is read)."""
    t = len(rewards)
    obs = jnp.asarray(start + np.arange(t), jnp.float32)
    terminal = np.zeros(t, bool)
    terminal[-1] = terminal_last
    return Transition(
        obs=jnp.broadcast_to(obs[:, None, None], (t, N, D)),
        action=jnp.zeros((t, N), jnp.int32),
        kind=jnp.zeros((t, N), jnp.int32),
        param=jnp.zeros((t, N, 2)),
        neighbors=jnp.broadcast_to(jnp.arange(t, dtype=jnp.int32)[:, None, None], (t, N, 1)),
        neighbor_mask=jnp.ones((t, N, 1), bool),
        reward=jnp.broadcast_to(jnp.asarray(rewards, jnp.float32)[:, None], (t, N)),
        next_obs=jnp.broadcast_to(obs[:, None, None] + 1.0, (t, N, D)),
        terminal=jnp.asarray(terminal),
    )


def store(capacity, *episodes):
    example = jax.tree.map(lambda x: x[0], episodes[0])
    buffer = init_buffer(example, capacity)
    for e in episodes:
        buffer = add(buffer, e, jnp.ones(e.reward.shape[0], bool))
    return buffer


def read(buffer, n):
    batch = jax.jit(n_step_transitions, static_argnums=2)(
        buffer, jnp.arange(buffer.capacity), n, GAMMA
    )
    return (
        np.asarray(batch.reward[:, 0]),
        np.asarray(batch.terminal),
        np.asarray(batch.discount),
        np.asarray(batch.bootstrap_obs[:, 0, 0]),
        np.asarray(batch.bootstrap_neighbors[:, 0, 0]),
        np.asarray(batch.next_obs[:, 0, 0]),
    )


def test_returns_stop_at_terminals_episode_ends_and_the_newest_step():
    buffer = store(
        8,
        episode(0, [1.0, 2.0, 4.0], terminal_last=True),  # A: o 0, 1, 2, ends terminal
        episode(10, [8.0, 16.0]),  # B: o 10, 11, cut by a time limit (not terminal)
        episode(20, [32.0, 64.0]),  # C: o 20, 21, the newest steps
    )
    reward, terminal, discount, boot, graph, next_obs = read(buffer, 3)
    # by hand, γ = 0.5, n = 3
    np.testing.assert_array_equal(
        reward[:7], [1 + 1 + 1, 2 + 2, 4, 8 + 8, 16, 32 + 32, 64]
    )  # A0 = 1 + .5·2 + .25·4; B0 = 8 + .5·16 (C does not go on from B); C0 = 32 + .5·64
    np.testing.assert_array_equal(terminal[:7], [True, True, True, False, False, False, False])
    np.testing.assert_array_equal(discount[:7], [0.125, 0.25, 0.5, 0.25, 0.5, 0.25, 0.5])
    np.testing.assert_array_equal(boot[:7], [3, 3, 3, 12, 12, 22, 22])  # o′ of the last step
    np.testing.assert_array_equal(graph[:7], [2, 2, 2, 1, 1, 1, 1])  # that step's graph
    np.testing.assert_array_equal(next_obs[:7], [1, 2, 3, 11, 12, 21, 22])  # TRR's o_{t+1}


def test_a_terminal_ends_the_return_even_where_the_next_episode_starts_on_its_last_frame():
    # the replay shares that frame (the same bits), so only the terminal flag tells them apart
    buffer = store(8, episode(0, [1.0, 2.0], terminal_last=True), episode(2, [4.0, 8.0]))
    reward, terminal, discount, boot, _, _ = read(buffer, 3)
    np.testing.assert_array_equal(reward[:4], [1 + 1, 2, 4 + 4, 8])
    np.testing.assert_array_equal(terminal[:4], [True, True, False, False])
    np.testing.assert_array_equal(discount[:4], [0.25, 0.5, 0.25, 0.5])
    np.testing.assert_array_equal(boot[:4], [2, 2, 4, 4])
    assert int(buffer.obs_frame[2]) == int(buffer.obs_frame[1]) + 1  # one run of frames


def test_returns_run_across_the_ring_boundary_and_not_past_the_newest_slot():
    # one episode of 6 steps into 4 slots: slots hold steps 4, 5, 2, 3 (position 2)
    buffer = store(4, episode(0, [1.0, 2.0, 4.0, 8.0]), episode(4, [16.0, 32.0]))
    reward, terminal, discount, boot, _, _ = read(buffer, 3)
    # slot 2 (step 2) goes on through slots 3, 0 (steps 3, 4); slot 1 (step 5) is the newest
    np.testing.assert_array_equal(reward, [16 + 16, 32, 4 + 4 + 4, 8 + 8 + 8])
    np.testing.assert_array_equal(discount, [0.25, 0.5, 0.125, 0.125])
    np.testing.assert_array_equal(boot, [6, 6, 5, 6])
    assert not terminal.any()
    # a lone first step whose o is the empty ring's zero frame: the unfilled slot after it has
    # the stamp that would continue it, and is not read
    reward, _, discount, boot, _, _ = read(store(4, episode(0, [1.0])), 3)
    assert (reward[0], discount[0], boot[0]) == (1.0, 0.5, 1.0)


def test_one_step_is_the_plain_transition_and_the_target_reads_it():
    buffer = store(8, episode(0, [1.0, 2.0, 4.0], terminal_last=True))
    key = jax.random.PRNGKey(0)
    plain = sample(buffer, key, 16)
    assert type(plain) is Transition
    obs, neighbors, mask, discount = bootstrap(plain, GAMMA)
    assert obs is plain.next_obs and neighbors is plain.neighbors and discount == GAMMA
    ahead = sample(buffer, key, 16, n_step=1 + 1, gamma=GAMMA)
    assert isinstance(ahead, NStepTransition)
    np.testing.assert_array_equal(ahead.obs, plain.obs)  # the same draws
    n1 = n_step_transitions(buffer, jnp.arange(3), 1, GAMMA)
    np.testing.assert_array_equal(n1.reward[:, 0], [1, 2, 4])  # n = 1 reads Eq. 1's target
    np.testing.assert_array_equal(n1.bootstrap_obs, buffer.data.next_obs[:3])
    np.testing.assert_array_equal(n1.discount, [GAMMA] * 3)


def test_td_target_takes_a_discount_per_transition():
    reward = jnp.array([[1.0, 2.0], [3.0, 4.0]])
    next_q = jnp.array([[10.0, 20.0], [30.0, 40.0]])
    y = td_target(reward, jnp.array([False, True]), next_q, jnp.array([0.25, 0.5]))
    np.testing.assert_array_equal(y, [[1 + 2.5, 2 + 5], [3, 4]])


@pytest.mark.parametrize("algo", ["pdgn", "dqn", "bester-mpdqn"])
def test_every_learner_bootstraps_from_the_n_step_point(algo):
    """Each learner's critic loss on an n-step batch is the squared error to R + γ^m·Q′ at the
    n-step point (o_{t+m}, C_{t+m−1}), worked out here from its networks."""
    from pdgn_jax.learner.trainer import Trainer

    env = "platform" if algo == "bester-mpdqn" else "spread"
    config = resolve(env, algo, "smoke", {"n_step": 3, "batch_size": 8})
    trainer = Trainer(config)
    seed = trainer.init_seed(jax.random.PRNGKey(3))
    rollout = jax.jit(lambda a, k: trainer._rollout(a, k, 1.0, False))(
        seed.agent, jax.random.PRNGKey(4)
    )
    buffer = jax.jit(add)(seed.buffer, rollout["traj"], rollout["valid"])
    batch = jax.jit(sample, static_argnums=(2, 3))(
        buffer, jax.random.PRNGKey(5), 8, 3, config.gamma
    )
    assert float(jnp.max(batch.discount)) < config.gamma  # some transition looks further ahead
    agent = trainer.agent

    def losses(state, batch):
        """(the learner's critic loss, the same worked out here)"""
        boot = (batch.bootstrap_obs, batch.bootstrap_neighbors, batch.bootstrap_mask)
        if algo == "dqn":
            loss = agent.loss(state.q, state.q_target, batch)
            q = agent.q.apply(state.q, batch.obs)
            next_q = jnp.max(agent.q.apply(state.q_target, boot[0]), axis=-1)
            q_taken = jnp.take_along_axis(q, batch.action[..., None], axis=-1)[..., 0]
        elif algo == "pdgn":
            loss = agent.critic_loss(state.critic, batch, agent.td_targets(state, batch))
            x, _ = agent.parameters(state.actor_target, *boot)
            next_q = jnp.max(agent.q_values(state.critic_target, boot[0], x), axis=-1)
            q = agent.q_values(state.critic, batch.obs, batch.param)
            q_taken = jnp.take_along_axis(q, batch.kind[..., None], axis=-1)[..., 0]
        else:
            loss = agent.critic_loss(state.critic, state, batch)
            next_x = agent.parameters(state.actor_target, boot[0])
            next_q = jnp.max(agent.q_values(state.critic_target, boot[0], next_x), axis=-1)
            q = agent.q_values(state.critic, batch.obs, agent.from_env(batch.param))
            q_taken = jnp.take_along_axis(q, batch.kind[..., None], axis=-1)[..., 0]
        not_done = 1.0 - batch.terminal.astype(jnp.float32)[:, None]
        y = batch.reward + batch.discount[:, None] * not_done * next_q
        return loss, jnp.mean((y - q_taken) ** 2)

    loss, expected = jax.jit(losses)(seed.agent, batch)
    np.testing.assert_allclose(loss, expected, rtol=1e-6)


def test_n_step_below_one_is_a_config_error():
    with pytest.raises(ConfigError, match="n_step=0 must be >= 1"):
        resolve("spread", "pdgn", "smoke", {"n_step": 0})


def test_a_lanes_own_gamma_reaches_the_n_step_returns():
    """γ is traced (hparams.py): the config holds a placeholder and each lane's value comes in as
    an argument, so the n-step returns must be summed at the lane's γ, in both schedules' update.
    A return summed at the placeholder would give the two lanes' losses the same bits."""
    from pdgn_jax.learner.step_schedule import gradient_step
    from pdgn_jax.learner.trainer import Trainer

    config = resolve("spread", "dqn", "smoke", {"n_step": 3, "batch_size": 8, "epoch": 1})
    trainer = Trainer(config)
    seed = trainer.init_seed(jax.random.PRNGKey(3))
    rollout = jax.jit(lambda a, k: trainer._rollout(a, k, 1.0, False))(
        seed.agent, jax.random.PRNGKey(4)
    )
    buffer = jax.jit(add)(seed.buffer, rollout["traj"], rollout["valid"])
    key = jax.random.PRNGKey(5)

    def both(gamma):
        hparams = {"gamma": jnp.float32(gamma)}
        _, episode = trainer.learn(seed.agent, buffer, key, hparams)
        keys = tuple(jax.random.split(key))
        _, step = gradient_step(trainer.bound(hparams), seed.agent, buffer, keys, True)
        return float(episode["critic_loss"]), float(step["critic_loss"])

    low, high = both(0.5), both(0.99)
    assert low[0] != high[0] and low[1] != high[1]
