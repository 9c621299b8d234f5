"""The pass-through layer on the P-DGN paper's Gaussian head (pdgn_jax/learner/pass_through.py,
agents.ParamAgent): with param_init / param_init_weights the head's mode starts at u(s) = W·s + b
(in [−1, 1] units, mapped to each kind's range), W and b are not trained, and without them the
head is the paper's, unchanged."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bester_helpers import Countdown, bester_config

from envs_jax.core import ConfigError
from pdgn_jax.learner.pass_through import ATANH_LIMIT
from pdgn_jax.learner.registry import make_agent

KEY = jax.random.PRNGKey(0)
BIAS = (0.1, -0.2, 0.9995)  # the last is past ATANH_LIMIT: it is held at the limit
WEIGHTS = ((0.5, 0.0, 0.0), (0.0, 0.0, 0.25), (0.0, 0.0, 0.0))
SMALL = dict(encoder_hidden=(8,), encoder_out=8, policy_hidden=(8,))


def paper_head(**sets):
    env = Countdown()
    agent = make_agent(bester_config("pdqn", **SMALL, **sets), env)
    return agent, agent.init(KEY), env


def observations(n=16):
    return jax.random.uniform(jax.random.PRNGKey(1), (n, 1, 3), jnp.float32, -1.0, 1.0)


def in_env_units(env, u):
    return env.param_low + (np.asarray(u) + 1.0) / 2.0 * (env.param_high - env.param_low)


def test_the_mode_starts_at_the_pass_through_in_each_kinds_range():
    agent, state, env = paper_head(
        param_init=BIAS, param_init_weights=WEIGHTS, param_out_init_std=0.0
    )
    obs = observations()
    u = np.asarray(obs) @ np.asarray(WEIGHTS, np.float32).T + np.asarray(BIAS, np.float32)
    expected = in_env_units(env, np.clip(u, -ATANH_LIMIT, ATANH_LIMIT))
    mode = jax.jit(agent.parameters)(state.actor, obs, *env.graph(None))[0]
    np.testing.assert_allclose(mode, expected, rtol=1e-5, atol=1e-5)
    # the greedy act proposes the same parameters
    act = jax.jit(lambda s, o: agent.act(s, o, *env.graph(None), None, KEY, 0.0, True)[0])
    np.testing.assert_allclose(act(state, obs[0]).param, expected[0], rtol=1e-5, atol=1e-5)
    # with the default small output kernel (N(0, 1e-4²)) it starts near, not at, u(s)
    near, near_state, _ = paper_head(param_init=BIAS, param_init_weights=WEIGHTS)
    gap = np.abs(jax.jit(near.parameters)(near_state.actor, obs, *env.graph(None))[0] - expected)
    assert 0 < gap.max() < 1e-2


def test_without_a_pass_through_the_head_is_the_papers():
    agent, state, env = paper_head()
    assert agent.pass_through is None
    obs = observations()
    mode = np.asarray(jax.jit(agent.parameters)(state.actor, obs, *env.graph(None))[0])
    # a Kaiming mean kernel (std √(2/fan_in) = 0.5) spreads the mode over the range
    assert np.asarray(state.actor["params"]["mean"]["kernel"]).std() > 0.1
    assert mode.std(axis=0).min() > 1e-2


def test_the_pass_through_is_config_not_a_trained_parameter():
    with_it, state, _ = paper_head(param_init=BIAS, param_init_weights=WEIGHTS)
    _, plain = paper_head()[:2]
    shapes = jax.tree.map(jnp.shape, state.actor)
    assert shapes == jax.tree.map(jnp.shape, plain.actor)


def test_a_pass_through_of_the_wrong_shape_is_refused_in_one_line():
    with pytest.raises(ConfigError, match="param_init has 2 numbers; countdown has P = 3"):
        paper_head(param_init=(0.0, 0.0))
    with pytest.raises(ConfigError, match="needs P × obs_dim = 3×3"):
        paper_head(param_init_weights=((0.0,) * 2,) * 3)
