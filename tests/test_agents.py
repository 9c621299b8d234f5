"""The agents' use of the losses: stored graph in the TD target, frozen critic in the actor step,
ε-greedy, DQN's discretised action set."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.agents import DQNAgent, ParamAgent, discrete_actions
from pdgn_jax.config import make_env, resolve
from pdgn_jax.replay import Transition


@pytest.fixture(scope="module")
def setup():
    config = resolve("spread", "pdgn", "smoke")
    env = make_env(config)
    agent = ParamAgent(config, env)
    state = agent.init(jax.random.PRNGKey(0))
    # make the target networks differ from the online ones
    state = state.replace(
        actor_target=jax.tree.map(lambda x: x * 1.1, state.actor),
        critic_target=jax.tree.map(lambda x: x * 0.9, state.critic),
    )
    return config, env, agent, state


def make_batch(env, key, b=4):
    keys = jax.random.split(key, 6)
    n, k = env.num_agents, env.num_neighbors
    return Transition(
        obs=jax.random.normal(keys[0], (b, n, env.obs_dim)),
        action=jax.random.randint(keys[1], (b, n), 0, env.num_kinds),
        kind=jax.random.randint(keys[1], (b, n), 0, env.num_kinds),
        param=jax.random.uniform(keys[2], (b, n, env.num_kinds)),
        neighbors=jax.random.randint(keys[3], (b, n, k), 0, n),
        neighbor_mask=jax.random.uniform(keys[4], (b, n, k)) < 0.7,
        reward=jax.random.normal(keys[5], (b, n)),
        next_obs=jax.random.normal(keys[0], (b, n, env.obs_dim)) + 1.0,
        terminal=jnp.array([False, True, False, False][:b]),
    )


def test_td_target_uses_the_stored_graph_and_the_target_networks(setup):
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(1))
    y = agent.td_targets(state, batch)
    for i in range(batch.obs.shape[0]):
        # by hand: target actor's mode on (o′, C_t), target critic, max over kinds
        x, _ = agent.parameters(
            state.actor_target, batch.next_obs[i], batch.neighbors[i], batch.neighbor_mask[i]
        )
        q = agent.q_values(state.critic_target, batch.next_obs[i], x).max(-1)
        expected = batch.reward[i] + (0.0 if batch.terminal[i] else config.gamma) * q
        np.testing.assert_allclose(y[i], expected, rtol=1e-5, atol=1e-6)
    # the graph matters: with another graph for o′ the target changes
    other = batch.replace(neighbor_mask=~batch.neighbor_mask)
    assert not np.allclose(agent.td_targets(state, other), y)


def test_critic_loss_takes_the_executed_kind(setup):
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(2))
    y = agent.td_targets(state, batch)
    q = agent.q_values(state.critic, batch.obs, batch.param)
    q_taken = np.take_along_axis(np.asarray(q), np.asarray(batch.kind)[..., None], -1)[..., 0]
    np.testing.assert_allclose(
        agent.critic_loss(state.critic, batch, y),
        np.mean((np.asarray(y) - q_taken) ** 2),
        rtol=1e-5,
    )


def test_actor_step_does_not_move_the_critic(setup):
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(3))
    new, objective, trr = agent.update_actor(state, batch, jax.random.PRNGKey(4))
    for a, b in zip(jax.tree.leaves(new.critic), jax.tree.leaves(state.critic)):
        np.testing.assert_array_equal(a, b)
    moved = [
        not np.array_equal(a, b)
        for a, b in zip(jax.tree.leaves(new.actor), jax.tree.leaves(state.actor))
    ]
    assert any(moved)
    assert np.isfinite(float(objective)) and float(trr) >= 0.0


def test_critic_step_does_not_move_the_actor_and_update_soft_updates_targets(setup):
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(5))
    new, _ = agent.update_critic(state, batch)
    for a, b in zip(jax.tree.leaves(new.actor), jax.tree.leaves(state.actor)):
        np.testing.assert_array_equal(a, b)
    full, losses = agent.update(state, batch, jax.random.PRNGKey(6))
    assert int(full.steps) == 1 and set(losses) == {"critic_loss", "actor_loss", "trr_loss"}
    tau = config.tau
    for t_new, t_old, online in zip(
        jax.tree.leaves(full.critic_target),
        jax.tree.leaves(state.critic_target),
        jax.tree.leaves(full.critic),
    ):
        np.testing.assert_allclose(t_new, tau * online + (1 - tau) * t_old, rtol=1e-5, atol=1e-7)


def test_pdgn_r_and_pdqn_are_configurations_of_the_same_agent():
    pdgn_r = resolve("spread", "pdgn-r", "smoke")
    pdqn = resolve("spread", "pdqn", "smoke")
    assert pdgn_r.trr_weight == 0.0 and pdgn_r.relation_kernels == pdgn_r.n_conv
    assert pdqn.relation_kernels == 0 and pdqn.trr_weight == 0.0
    env = make_env(pdqn)
    params = ParamAgent(pdqn, env).init(jax.random.PRNGKey(0)).actor["params"]
    assert not any(name.startswith("RelationKernel") for name in params)


def test_epsilon_greedy(setup):
    config, env, agent, state = setup
    obs, env_state = env.reset(jax.random.PRNGKey(7))
    nb, mask = env.graph(env_state)

    def act(key, eps, greedy):
        return agent.act(state, obs, nb, mask, env_state, key, eps, greedy)[0]

    keys = jax.random.split(jax.random.PRNGKey(8), 400)
    random = jax.vmap(lambda k: act(k, 1.0, False))(keys)
    counts = np.bincount(np.asarray(random.kind).ravel(), minlength=env.num_kinds)
    assert np.all(np.abs(counts / counts.sum() - 1 / env.num_kinds) < 0.03)
    assert np.all((random.param >= 0) & (random.param <= 1))
    # ε = 0: the argmax of Q for the sampled parameters; greedy: deterministic, the mode
    g1, g2 = act(keys[0], 0.0, True), act(keys[1], 0.0, True)
    np.testing.assert_array_equal(g1.kind, g2.kind)
    np.testing.assert_array_equal(g1.param, g2.param)
    x, _ = agent.parameters(state.actor, obs, nb, mask)
    np.testing.assert_array_equal(g1.kind, np.argmax(agent.q_values(state.critic, obs, x), -1))


def test_dqn_action_set_and_hybrid_mapping():
    config = resolve("spread", "dqn", "smoke")
    env = make_env(config)
    kinds, params = discrete_actions(env, 3)
    # no_action once, then each move kind at {0, 0.5, 1}
    np.testing.assert_array_equal(kinds, [0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4])
    np.testing.assert_allclose(params, [0, 0, 0.5, 1, 0, 0.5, 1, 0, 0.5, 1, 0, 0.5, 1])
    agent = DQNAgent(dataclasses.replace(config, dqn_bins=3), env)
    action = agent.to_hybrid(jnp.array([0, 3, 6, 12, 8]))
    np.testing.assert_array_equal(action.kind, [0, 1, 2, 4, 3])
    np.testing.assert_allclose(action.param[jnp.arange(5), action.kind], [0, 1, 1, 1, 0.5])
