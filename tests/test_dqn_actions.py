"""DQN's discretised action set: one action per distinct effect. The envs' no-ops (spread's
no_action and its moves of magnitude 0; engagement's accelerate 0 and turn 0) do the same thing,
so only the first of them is an action; engagement's fire at offset 0 is a real shot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from envs_jax import HybridAction
from pdgn_jax.config import make_env, resolve
from pdgn_jax.learner.agents import discrete_actions


def env_of(name):
    return make_env(resolve(name, "dqn", "smoke"))


def own(kinds, params):
    """Each action's own parameter (rows are whole HybridAction.param rows, one column per kind
    in these envs)."""
    return params[np.arange(len(kinds)), kinds]


def test_spread_keeps_no_action_once_and_drops_zero_moves():
    kinds, params = discrete_actions(env_of("spread"), 3)
    np.testing.assert_array_equal(kinds, [0, 1, 1, 2, 2, 3, 3, 4, 4])
    np.testing.assert_allclose(own(kinds, params), [0, 0.5, 1, 0.5, 1, 0.5, 1, 0.5, 1])
    # the other kinds' columns stay zero
    np.testing.assert_array_equal(np.count_nonzero(params, axis=1) <= 1, True)


@pytest.mark.parametrize(
    "bins, kinds, params",
    [
        # turn 0 is accelerate 0 (both: no change); fire at offset 0 stays
        (3, [0, 0, 0, 1, 1, 2, 2, 2], [-20, 0, 20, -5, 5, -np.pi / 4, 0, np.pi / 4]),
        # an even grid has no zero: nothing to drop
        (2, [0, 0, 1, 1, 2, 2], [-20, 20, -5, 5, -np.pi / 4, np.pi / 4]),
    ],
)
def test_engagement_keeps_one_zero_control(bins, kinds, params):
    got_kinds, got_params = discrete_actions(env_of("engagement"), bins)
    np.testing.assert_array_equal(got_kinds, kinds)
    np.testing.assert_allclose(own(got_kinds, got_params), params, rtol=1e-6, atol=1e-6)


def test_an_env_without_no_ops_keeps_the_full_grid():
    kinds, params = discrete_actions(env_of("probe"), 3)
    np.testing.assert_array_equal(kinds, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    np.testing.assert_allclose(own(kinds, params), [-1, 0, 1] * 3)


def outcomes(env, kinds, params):
    """One step from the same reset state with every agent taking (kind, param), per pair:
    (next observations, rewards) with a leading [pairs] axis."""
    key, n = jax.random.PRNGKey(0), env.num_agents

    @jax.jit
    def run(kinds, params):
        _, state = env.reset(key)

        def step(kind, param):
            action = HybridAction(
                kind=jnp.full((n,), kind, jnp.int32), param=jnp.full((n, env.num_kinds), param)
            )
            obs, _, reward, _, _ = env.step(key, state, action)
            return obs, reward

        return jax.vmap(step)(kinds, params)

    return jax.device_get(run(jnp.asarray(kinds), jnp.asarray(params, jnp.float32)))


@pytest.mark.parametrize(
    "name, different",
    [
        ("spread", [(1, 0.25)]),
        # ~5 s of engagement compile: in `make test-slow`
        pytest.param("engagement", [(2, 0.0), (0, 10.0), (1, 2.5)], marks=pytest.mark.slow),
    ],
)
def test_declared_no_ops_have_one_effect_and_the_kept_actions_differ(name, different):
    """Guards each env's `noop_param`: the (kind, parameter) pairs it declares no-ops (a kind
    without a parameter at any value) step identically, and the kept neighbours of the no-op (a
    small move, a shot at offset 0, a small control) do not."""
    env = env_of(name)
    noop = np.asarray(env.noop_param)
    same = [(k, v if env.kind_has_param[k] else 0.7) for k, v in enumerate(noop) if v == v]
    assert len(same) >= 2  # spread: 5 (no_action and the four moves at 0); engagement: 2
    pairs = same + different
    obs, reward = outcomes(env, [k for k, _ in pairs], [p for _, p in pairs])
    for i in range(1, len(same)):
        np.testing.assert_array_equal(obs[i], obs[0])
        np.testing.assert_array_equal(reward[i], reward[0])
    for i in range(len(same), len(pairs)):
        assert not (np.array_equal(obs[i], obs[0]) and np.array_equal(reward[i], reward[0]))


def test_a_kind_with_two_numbers_gets_the_grid_of_both():
    """Goal: kick-to takes (x, y), so 3 bins give its 3 × 3 grid; each shot 3 values. Rows are
    whole HybridAction.param rows, zero outside the kind's columns."""
    env = envs_jax.make("goal")
    kinds, params = discrete_actions(env, 3)
    np.testing.assert_array_equal(kinds, [0] * 9 + [1] * 3 + [2] * 3)
    low, high = np.asarray(env.param_low), np.asarray(env.param_high)
    kick = params[:9, :2]
    xs, ys = np.linspace(low[0], high[0], 3), np.linspace(low[1], high[1], 3)
    want = {(a, b) for a in xs for b in ys}
    assert {tuple(np.round(r, 4)) for r in kick} == {tuple(np.round(w, 4)) for w in want}
    assert np.all(params[:9, 2:] == 0) and np.all(params[9:, :2] == 0)
    np.testing.assert_allclose(params[9:12, 2], np.linspace(low[2], high[2], 3), rtol=1e-6)
    np.testing.assert_allclose(params[12:, 3], np.linspace(low[3], high[3], 3), rtol=1e-6)
    assert np.all(params[9:12, 3] == 0) and np.all(params[12:, 2] == 0)
