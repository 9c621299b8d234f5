"""Bester et al.'s P-DQN / MP-DQN (pdgn_jax/learner/agents_bester.py): pass-through initialisation,
inverting gradients, multi-pass independence, their Q loss and update order, their exploration,
the config fields; and (slow) MP-DQN learning the probe bandit on the step schedule."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bester_helpers import Countdown, bester_config

from envs_jax.core import ConfigError
from pdgn_jax.config import TrainConfig, resolve
from pdgn_jax.learner.agents_bester import invert_gradients
from pdgn_jax.learner.registry import make_agent
from pdgn_jax.learner.replay import Transition
from pdgn_jax.learner.schedules import epsilon as epsilon_schedule
from pdgn_jax.learner.trainer import Trainer

KEY = jax.random.PRNGKey(0)
BIAS = (0.1, -0.2, 0.3)  # x₀ = b in [−1, 1] units, one per parameter column (kick: 2, shoot: 1)
WEIGHTS = ((0.5, 0.0, 0.0), (0.0, 0.0, 0.25), (0.0, 0.0, 0.0))  # W f[P][obs_dim], Goal-like


def agent_for(algo="bester-mpdqn", num_agents=1, **sets):
    env = Countdown(num_agents=num_agents)
    return make_agent(bester_config(algo, **sets), env), env


def observations(shape):
    return jax.random.uniform(jax.random.PRNGKey(1), (*shape, 3), jnp.float32, -1.0, 1.0)


def test_a_fresh_agent_proposes_the_initial_parameters_for_any_state():
    agent, env = agent_for(param_init=BIAS, param_init_weights=WEIGHTS)
    state = agent.init(KEY)
    obs = observations((16, 1))
    passthrough = obs @ np.asarray(WEIGHTS, np.float32).T + np.asarray(BIAS, np.float32)
    x = agent.parameters(state.actor, obs)
    # the trained part starts at ~0 (output kernel ~ N(0, 1e-4²)), not at exactly 0 ...
    assert 0 < np.abs(x - passthrough).max() < 1e-3
    # ... and with a zero output kernel x(s) is exactly the pass-through W·s + b
    exact, _ = agent_for(param_init=BIAS, param_init_weights=WEIGHTS, param_out_init_std=0.0)
    np.testing.assert_array_equal(exact.parameters(exact.init(KEY).actor, obs), passthrough)
    # the env gets them in its own units: low + (x + 1)/2·(high − low)
    action, _ = agent.act(state, obs[0], None, None, None, KEY, 0.0, True)
    low, high = env.param_low, env.param_high
    np.testing.assert_allclose(action.param, low + (x[0] + 1) / 2 * (high - low), rtol=1e-6)
    with pytest.raises(ConfigError, match="param_init has 2 numbers; countdown has P = 3"):
        agent_for(param_init=(0.0, 0.0))
    with pytest.raises(ConfigError, match="needs P × obs_dim = 3×3"):
        agent_for(param_init_weights=((0.0,) * 2,) * 3)


def test_initial_weights_have_the_laws_of_their_torch_layers():
    """Their MP-DQN on Platform (run script's networks, 128 wide): hidden kernels
    kaiming_normal_ (N(0, 2/fan_in), not truncated), the Q output kernel torch.nn.Linear's default
    U(±1/√fan_in), the parameter output kernel N(0, 1e-4²), every bias 0. Each kernel over 8
    seeds, scaled to its unit law, against that law (KS); the pass-through is config, not a
    weight. So a run from our initialisation and one from their weights differ by sampling
    alone."""
    from scipy.stats import kstest

    import envs_jax

    config = resolve("platform", "bester-mpdqn", "paper")
    agent = make_agent(config, envs_jax.make("platform"))
    states = [agent.init(k) for k in jax.random.split(jax.random.PRNGKey(3), 8)]
    stacked = jax.tree.map(lambda *a: np.stack(a), *states)  # each leaf [seed, ...]
    q, x = stacked.critic["params"]["q"], stacked.actor["params"]
    laws = {  # kernel -> (its std-free unit sample, the unit law)
        "Q hidden": (q["Dense_0"]["kernel"] / np.sqrt(2 / 12), "norm"),
        "x hidden": (x["Dense_0"]["kernel"] / np.sqrt(2 / 9), "norm"),
        "Q output": ((q["Dense_1"]["kernel"] * np.sqrt(128) + 1) / 2, "uniform"),
        "x output": (x["Dense_1"]["kernel"] / config.param_out_init_std, "norm"),
    }
    for name, (unit, law) in laws.items():
        p = kstest(np.asarray(unit).ravel(), law).pvalue
        assert p > 1e-3, f"{name} kernel: not {law} after scaling (KS p = {p:.1e})"
    for bias in (q["Dense_0"], q["Dense_1"], x["Dense_0"], x["Dense_1"]):
        assert np.all(np.asarray(bias["bias"]) == 0)


def test_inverting_gradients_by_hand():
    ascent = jnp.array([2.0, -2.0, 2.0, -2.0, 4.0])
    x = jnp.array([0.5, 0.5, 1.5, -1.5, -1.0])
    # up: ×(max − x)/(max − min); down: ×(x − min)/(max − min); past a bound the sign flips
    expected = [2 * 0.5 / 2, -2 * 1.5 / 2, 2 * -0.5 / 2, -2 * -0.5 / 2, 4 * 2 / 2]
    np.testing.assert_allclose(invert_gradients(ascent, x, -1.0, 1.0), expected)


def summed_q_slopes(agent, critic, obs, x, h=1e-2):
    """∂(mean over rows of Σ_k Q(s, x)_k)/∂x by central differences, row by row (numpy), from
    Q's values only: a ReLU network is piecewise linear in x, so away from a kink the
    difference is exact up to float32 rounding."""
    x = np.asarray(x, np.float32)
    rows = x.shape[0] * x.shape[1]
    slopes = np.zeros_like(x)
    for j in range(x.shape[-1]):
        step = np.zeros_like(x)
        step[..., j] = h
        up = np.sum(np.asarray(agent.q_values(critic, obs, x + step)), axis=-1)
        down = np.sum(np.asarray(agent.q_values(critic, obs, x - step)), axis=-1)
        slopes[..., j] = (up - down) / (2 * h) / rows
    return slopes


def test_the_parameter_network_follows_the_inverted_slope_of_the_online_summed_q():
    """Output-layer bias gradient = −Σ over the batch of the inverted ∂(mean Σ_k Q)/∂x of the
    *online* Q-network (their actor_param step uses self.actor, not the target): computed here
    from Q's values by finite differences, with target networks unlike the online ones, and a
    second target that must not move the gradient."""
    agent, _ = agent_for(param_init=(0.9, -0.95, 1.5))  # near, near and past the bounds
    state = agent.init(KEY)
    other, third = agent.init(jax.random.PRNGKey(7)), agent.init(jax.random.PRNGKey(8))
    state = state.replace(critic_target=other.critic, actor_target=other.actor)
    obs = observations((6, 1))
    _, grads = agent.actor_grads(state, obs)
    x = np.asarray(agent.parameters(state.actor, obs))
    out_bias = np.asarray(grads["params"]["Dense_1"]["bias"])
    ascent = summed_q_slopes(agent, state.critic, obs, x)
    inverted = np.where(ascent > 0, ascent * (1 - x) / 2, ascent * (x + 1) / 2)
    np.testing.assert_allclose(out_bias, -inverted.sum(axis=(0, 1)), rtol=1e-3, atol=1e-7)
    # the target Q-network's slope is another one: the test tells the two apart
    on_target = summed_q_slopes(agent, other.critic, obs, x)
    on_target = np.where(on_target > 0, on_target * (1 - x) / 2, on_target * (x + 1) / 2)
    assert not np.allclose(out_bias, -on_target.sum(axis=(0, 1)), rtol=0.1)
    # ... and another target changes nothing
    _, again = agent.actor_grads(state.replace(critic_target=third.critic), obs)
    for a, b in zip(jax.tree.leaves(grads), jax.tree.leaves(again)):
        np.testing.assert_array_equal(a, b)
    # past the upper bound (column 2, x ≈ 1.5) the step pushes x down whatever Q says: with one
    # state, the descent gradient of the bias has the sign of Q's own slope (x is moved against)
    one = obs[:1]
    _, grads_one = agent.actor_grads(state, one)
    slope = summed_q_slopes(agent, state.critic, one, agent.parameters(state.actor, one))
    assert np.sign(grads_one["params"]["Dense_1"]["bias"][2]) == np.sign(slope[0, 0, 2]) != 0


@pytest.mark.parametrize("algo, independent", [("bester-mpdqn", True), ("bester-pdqn", False)])
def test_multipass_q_of_a_kind_ignores_the_other_kinds_parameters(algo, independent):
    agent, env = agent_for(algo)
    state = agent.init(KEY)
    obs, x = observations((1,))[0], jnp.array([0.3, -0.4, 0.5])
    jac = np.asarray(jax.jacobian(lambda x: agent.q_values(state.critic, obs, x))(x))  # [K, P]
    other = env.param_kind[None, :] != np.arange(env.num_kinds)[:, None]
    assert np.all(jac[~other] != 0)  # each Q_k depends on its own kind's parameters
    assert np.all(jac[other] == 0) if independent else np.all(jac[other] != 0)


def batch_for(agent, env, b=4, seed=2):
    k = jax.random.split(jax.random.PRNGKey(seed), 4)
    param = jax.random.uniform(k[0], (b, 1, env.param_dim), jnp.float32, -1.0, 1.0)
    return Transition(
        obs=observations((b, 1)),
        action=jnp.array([[0], [1], [1], [0]]),
        kind=jnp.array([[0], [1], [1], [0]]),
        param=agent.to_env(param),
        neighbors=jnp.zeros((b, 1, 0), jnp.int32),
        neighbor_mask=jnp.zeros((b, 1, 0), bool),
        reward=jax.random.normal(k[1], (b, 1)),
        next_obs=jax.random.uniform(k[2], (b, 1, 3), jnp.float32, -1.0, 1.0),
        terminal=jnp.array([False, True, False, True]),
    )


def test_q_loss_is_the_mse_to_the_target_networks_td_target():
    agent, env = agent_for(gamma=0.9)
    state = agent.init(KEY)
    other = agent.init(jax.random.PRNGKey(7))  # targets that differ from the online networks
    state = state.replace(critic_target=other.critic, actor_target=other.actor)
    batch = batch_for(agent, env)
    next_x = agent.parameters(other.actor, batch.next_obs)
    next_q = np.max(agent.q_values(other.critic, batch.next_obs, next_x), axis=-1)[:, 0]
    y = batch.reward[:, 0] + 0.9 * (1 - np.asarray(batch.terminal)) * next_q
    q = agent.q_values(state.critic, batch.obs, agent.from_env(batch.param))[:, 0]
    q_taken = np.asarray(q)[np.arange(4), np.asarray(batch.kind[:, 0])]
    expected = np.mean((y - q_taken) ** 2)
    np.testing.assert_allclose(agent.critic_loss(state.critic, state, batch), expected, rtol=1e-5)


def test_update_steps_q_then_x_against_the_new_q_then_soft_updates_with_their_own_taus():
    agent, env = agent_for(tau=0.1, tau_actor=0.01, lr_critic=0.1, lr_actor=0.1)
    state = agent.init(KEY)
    batch = batch_for(agent, env)

    @jax.jit
    def by_hand(state):  # the Q step, then the x step on the updated Q, from the parts
        grads = jax.grad(agent.critic_loss)(state.critic, state, batch)
        updates, _ = agent.critic_opt.update(grads, state.critic_opt, state.critic)
        critic = jax.tree.map(lambda p, u: p + u, state.critic, updates)
        _, grads = agent.actor_grads(state.replace(critic=critic), batch.obs)
        updates, _ = agent.actor_opt.update(grads, state.actor_opt, state.actor)
        return critic, jax.tree.map(lambda p, u: p + u, state.actor, updates)

    new, losses = jax.jit(agent.update)(state, batch, KEY)
    critic, actor = by_hand(state)
    mix = lambda tau, t, o: jax.tree.map(lambda t, o: tau * o + (1 - tau) * t, t, o)  # noqa: E731
    for got, want in [
        (new.critic, critic),
        (new.actor, actor),
        (new.critic_target, mix(0.1, state.critic_target, critic)),
        (new.actor_target, mix(0.01, state.actor_target, actor)),
    ]:
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)
    assert not np.allclose(new.actor["params"]["Dense_1"]["bias"], 0.0)  # it did step
    assert int(new.steps) == 1 and np.isfinite(losses["actor_loss"])
    assert np.isnan(losses["trr_loss"])


def test_ornstein_uhlenbeck_noise_reverts_to_zero_with_steps_of_std_sigma():
    agent, _ = agent_for(num_agents=4000, ou_theta=0.15, ou_sigma=0.0)
    state = agent.init(KEY).replace(noise=jnp.full((4000, 3), 0.2))
    obs = observations((4000,))
    _, _, after = agent.explore(state, obs, None, None, None, KEY, 0.0)
    np.testing.assert_allclose(after.noise, 0.85 * 0.2, rtol=1e-6)  # X ← X + θ(0 − X)
    agent, _ = agent_for(num_agents=4000, ou_theta=0.0, ou_sigma=0.01)
    _, _, after = agent.explore(agent.init(KEY), obs, None, None, None, KEY, 0.0)
    assert abs(float(np.std(after.noise)) - 0.01) < 5e-4 and abs(float(np.mean(after.noise))) < 5e-4


def test_noise_goes_on_the_chosen_kinds_parameters_and_epsilon_keeps_them_with_ou():
    n = 64
    agent, env = agent_for(num_agents=n, ou_theta=0.0, ou_sigma=0.0)
    state = agent.init(KEY).replace(noise=jnp.full((n, 3), 0.1))
    obs = observations((n,))
    x = np.asarray(agent.parameters(state.actor, obs))
    own = env.param_kind[None, :] == np.arange(env.num_kinds)[:, None]  # [K, P]
    for epsilon in (0.0, 1.0):  # greedy kinds, then every kind drawn at random
        action, kind, _ = agent.explore(state, obs, None, None, None, KEY, epsilon)
        expected = x + 0.1 * own[np.asarray(kind)]
        np.testing.assert_allclose(agent.from_env(action.param), expected, atol=1e-6)
    assert set(np.asarray(kind)) == {0, 1}
    greedy, _ = agent.act(state, obs, None, None, None, KEY, 0.0, True)  # no noise, no ε
    np.testing.assert_allclose(agent.from_env(greedy.param), x, atol=1e-6)
    # without OU noise an ε event draws every parameter uniformly in range instead
    plain, _ = agent_for(num_agents=n, ou_noise=False)
    action, _, _ = plain.explore(plain.init(KEY), obs, None, None, None, KEY, 1.0)
    drawn = np.asarray(plain.from_env(action.param))
    assert np.all(np.abs(drawn) <= 1.0 + 1e-6) and np.std(drawn) > 0.4  # U(−1, 1): std 0.58


def test_their_linear_epsilon_over_epsilon_steps_episodes_is_our_schedule():
    final, steps = 0.01, 1000  # run_platform_pdqn.py / run_goal_pdqn.py
    config = dataclasses.replace(TrainConfig(), eps_end=final, eps_decay=(1 - final) / steps)
    for e in (0, 1, 500, 999, 1000, 20_000):
        theirs = 1.0 - (1.0 - final) * e / steps if e < steps else final
        np.testing.assert_allclose(epsilon_schedule(config, e), theirs, rtol=1e-5)


@pytest.mark.parametrize(
    "sets, needle",
    [
        ({"update_schedule": "epoch"}, "update_schedule='epoch'; valid: episode, step"),
        ({"warmup_transitions": 201}, "warmup_transitions=201 exceeds buffer_size=200"),
        ({"reward_scale": 0.0}, "reward_scale=0.0 must be > 0.0"),
        ({"tau_actor": 0.0}, "tau_actor=0.0 must be > 0.0 and <= 1.0"),
        ({"ou_sigma": -1.0}, "ou_sigma=-1.0 must be >= 0.0"),
        ({"final_eval_episodes": -1}, "final_eval_episodes=-1 must be >= 0"),
        ({"param_init_weights": ((0.0,), (0.0, 0.0))}, "param_init_weights: every row"),
        ({"algo": "bester-pdqn", "multipass": True}, "bester-pdqn is single-pass"),
    ],
)
def test_bad_settings_give_one_line_errors(sets, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(")) as err:
        bester_config(**sets)
    assert "\n" not in str(err.value)


def test_the_new_fields_survive_config_json_and_leave_every_preset_as_it_was():
    config = bester_config(param_init=BIAS, param_init_weights=WEIGHTS, reward_scale=0.02)
    again = TrainConfig.from_json(json.loads(json.dumps(config.to_json())))
    assert again == config and again.param_init_weights == WEIGHTS
    assert config.relation_kernels == 0 and config.trr_weight == 0.0
    default = TrainConfig()
    assert default.update_schedule == "episode" and default.reward_scale == 1.0
    assert default.final_evaluations == default.eval_episodes


@pytest.mark.slow
def test_mpdqn_learns_the_probe_bandit_on_the_step_schedule():
    sets = dict(
        episodes=1000,
        update_schedule="step",
        warmup_episodes=0,
        warmup_transitions=32,
        batch_size=32,
        lr_critic=1e-2,
        lr_actor=1e-3,
        lr_schedule="constant",
        tau=0.1,
        tau_actor=0.01,
        eps_decay=2e-3,
        eps_end=0.05,
        policy_hidden=(32,),
        critic_hidden=(32,),
        eval_every=200,
        eval_episodes=20,
        chunk_episodes=500,
    )
    config = resolve("probe", "bester-mpdqn", "smoke", sets, {"num_agents": 1, "num_neighbors": 0})
    trainer = Trainer(config)
    state = trainer.init([0, 1])
    for _ in range(2):
        state, metrics = trainer.train_chunk(state, config.chunk_episodes)
    np.testing.assert_array_equal(state.seeds.agent.steps, 1000 - 32 + 1)  # one per step
    best = trainer.env.optimum[2]
    assert np.all(np.asarray(metrics["test_reward"][-1]) >= 0.95 * best)
