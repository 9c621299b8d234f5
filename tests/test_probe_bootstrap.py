"""The two-step probe (envs_jax/probe.py, max_steps=2): its dynamics by hand, the TD target of a
step-1 transition (target actor on o′, γ), and a slow check that the learned step-1 Q bootstraps
to γ·2r*."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from envs_jax import HybridAction
from pdgn_jax.config import make_env, resolve
from pdgn_jax.learner.agents import ParamAgent
from pdgn_jax.learner.replay import Transition
from pdgn_jax.learner.trainer import Trainer

TWO_STEPS = {"max_steps": 2}


def bandit(env, kind, x):
    c = env.config
    return np.asarray(c.peak)[kind] - (x - np.asarray(c.best_param)[kind]) ** 2


def test_two_step_probe_pays_step_one_at_step_two():
    env = envs_jax.make("probe", **TWO_STEPS)
    obs, state = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(obs[:, :2], np.tile([-1.0, 0.0], (env.num_agents, 1)))
    k1, x1 = np.array([1, 0, 2]), np.array([0.5, 0.9, -0.1])
    param = np.zeros((3, env.num_kinds), np.float32)
    o2, state, r1, done, info = env.step(
        jax.random.PRNGKey(1),
        state,
        HybridAction(jnp.asarray(k1), jnp.asarray(param + x1[:, None])),
    )
    assert not bool(done) and not bool(info["terminated"])
    np.testing.assert_array_equal(r1, 0.0)
    np.testing.assert_array_equal(o2[:, 0], 1.0)
    np.testing.assert_allclose(o2[:, 1], bandit(env, k1, x1), rtol=1e-6)
    k2, x2 = np.array([2, 1, 1]), np.array([-0.6, 0.0, 1.0])
    _, _, r2, done, info = env.step(
        jax.random.PRNGKey(2),
        state,
        HybridAction(jnp.asarray(k2), jnp.asarray(param + x2[:, None])),
    )
    assert bool(done) and bool(info["terminated"])
    np.testing.assert_allclose(r2, bandit(env, k1, x1) + bandit(env, k2, x2), rtol=1e-6)
    # the default probe is unchanged: one step, pure noise observations
    one = envs_jax.make("probe")
    obs1, _ = one.reset(jax.random.PRNGKey(0))
    assert one.max_steps == 1 and not np.allclose(obs1[:, 0], -1.0)
    with pytest.raises(envs_jax.ConfigError, match="max_steps"):
        envs_jax.make("probe", max_steps=3)


def test_step_one_td_target_bootstraps_through_the_target_actor_on_next_obs():
    """y₁ = 0 + γ·max_k Q′(o₂, x(o₂, C₁; θ′))_k: fails if td_targets used the online actor or
    critic, o instead of o′, or dropped γ."""
    config = resolve("probe", "pdgn", "smoke", env_overrides=TWO_STEPS)
    env = make_env(config)
    agent = ParamAgent(config, env)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))  # eager init costs seconds
    state = state.replace(
        actor_target=jax.tree.map(lambda x: x * 1.3, state.actor),
        critic_target=jax.tree.map(lambda x: x * 0.8, state.critic),
    )
    obs, env_state = env.reset(jax.random.PRNGKey(3))
    nb, mask = env.graph(env_state)
    action = env.sample_action(jax.random.PRNGKey(4))
    o2, env_state, r1, _, info = env.step(jax.random.PRNGKey(5), env_state, action)
    step1 = Transition(  # a batch of one step-1 transition
        obs=obs[None],
        action=action.kind[None],
        kind=action.kind[None],
        param=action.param[None],
        neighbors=nb[None],
        neighbor_mask=mask[None],
        reward=r1[None],
        next_obs=o2[None],
        terminal=info["terminated"][None],
    )
    td_targets = jax.jit(agent.td_targets)
    y = np.asarray(td_targets(state, step1))[0]
    gamma = config.gamma
    assert gamma != 1.0

    @jax.jit
    def by_hand(actor, critic, obs):
        x, _ = agent.parameters(actor, obs, nb, mask)
        return gamma * agent.q_values(critic, obs, x).max(-1)

    np.testing.assert_allclose(y, by_hand(state.actor_target, state.critic_target, o2), rtol=1e-5)
    for wrong in (
        by_hand(state.actor, state.critic_target, o2),  # online actor
        by_hand(state.actor_target, state.critic, o2),  # online critic
        by_hand(state.actor_target, state.critic_target, obs),  # o, not o′
        by_hand(state.actor_target, state.critic_target, o2) / gamma,  # no discount
    ):
        assert np.abs(y - wrong).max() > 1e-3
    # the terminal step-2 transition does not bootstrap: y₂ = r₂
    action2 = env.sample_action(jax.random.PRNGKey(6))
    o3, _, r2, _, info = env.step(jax.random.PRNGKey(7), env_state, action2)
    step2 = step1.replace(
        obs=o2[None], reward=r2[None], next_obs=o3[None], terminal=info["terminated"][None]
    )
    assert bool(step2.terminal[0]) and not bool(step1.terminal[0])
    np.testing.assert_allclose(td_targets(state, step2), step2.reward, rtol=1e-6)


@pytest.mark.slow
def test_learns_the_bootstrapped_step_one_value():
    """After training on the two-step probe, the greedy return approaches 2r* and the critic's
    Q(o₁) at the greedy action approaches γ·2r*, a value only the TD bootstrap can teach."""
    config = resolve("probe", "pdgn", "quick", {"multipass": True}, env_overrides=TWO_STEPS)
    trainer = Trainer(config)
    state = trainer.init([0])
    for _ in range(config.episodes // config.chunk_episodes):
        state, metrics = trainer.train_chunk(state, config.chunk_episodes)
    _, _, r_star = trainer.env.optimum
    assert float(np.asarray(metrics["test_reward"][-1]).min()) >= 0.95 * 2 * r_star
    agent = jax.tree.map(lambda x: x[0], state.seeds.agent)
    q1 = []
    for k in range(8):
        obs, env_state = trainer.env.reset(jax.random.PRNGKey(100 + k))
        nb, mask = trainer.env.graph(env_state)
        x, _ = trainer.agent.parameters(agent.actor, obs, nb, mask)
        q1.append(np.asarray(trainer.agent.q_values(agent.critic, obs, x)).max(-1))
    target = config.gamma * 2 * r_star
    np.testing.assert_allclose(np.mean(q1), target, rtol=0.05)
    assert np.abs(np.asarray(q1) - target).max() <= 0.1 * target
