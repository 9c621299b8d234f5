"""Platform (envs_jax/platform.py): conformance with the original (cycraig/gym-platform, recorded
noiseless trajectories), its return distributions with noise on, robustness to extreme actions
under AutoReset, and hand-computed cases (docs/platform.md)."""

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from env_invariants import check_contract
from scipy import stats

import envs_jax
from envs_jax import AutoReset, ConfigError, HybridAction

FIXTURES = Path(__file__).parent / "fixtures" / "pamdp"
CASES = sorted(FIXTURES.glob("platform-*.json"))
NOISELESS = dict(enemy_noise=0.0, player_noise=0.0, hop_dev=0.0, leap_dev=0.0)
STATE_FIELDS = ("player_pos", "player_vel", "enemy_pos", "enemy_dx")
KEY = jax.random.PRNGKey(0)
TOL = 1e-6
# compiled once per dtype and shared by the tests below (a compile costs ~1 s)
QUIET = envs_jax.make("platform", **NOISELESS)
QUIET_STEP = jax.jit(QUIET.step)


@pytest.fixture
def x64():
    """float64 for the body of one test only: the context does not leak into other tests."""
    with jax.enable_x64(True):
        yield


def one_action(kind, param, dtype=jnp.float32):
    """HybridAction of the single agent with `param` in column `kind` (the others 0)."""
    p = jnp.zeros((1, 3), dtype).at[0, jnp.clip(kind, 0, 2)].set(param)
    return HybridAction(kind=jnp.asarray(kind, jnp.int32).reshape(1), param=p)


def with_state(env, **fields):
    """A reset state with `fields` (numpy / lists) set by state.replace, in the env dtype."""
    _, s = env.reset(KEY)
    return s.replace(**{k: jnp.asarray(v, s.player_pos.dtype) for k, v in fields.items()})


INFO = ("terminated", "substeps", "success")


def replay(env):
    """A jitted scan of env.step over (kinds i32[T], params f[T]) from a state: per step the
    state, features, obs, reward, done, terminated, substeps and success."""

    def run(state, kinds, params):
        def body(s, x):
            kind, param = x
            obs, s, reward, done, info = env.step(KEY, s, one_action(kind, param, param.dtype))
            out = (s, env.features(s), obs, reward, done, *(info[k] for k in INFO))
            return s, out

        return jax.lax.scan(body, state, (kinds, params))[1]

    return jax.jit(run)


QUIET_REPLAY = replay(QUIET)
# found by a beam search over a grid of actions, noise off
PERFECT = [(0, 30), (1, 336), (0, 2), (1, 576), (1, 288), (1, 288), (0, 2), (1, 576), (0, 4)]
HORIZON = len(PERFECT)  # every replay is padded to this many steps: one program for all


# CONFORMANCE with the original, noise off (x64: every op is the original's float64 op)
def test_recorded_trajectories_step_for_step(x64):
    assert len(CASES) >= 4, CASES
    env, run = QUIET, QUIET_REPLAY
    for path in CASES:
        case = json.loads(path.read_text())
        steps = case["steps"]
        s0 = with_state(env, **case["initial"]["state"])
        np.testing.assert_allclose(env.features(s0), case["initial"]["obs"], atol=TOL)
        pad = HORIZON - len(steps)
        kinds = jnp.asarray([r["kind"] for r in steps] + [0] * pad, jnp.int32)
        params = jnp.asarray([r["param"] for r in steps] + [0.0] * pad, jnp.float64)
        states, feats, obs, reward, done, terminated, substeps, success = jax.device_get(
            run(s0, kinds, params)
        )
        assert obs.dtype == np.float64 and reward.dtype == np.float64
        for t, rec in enumerate(steps):
            where = f"{path.name} step {t}"
            for name in STATE_FIELDS:
                got = getattr(states, name)[t]
                np.testing.assert_allclose(got, rec["state"][name], atol=TOL, err_msg=where)
            np.testing.assert_allclose(feats[t], rec["obs"], atol=TOL, err_msg=where)
            want_obs = 2 * np.asarray(rec["obs"]) - 1  # Bester et al.'s ScaledStateWrapper
            np.testing.assert_allclose(obs[t], want_obs[None], atol=TOL, err_msg=where)
            assert obs[t, 0, -1] == -1.0, where
            np.testing.assert_allclose(reward[t], [rec["reward"]], atol=TOL, err_msg=where)
            assert substeps[t] == rec["substeps"], (where, substeps[t], rec["substeps"])
            assert done[t] == terminated[t] == rec["terminal"] and not success[t], where
        assert steps[-1]["terminal"] and not any(r["terminal"] for r in steps[:-1])


# DISTRIBUTION of returns with the default noise (the original's random numbers are not ours)
def open_loop_returns(env, kinds, params, max_actions, episodes=1000, seed=0):
    """Returns of `episodes` vmapped episodes of the open-loop policy that cycles through
    (kinds, params), at most `max_actions` actions each (and at most max_steps)."""

    def episode(key, kinds, params, max_actions):
        _, s = env.reset(key)

        def cond(carry):
            i, _, _, done, _ = carry
            return ~done & (i < max_actions)

        def body(carry):
            i, s, ret, _, key = carry
            key, sub = jax.random.split(key)
            j = i % kinds.shape[0]
            _, s, r, done, _ = env.step(sub, s, one_action(kinds[j], params[j]))
            return i + 1, s, ret + r[0], done, key

        init = (jnp.zeros((), jnp.int32), s, jnp.zeros(()), jnp.zeros((), bool), key)
        return jax.lax.while_loop(cond, body, init)[2]

    run = jax.jit(jax.vmap(episode, in_axes=(0, None, None, None)))
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    return np.asarray(run(keys, jnp.asarray(kinds), jnp.asarray(params, jnp.float32), max_actions))


# fixtures/pamdp/README.md: run 10, run 10, leap 430 repeated, 10 actions at most; hop 300 repeated
POLICIES = {
    "platform/run10-leap430": ([0, 0, 2], [10.0, 10.0, 430.0], 10),
    "platform/hop300": ([1, 1, 1], [300.0, 300.0, 300.0], 200),
}


def test_open_loop_returns_match_the_original_in_distribution():
    recorded = json.loads((FIXTURES / "returns-101.json").read_text())
    env = envs_jax.make("platform")
    for name, (kinds, params, most) in POLICIES.items():
        ours, theirs = open_loop_returns(env, kinds, params, most), np.asarray(recorded[name])
        assert ours.shape == theirs.shape == (1000,)
        result = stats.ks_2samp(ours, theirs)
        assert result.pvalue > 0.01, (name, result, ours.mean(), theirs.mean())


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, wrong",
    [
        ("platform/hop300", dict(enemy_noise=1.0)),
        ("platform/hop300", dict(hop_dev=0.5)),
        ("platform/run10-leap430", dict(player_noise=0.25)),
        ("platform/run10-leap430", dict(leap_dev=2.0)),
    ],
)
def test_the_distribution_test_detects_a_noise_off_by_two(name, wrong):
    # measured when written: p < 1e-13 for each (with the right noise p = 0.20 and 0.43)
    kinds, params, most = POLICIES[name]
    ours = open_loop_returns(envs_jax.make("platform", **wrong), kinds, params, most)
    recorded = json.loads((FIXTURES / "returns-101.json").read_text())[name]
    assert stats.ks_2samp(ours, recorded).pvalue < 1e-6


# ROBUSTNESS: random and extreme actions, vmapped, under AutoReset
F32_MAX = float(np.finfo(np.float32).max)
SPECIAL = [math.nan, math.inf, -math.inf, 1e30, -1e30, F32_MAX, -F32_MAX, 0.0, -1.0, 1e-45]
KINDS = [-(2**31), -1, 0, 1, 2, 3, 2**31 - 1]


def test_extreme_actions_keep_the_state_finite_and_in_the_field():
    env = AutoReset(envs_jax.make("platform"))
    c, batch, steps = env.config, 1000, 100
    high = jnp.asarray(env.param_high)

    def random_action(key):
        k1, k2, k3, k4, k5 = jax.random.split(key, 5)
        kind = jnp.where(
            jax.random.bernoulli(k1, 0.2),
            jax.random.choice(k2, jnp.asarray(KINDS, jnp.int32)),
            jax.random.randint(k2, (), 0, 3),
        )
        param = jax.random.uniform(k3, (1, 3), minval=-0.5, maxval=1.5) * high
        special = jax.random.choice(k4, jnp.asarray(SPECIAL, jnp.float32), (1, 3))
        param = jnp.where(jax.random.bernoulli(k5, 0.2, (1, 3)), special, param)
        return HybridAction(kind=kind.reshape(1), param=param)

    def run(key):
        _, s = env.reset(key)

        def body(s, key):
            k_act, k_step = jax.random.split(key)
            obs, s2, reward, done, info = env.step(k_step, s, random_action(k_act))
            leaves = [obs, reward, info["final_obs"], *jax.tree.leaves(s2)]
            finite = jnp.all(jnp.asarray([jnp.all(jnp.isfinite(x)) for x in leaves]))
            fresh = (s2.t == 0) & jnp.all(s2.player_pos == jnp.asarray([0.0, c.platform_height]))
            return s2, dict(
                finite=finite,
                obs_in_range=jnp.all(jnp.abs(obs) <= 1) & jnp.all(jnp.abs(info["final_obs"]) <= 1),
                pos=s2.player_pos,
                vel=s2.player_vel,
                enemy_x=s2.enemy_pos[:, 0],
                enemy_dx=s2.enemy_dx,
                substeps=info["substeps"],
                done=done,
                reset_ok=~done | fresh,
                success=info["success"],
                terminated=info["terminated"],
            )

        return jax.lax.scan(body, s, jax.random.split(key, steps))[1]

    out = jax.device_get(jax.jit(jax.vmap(run))(jax.random.split(KEY, batch)))
    assert out["finite"].all() and out["obs_in_range"].all()  # every feature lies in [0, 1]
    x, y = out["pos"][..., 0], out["pos"][..., 1]
    assert (x >= 0).all() and (x <= c.total_width).all(), (x.min(), x.max())
    # below the tops by at most one sub-step's fall; above by at most the higher jump's apex
    apex = max(c.hop_dy, c.leap_dy) ** 2 / (2 * c.gravity) + c.max_dy * c.dt
    assert (y >= c.platform_height - c.max_dy * c.dt).all(), y.min()
    assert (y <= c.platform_height + apex).all(), y.max()
    assert (out["vel"][..., 0] >= 0).all() and (np.abs(out["vel"][..., 1]) <= c.max_dy).all()
    assert (out["vel"][..., 0] <= c.max_dx).all()
    left = np.asarray(c.platform_x[:2])
    right = left + np.asarray(c.platform_width[:2]) - c.enemy_size[0]
    assert ((out["enemy_x"] >= left) & (out["enemy_x"] <= right)).all()
    assert (np.abs(out["enemy_dx"]) <= c.enemy_speed).all()
    # the sub-step bound is never reached in play (the longest macro-action is a hop: 144)
    assert 1 <= out["substeps"].min() and out["substeps"].max() <= 144 < c.max_substeps
    assert out["reset_ok"].all()
    assert out["done"].sum() > batch  # the invariants were exercised over many episodes
    assert (out["success"] <= out["terminated"]).all()


def test_the_substep_bound_stops_a_fall_from_a_hand_set_height(x64):
    c = QUIET.config
    s = with_state(QUIET, player_pos=[300.0, 5000.0])  # over the gap, far up: falls for long
    _, s2, _, done, info = QUIET_STEP(KEY, s, one_action(1, 100.0, jnp.float64))
    assert int(info["substeps"]) == c.max_substeps and not bool(done)
    assert float(s2.player_pos[1]) > 40.0  # still in the air: the next step goes on falling


# BY HAND (noise off, float64)
def test_one_run_on_flat_ground_by_hand(x64):
    env, p = QUIET, 17.5
    c = env.config
    _, s = env.reset(KEY)
    obs, s2, reward, done, info = QUIET_STEP(KEY, s, one_action(0, p, jnp.float64))
    x, vx, ex, edx = 0.0, 0.0, 230.0, -30.0  # enemy 1 starts at its walk's right end, 230
    for _ in range(20):  # 1.0 / 0.05 sub-steps
        vx = min(vx + min(p / c.dt, c.max_ddx) * c.dt, c.max_dx_on)
        x, vx = x + vx * c.dt, vx * c.velocity_decay
        edx = edx if 0 < ex < 230 else -edx  # turns round unless strictly inside its walk
        ex = min(max(ex + edx * c.dt, 0.0), 230.0)
    assert int(info["substeps"]) == 20 and not bool(done)
    np.testing.assert_allclose(s2.player_pos, [x, 40.0], rtol=1e-12)
    np.testing.assert_allclose(s2.player_vel, [vx, 0.0], rtol=1e-12)
    np.testing.assert_allclose(reward, [x / 1035.0], rtol=1e-12)
    np.testing.assert_allclose(s2.enemy_pos[0], [ex, 40.0], rtol=1e-12)
    assert ex == 230.0 - 19 * 1.5 and edx == -30.0  # the first sub-step only turned it round
    np.testing.assert_array_equal(s2.enemy_pos[1], [730.0, 40.0])  # the far enemy froze
    assert s2.t == 1 and obs.shape == (1, 9)
    want = [(x + 20) / 1055, vx / 100, ex / 1035, 0.0, 250 / 275, 1.0, 225 / 235, 0.0, 0.0]
    np.testing.assert_allclose(env.features(s2), want, rtol=1e-12)
    np.testing.assert_allclose(obs, 2 * np.asarray(want)[None] - 1, rtol=1e-12)


def test_parameters_clip_like_the_original_and_hop_impulse_saturates(x64):
    _, s = QUIET.reset(KEY)

    def after(kind, param):
        out = QUIET_STEP(KEY, s, one_action(kind, param, jnp.float64))
        return jax.device_get(out[1].player_pos)

    np.testing.assert_array_equal(after(1, 1e9), after(1, 720.0))  # np.clip to the range
    np.testing.assert_array_equal(after(1, math.inf), after(1, 720.0))
    np.testing.assert_array_equal(after(2, -5.0), after(2, 0.0))
    np.testing.assert_array_equal(after(0, math.nan), after(0, 0.0))  # ours: NaN -> low
    np.testing.assert_array_equal(after(7, 100.0), after(2, 100.0))  # ours: kinds clipped
    assert after(0, 0.0)[0] == 0.0 and after(2, 100.0)[0] > after(2, 50.0)[0] > 0
    # the quirk: from rest dx0 = param/(2·35/9.8 + 1) is cut to max_ddx·dt = 30 at param ≈ 244
    np.testing.assert_array_equal(after(1, 300.0), after(1, 720.0))
    assert after(1, 200.0)[0] < after(1, 300.0)[0]


def test_reaching_the_right_edge_is_a_success_with_the_rest_of_the_progress(x64):
    s = with_state(QUIET, player_pos=[1000.0, 40.0])  # on platform 3 (985 to 1035)
    _, s2, reward, done, info = QUIET_STEP(KEY, s, one_action(0, 30.0, jnp.float64))
    assert bool(info["success"]) and bool(info["terminated"]) and bool(done)
    assert int(info["substeps"]) < 20 and float(s2.player_pos[0]) == 1035.0
    np.testing.assert_allclose(reward, [35.0 / 1035.0], rtol=1e-12)


@pytest.mark.parametrize("y, landed", [(39.0, True), (25.0, False)])
def test_a_fall_onto_a_platform_edge_is_pushed_out_the_shorter_way(x64, y, landed):
    # half over platform 2's left edge (475): out along x is 10 px, along y is 40 − y' px
    s = with_state(QUIET, player_pos=[465.0, y], player_vel=[0.0, -5.0])
    _, s2, _, done, info = QUIET_STEP(KEY, s, one_action(1, 300.0, jnp.float64))
    y_next = y + (-5.0 - 9.8 * 0.05) * 0.05  # one sub-step of `fall`
    assert int(info["substeps"]) == 1 and bool(done) != landed
    want = [465.0, 40.0] if landed else [455.0, y_next]  # pushed up onto it, or out to its left
    np.testing.assert_allclose(s2.player_pos, want, rtol=1e-12)
    np.testing.assert_array_equal(s2.player_vel, [0.0, 0.0 if landed else -5.49])
    assert bool(QUIET.on_platform(s2)) == landed


def test_a_perfect_episode_returns_one(x64):
    kinds = jnp.asarray([k for k, _ in PERFECT], jnp.int32)
    params = jnp.asarray([p for _, p in PERFECT], jnp.float64)
    _, s0 = QUIET.reset(KEY)
    *_, reward, done, terminated, _, success = jax.device_get(QUIET_REPLAY(s0, kinds, params))
    np.testing.assert_allclose(reward.sum(), 1.0, atol=1e-12)
    assert (reward > 0).all()  # progress on every step
    assert done.tolist() == terminated.tolist() == success.tolist() == [False] * 8 + [True]


def test_time_limit_truncates_a_player_that_stands_still():
    env = envs_jax.make("platform")
    step = jax.jit(env.step)
    s = with_state(env, t=197)
    for t in range(198, 201):  # run 0: the player stays at x = 0; enemy 1 is still far away
        obs, s, reward, done, info = step(jax.random.fold_in(KEY, t), s, one_action(0, 0.0))
        check_contract(env, *map(np.asarray, (obs, reward, done)), jax.device_get(info), t)
        assert bool(info["truncated"]) == bool(done) == (t == 200) and not info["terminated"]
        assert info["substeps"].dtype == jnp.int32 and info["substeps"] == 20
        assert info["success"].shape == () and not info["success"]
        assert float(reward[0]) == 0.0 and float(s.player_pos[0]) == 0.0 and s.t == t


def test_contract_attributes_and_dtypes():
    env = envs_jax.make("platform")
    assert (env.num_agents, env.obs_dim, env.num_kinds, env.max_steps) == (1, 9, 3, 200)
    assert env.kind_names == ("run", "hop", "leap") and env.param_sizes == (1, 1, 1)
    np.testing.assert_array_equal(env.param_low, [0, 0, 0])
    np.testing.assert_array_equal(env.param_high, [30, 720, 430])
    assert env.kind_has_param.all() and np.isnan(env.noop_param).all()
    neighbors, mask = env.graph(env.reset(KEY)[1])
    assert neighbors.shape == mask.shape == (1, 0) and env.num_neighbors == 0
    obs, s = env.reset(KEY)
    assert obs.dtype == s.player_pos.dtype == jnp.float32 and obs[0, -1] == -1.0
    with jax.enable_x64(True):
        obs, s = env.reset(KEY)
        out = jax.eval_shape(env.step, KEY, s, one_action(1, 100.0, jnp.float64))
        floats = [obs, s.player_pos, s.player_vel, s.enemy_pos, s.enemy_dx, out[0], out[2]]
        floats += [out[1].player_pos, out[1].player_vel, out[1].enemy_pos, out[1].enemy_dx]
        assert {x.dtype for x in floats} == {jnp.dtype("float64")}


@pytest.mark.parametrize(
    "overrides, words",
    [
        (dict(max_substeps=100), ["max_substeps=100"]),  # a hop takes 144 sub-steps
        (dict(dt=0.0), ["dt > 0"]),
        (dict(param_max=(30.0, 720.0)), ["param_max"]),
        (dict(enemy_size=(20.0,)), ["enemy_size"]),
        (dict(hop_dev=-1.0), ["hop_dev >= 0"]),
        (dict(max_dx_on=150.0), ["max_dx_on <= max_dx"]),
        (dict(gap1=0.0, gap2=0.0), ["gap"]),
    ],
)
def test_bad_config_is_one_line(overrides, words):
    with pytest.raises(ConfigError) as err:
        envs_jax.make("platform", **overrides)
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), err.value
