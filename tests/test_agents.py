"""The agents' use of the losses: stored graph and target networks in the TD target, the online
critic in the actor step, TRR on (o, o′), the update order, ε-greedy, DQN's discretised action
set."""

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.config import make_env, resolve
from pdgn_jax.learner.agents import DQNAgent, ParamAgent, discrete_actions
from pdgn_jax.learner.networks import neighbourhood
from pdgn_jax.learner.replay import Transition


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


def leaves_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_actor_step_ascends_the_online_critic(setup):
    """Eq. 7: θ moves up Σ_k Q(o, x(o; θ); ω) of the online critic ω, whatever the targets."""
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(3))
    key = jax.random.PRNGKey(4)
    step = jax.jit(agent.update_actor)
    new, objective, trr = step(state, batch, key)
    keys = jax.random.split(key, batch.obs.shape[0]) if config.actor_loss_sample else None

    @jax.jit
    def q_sum(actor):  # Σ_k Q over the batch's agents, by hand, with the step's draws
        x, _ = agent.parameters(actor, batch.obs, batch.neighbors, batch.neighbor_mask, keys)
        return jnp.mean(jnp.sum(agent.q_values(state.critic, batch.obs, x), -1))

    assert float(q_sum(new.actor)) > float(q_sum(state.actor))
    np.testing.assert_allclose(objective, -q_sum(state.actor), rtol=1e-5)
    assert np.isfinite(float(trr)) and float(trr) > 0.0
    # the online critic is what it ascends: the target critic does not enter, the critic does
    other_target = state.replace(critic_target=jax.tree.map(lambda x: -x, state.critic_target))
    assert leaves_equal(step(other_target, batch, key)[0].actor, new.actor)
    other_critic = state.replace(critic=state.critic_target)
    assert not leaves_equal(step(other_critic, batch, key)[0].actor, new.actor)


def test_critic_step_descends_the_td_error_of_the_target_actor(setup):
    """Eq. 1: ω moves down (y − Q(o, x_t; ω)_{k_t})², with y from the *target* actor: the
    online actor does not enter the critic step, the target actor does."""
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(5))
    step = jax.jit(agent.update_critic)
    new, loss = step(state, batch)
    y = agent.td_targets(state, batch)

    @jax.jit
    def mse(critic):
        q = agent.q_values(critic, batch.obs, batch.param)
        return jnp.mean((y - jnp.take_along_axis(q, batch.kind[..., None], -1)[..., 0]) ** 2)

    np.testing.assert_allclose(loss, mse(state.critic), rtol=1e-5)
    assert float(mse(new.critic)) < float(mse(state.critic))
    other_actor = state.replace(actor=jax.tree.map(lambda x: -x, state.actor))
    assert leaves_equal(step(other_actor, batch)[0].critic, new.critic)
    other_target = state.replace(actor_target=state.actor)
    assert not leaves_equal(step(other_target, batch)[0].critic, new.critic)


def test_trr_compares_the_attention_on_o_with_the_attention_on_next_obs(setup):
    """Eq. 4: the TRR term is KL(G(o, C; θ) ‖ G(o′, C; θ_trr)) on the stored graph C, θ_trr the
    online or target actor (`trr_target`); it would be 0 (online) or another number with o."""
    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(9))
    assert not np.allclose(batch.next_obs, batch.obs)
    graph = (batch.neighbors, batch.neighbor_mask)
    valid = np.asarray(neighbourhood(*graph)[1])[:, None, :, None, :]  # [B, conv, N, heads, S]

    def kl(p, q):
        p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
        log_p, log_q = np.log(np.maximum(p, 1e-300)), np.log(np.maximum(q, 1e-300))
        terms = np.where(valid & (p > 0), p * (log_p - log_q), 0.0)
        return terms.sum(-1).mean()

    attention = jax.jit(lambda actor, obs: agent.parameters(actor, obs, *graph)[1])
    for trr_target in ("online", "target"):
        a = ParamAgent(dataclasses.replace(config, trr_target=trr_target), env)
        trr = float(jax.jit(a.update_actor)(state, batch, jax.random.PRNGKey(4))[2])
        fixed = state.actor if trr_target == "online" else state.actor_target
        now = attention(state.actor, batch.obs)
        expected = kl(now, attention(fixed, batch.next_obs))
        np.testing.assert_allclose(trr, expected, rtol=1e-4)
        assert abs(trr - kl(now, attention(fixed, batch.obs))) > 1e-3 * expected


def test_update_steps_the_critic_then_the_actor_against_it_then_the_targets(setup):
    config, env, agent, state = setup
    # past Adam's first step, whose size ≈ lr·sign(g) barely depends on which critic it used
    warm = jax.jit(agent.update)
    for i in range(2):
        state = warm(state, make_batch(env, jax.random.PRNGKey(20 + i)), jax.random.PRNGKey(i))[0]
    batch = make_batch(env, jax.random.PRNGKey(5))
    full, losses = warm(state, batch, jax.random.PRNGKey(6))
    assert int(full.steps) == int(state.steps) + 1
    assert set(losses) == {"critic_loss", "actor_loss", "trr_loss"}
    critic_first = jax.jit(agent.update_critic)(state, batch)[0]
    actor = jax.jit(agent.update_actor)
    then_actor = actor(critic_first, batch, jax.random.PRNGKey(6))[0]
    stale = actor(state, batch, jax.random.PRNGKey(6))[0]  # against the critic before its step
    for name in ("critic", "actor"):
        for x, y in zip(
            jax.tree.leaves(getattr(full, name)), jax.tree.leaves(getattr(then_actor, name))
        ):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7)
    gap = max(
        np.abs(x - y).max()
        for x, y in zip(jax.tree.leaves(stale.actor), jax.tree.leaves(full.actor))
    )
    assert gap > 1e-6
    tau = config.tau
    for name in ("critic", "actor"):
        for t_new, t_old, online in zip(
            jax.tree.leaves(getattr(full, f"{name}_target")),
            jax.tree.leaves(getattr(state, f"{name}_target")),
            jax.tree.leaves(getattr(full, name)),
        ):
            np.testing.assert_allclose(
                t_new, tau * online + (1 - tau) * t_old, rtol=1e-5, atol=1e-7
            )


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

    @partial(jax.jit, static_argnums=2)
    @partial(jax.vmap, in_axes=(0, None, None))
    def act(key, eps, greedy):
        return agent.act(state, obs, nb, mask, env_state, key, eps, greedy)[0]

    q = jax.jit(jax.vmap(lambda x: agent.q_values(state.critic, obs, x)))
    keys = jax.random.split(jax.random.PRNGKey(8), 400)
    random = act(keys, 1.0, False)
    counts = np.bincount(np.asarray(random.kind).ravel(), minlength=env.num_kinds)
    assert np.all(np.abs(counts / counts.sum() - 1 / env.num_kinds) < 0.03)
    assert np.all((random.param >= env.param_low) & (random.param <= env.param_high))
    # greedy: deterministic, the mode of the policy, and the argmax of Q there
    greedy = act(keys[:2], 0.0, True)
    np.testing.assert_array_equal(greedy.kind[0], greedy.kind[1])
    np.testing.assert_array_equal(greedy.param[0], greedy.param[1])
    mode, _ = agent.parameters(state.actor, obs, nb, mask)
    np.testing.assert_allclose(greedy.param[0], mode, atol=1e-6)
    np.testing.assert_array_equal(greedy.kind[0], np.argmax(q(greedy.param)[0], -1))
    # training with ε = 0: parameters sampled from the policy (not its mode), the kind the argmax
    # of Q at the sampled parameters
    sampled = act(keys, 0.0, False)
    np.testing.assert_array_equal(sampled.kind, np.argmax(q(sampled.param), -1))
    assert np.std(np.asarray(sampled.param), axis=0).mean() > 1e-2
    assert np.abs(np.asarray(sampled.param) - np.asarray(mode)).mean() > 1e-2
    # ε = 0.3: an ε event draws the kind uniformly, independently of the drawn parameters, so the
    # kind is Q's argmax at its parameters with probability (1 − ε) + ε/K
    mixed = act(keys, 0.3, False)
    agree = np.mean(np.asarray(mixed.kind) == np.argmax(q(mixed.param), -1))
    assert abs(agree - (0.7 + 0.3 / env.num_kinds)) < 0.04


def test_a_guided_epsilon_event_takes_the_controllers_action(setup):
    """explore_guide: an ε event takes the controller's kind and parameters with probability
    explore_guide_share (at 1: every agent's action is the controller's), else the uniform
    draws, which are the unguided agent's own; greedy and ε = 0 actions are the unguided ones."""
    from envs_jax.spread_scripted import nearest_landmark_action

    config, env, plain, state = setup
    obs, env_state = env.reset(jax.random.PRNGKey(7))
    nb, mask = env.graph(env_state)
    guide = nearest_landmark_action(env, env_state)

    def agent(share):
        sets = dict(explore_guide="nearest-landmark", explore_guide_share=share)
        return ParamAgent(dataclasses.replace(config, **sets), env)

    def act(agent, keys, eps, greedy=False):
        one = partial(agent.act, state, obs, nb, mask, env_state, epsilon=eps, greedy=greedy)
        return jax.jit(jax.vmap(lambda k: one(key=k)[0]))(keys)

    keys = jax.random.split(jax.random.PRNGKey(8), 400)
    always = act(agent(1.0), keys, 1.0)
    np.testing.assert_array_equal(always.kind, np.broadcast_to(guide.kind, always.kind.shape))
    np.testing.assert_array_equal(always.param, np.broadcast_to(guide.param, always.param.shape))
    half, uniform = act(agent(0.5), keys, 1.0), act(plain, keys, 1.0)
    took = np.all(np.asarray(half.param) == np.asarray(guide.param), axis=-1)
    assert abs(took.mean() - 0.5) < 0.04
    np.testing.assert_array_equal(half.param[~took], uniform.param[~took])
    np.testing.assert_array_equal(half.kind[~took], uniform.kind[~took])
    for eps, greedy in ((0.0, False), (0.0, True)):
        guided, own = act(agent(1.0), keys[:8], eps, greedy), act(plain, keys[:8], eps, greedy)
        np.testing.assert_array_equal(guided.param, own.param)
        np.testing.assert_array_equal(guided.kind, own.kind)


def test_dqn_action_set_and_hybrid_mapping():
    config = resolve("spread", "dqn", "smoke")
    env = make_env(config)
    kinds, params = discrete_actions(env, 3)
    # no_action once, then each move kind at {0.5, 1}: a move of magnitude 0 is no_action again
    np.testing.assert_array_equal(kinds, [0, 1, 1, 2, 2, 3, 3, 4, 4])
    np.testing.assert_allclose(params[np.arange(9), kinds], [0, 0.5, 1, 0.5, 1, 0.5, 1, 0.5, 1])
    agent = DQNAgent(dataclasses.replace(config, dqn_bins=3), env)
    action = agent.to_hybrid(jnp.array([0, 2, 4, 8, 5]))
    np.testing.assert_array_equal(action.kind, [0, 1, 2, 4, 3])
    np.testing.assert_allclose(action.param[jnp.arange(5), action.kind], [0, 1, 1, 1, 0.5])


def test_mean_reg_adds_its_penalty_on_the_pre_squash_mean_and_pulls_the_mean_in(setup):
    """actor loss(mean_reg = λ) − actor loss(0) = λ·mean(μ²) of the head's pre-squash mean on
    the batch, with the same draws of x; a step down the penalty shrinks |μ|; at 0 the term is
    not in the program."""
    from pdgn_jax.learner.hparams import traced_names

    config, env, agent, state = setup
    batch = make_batch(env, jax.random.PRNGKey(7))
    key = jax.random.PRNGKey(8)
    graph = (batch.neighbors, batch.neighbor_mask)
    lam = 0.25
    reg = ParamAgent(dataclasses.replace(config, mean_reg=lam), env)

    @jax.jit
    def measure(actor):
        def loss(a):
            return a.actor_loss(actor, state.critic, batch, key, state.actor_target)[0]

        def size(actor):
            return jnp.mean(reg.head(actor, batch.obs, *graph)[0] ** 2)

        moved = jax.tree.map(lambda p, g: p - 0.1 * g, actor, jax.grad(size)(actor))
        return loss(reg) - loss(agent), size(actor), size(moved)

    gap, size, moved = measure(state.actor)
    np.testing.assert_allclose(gap, lam * size, rtol=1e-4)
    assert float(moved) < float(size)
    assert "mean_reg" not in traced_names(config) and "mean_reg" in traced_names(reg.config)
