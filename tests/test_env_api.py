"""The environment contract (SPEC §3): make, attributes, AutoReset, jit/vmap, dtypes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from envs_jax import AutoReset, ConfigError, HybridAction

KEY = jax.random.PRNGKey(0)


def zero_action(env, batch=()):
    return HybridAction(
        kind=jnp.zeros((*batch, env.num_agents), jnp.int32),
        param=jnp.zeros((*batch, env.num_agents, env.num_kinds), jnp.float32),
    )


# MAKE ------------------------------------------------------------------------------------------


def test_make_applies_overrides_and_exposes_the_contract_attributes():
    env = envs_jax.make("spread", num_agents=4, num_landmarks=3, num_neighbors=1, max_steps=7)
    assert (env.num_agents, env.num_kinds, env.max_steps) == (4, 5, 7)
    assert env.obs_dim == 4 + 2 * 3 + 2 * 1
    assert env.param_low.shape == env.param_high.shape == (env.num_kinds,)
    assert np.all(env.param_low <= env.param_high)
    assert env.kind_names[0] == "no_action" and not env.kind_has_param[0]
    assert env.config.comm_radius == 0.5  # untouched defaults stay the paper's
    assert "spread" in envs_jax.names()


@pytest.mark.parametrize(
    "name, overrides, words",
    [
        ("sprad", {}, ["sprad", "spread"]),  # unknown env: names the valid envs
        ("spread", {"num_agent": 3}, ["num_agent", "num_agents", "comm_radius"]),
        ("spread", {"num_agents": "5"}, ["num_agents", "int"]),
        ("spread", {"num_agents": 5.0}, ["num_agents", "int"]),
        ("spread", {"num_agents": True}, ["num_agents", "int"]),
        ("spread", {"local_ratio": "high"}, ["local_ratio", "float"]),
        ("spread", {"local_ratio": 1.5}, ["local_ratio"]),  # well-typed but out of range
        # non-finite constants are refused for every env (spread dt=inf gave NaN positions)
        ("spread", {"dt": float("inf")}, ["dt=inf must be a finite number"]),
        ("spread", {"w_base": float("nan")}, ["w_base=nan must be a finite number"]),
        ("engagement", {"a_max": float("-inf")}, ["a_max=-inf must be a finite number"]),
    ],
)
def test_make_errors_are_one_line_naming_the_choices(name, overrides, words):
    with pytest.raises(ConfigError) as err:
        envs_jax.make(name, **overrides)
    message = str(err.value)
    assert "\n" not in message
    for word in words:
        assert word in message, (word, message)


def test_int_override_is_accepted_for_a_float_field():
    env = envs_jax.make("spread", agent_size=1)
    assert isinstance(env.config.agent_size, float) and env.config.agent_size == 1.0


# AUTORESET -------------------------------------------------------------------------------------


def test_autoreset_resets_on_done_and_keeps_the_final_observation():
    raw = envs_jax.make("spread", num_agents=3, num_landmarks=3, max_steps=3)
    env = AutoReset(raw)
    # attributes pass through
    assert (env.num_agents, env.num_kinds, env.obs_dim, env.max_steps) == (3, 5, 18 - 4, 3)
    np.testing.assert_array_equal(env.param_high, raw.param_high)
    step, raw_step = jax.jit(env.step), jax.jit(raw.step)
    action = HybridAction(kind=jnp.array([2, 4, 1]), param=jnp.full((3, 5), 0.8))
    obs, state = jax.jit(env.reset)(KEY)
    for t in range(1, 7):
        key = jax.random.fold_in(KEY, t)
        raw_out = raw_step(key, state, action)  # what the episode's last step looked like
        obs, state, reward, done, info = step(key, state, action)
        # the two programs fuse differently: equal up to float32 rounding
        np.testing.assert_allclose(reward, raw_out[2], atol=1e-6)
        np.testing.assert_allclose(info["final_obs"], raw_out[0], atol=1e-6)
        np.testing.assert_array_equal(info["final_neighbors"], raw_out[4]["neighbors"])
        np.testing.assert_array_equal(info["final_neighbor_mask"], raw_out[4]["neighbor_mask"])
        neighbors, mask = jax.jit(env.graph)(state)
        np.testing.assert_array_equal(info["neighbors"], neighbors)  # graph of the returned obs
        np.testing.assert_array_equal(info["neighbor_mask"], mask)
        assert bool(done) == (t % 3 == 0)
        if done:  # a fresh episode: t = 0, at rest, and obs describes the new state
            assert int(state.t) == 0
            np.testing.assert_array_equal(state.agent_vel, np.zeros((3, 2)))
            np.testing.assert_array_equal(obs[:, 2:4], state.agent_pos)
            assert not np.allclose(obs, info["final_obs"])
        else:
            assert int(state.t) == t % 3
            np.testing.assert_allclose(obs, raw_out[0], atol=1e-6)


# JIT, VMAP, DTYPES -------------------------------------------------------------------------------


def test_jit_vmap_over_keys_and_states_matches_single_calls():
    env = envs_jax.make("spread", num_agents=4, num_landmarks=4)
    batch = 5
    keys = jax.random.split(KEY, batch)
    obs, state = jax.jit(jax.vmap(env.reset))(keys)
    assert obs.shape == (batch, 4, env.obs_dim) and state.agent_pos.shape == (batch, 4, 2)
    action = HybridAction(
        kind=jax.random.randint(KEY, (batch, 4), 0, env.num_kinds),
        param=jax.random.uniform(KEY, (batch, 4, env.num_kinds)),
    )
    out = jax.jit(jax.vmap(env.step))(keys, state, action)
    assert out[2].shape == (batch, 4) and out[3].shape == (batch,)
    assert out[4]["neighbors"].shape == (batch, 4, 2)
    single_reset, single_step = jax.jit(env.reset), jax.jit(env.step)
    for b in (0, batch - 1):
        o, s = single_reset(keys[b])
        np.testing.assert_allclose(obs[b], o, atol=1e-6)
        a = HybridAction(kind=action.kind[b], param=action.param[b])
        o2, s2, r2, d2, i2 = single_step(keys[b], s, a)
        np.testing.assert_allclose(out[0][b], o2, atol=1e-6)
        np.testing.assert_allclose(out[1].agent_vel[b], s2.agent_vel, atol=1e-6)
        np.testing.assert_allclose(out[2][b], r2, atol=1e-6)
        np.testing.assert_array_equal(out[4]["neighbors"][b], i2["neighbors"])


def test_autoreset_scans_under_vmap():
    env = AutoReset(envs_jax.make("spread", num_agents=3, num_landmarks=3, max_steps=4))

    def run(key):
        _, state = env.reset(key)

        def body(state, key):
            _, state, reward, done, _ = env.step(key, state, env.sample_action(key))
            return state, (reward, done)

        return jax.lax.scan(body, state, jax.random.split(key, 10))[1]

    reward, done = jax.jit(jax.vmap(run))(jax.random.split(KEY, 3))
    assert reward.shape == (3, 10, 3)
    # every env ends an episode on steps 4 and 8 (1-based), and only then
    np.testing.assert_array_equal(done, np.tile(np.arange(1, 11) % 4 == 0, (3, 1)))


def _dtypes(env):
    obs, state = jax.jit(env.reset)(KEY)
    obs2, state2, reward, _, info = jax.jit(env.step)(KEY, state, zero_action(env))
    floats = [obs, state.agent_pos, state.agent_vel, state.landmark_pos, obs2, reward]
    floats += [state2.agent_pos, state2.agent_vel, info["mpe_reward"], info["local_reward"]]
    return {x.dtype for x in floats}, info["neighbors"].dtype, state2.t.dtype


def test_float32_by_default_and_float64_end_to_end_under_x64():
    env = envs_jax.make("spread", num_agents=3, num_landmarks=3)
    assert _dtypes(env) == ({jnp.dtype("float32")}, jnp.int32, jnp.int32)
    with jax.enable_x64(True):
        assert _dtypes(env) == ({jnp.dtype("float64")}, jnp.int32, jnp.int32)
    # the context does not leak: the same (already compiled) env is float32 again
    assert _dtypes(env) == ({jnp.dtype("float32")}, jnp.int32, jnp.int32)
    assert jnp.zeros(()).dtype == jnp.float32
