"""Robot Soccer Goal (envs_jax/goal.py): conformance with trajectories recorded from the original
(cycraig/gym-goal, noise off, tests/fixtures/pamdp/), returns in distribution with noise on,
robustness under 10⁵ random and extreme actions, and hand-computed cases (keeper projection, the
kick-to quirk and its correction, the time limit, the goal distance)."""

import functools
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
from envs_jax.goal import keeper_projection
from envs_jax.goal_dynamics import GoalConfig, goal_distance, norm_angle, substep

FIXTURES = Path(__file__).parent / "fixtures" / "pamdp"
NOISE_OFF = (("ball_rand", 0.0), ("player_rand", 0.0))  # as the fixtures were recorded
FIELDS = (
    "player_pos player_vel player_orientation keeper_pos keeper_vel keeper_orientation "
    "ball_pos ball_vel time"
).split()
# The agents' scaling, as fixtures/pamdp/README.md writes it (not taken from the env).
LOW = np.array([0, -15, -1, -1, -np.pi, 0, -15, -1, -1, -np.pi, 0, -15, -3, -3, -1, -1, -7.01])
HIGH = np.array([20, 15, 1, 1, np.pi, 20, 15, 1, 1, np.pi, 20, 15, 3, 3, 1, 1, 14.02])


@pytest.fixture
def x64():
    """float64 for the body of one test only."""
    with jax.enable_x64(True):
        yield


@functools.cache
def compiled(overrides=NOISE_OFF):
    """(env, jitted step) per config; jit re-traces by itself when x64 is toggled."""
    env = envs_jax.make("goal", **dict(overrides))
    return env, jax.jit(env.step)


def action(env, kind, numbers, dtype=None):
    """The HybridAction with `numbers` (env units) in kind's columns of the P = 4 vector."""
    param = np.zeros(env.param_dim)
    param[env.param_slice(kind)] = numbers
    return HybridAction(jnp.array([kind], jnp.int32), jnp.asarray(param[None], dtype))


def set_state(state, recorded):
    dtype = state.ball_pos.dtype
    return state.replace(
        **{k: jnp.asarray(v, jnp.int32 if k == "time" else dtype) for k, v in recorded.items()}
    )


def agent_view(raw14):
    """The README's 17 scaled features from the original's 14 values."""
    s = np.asarray(raw14, np.float64)
    keeper, ball = s[5:7], s[10:12]
    unit = (ball - keeper) / np.linalg.norm(ball - keeper)
    if keeper[0] == ball[0]:
        proj = -7.01 if keeper[1] < ball[1] else 7.01
    else:
        grad = (keeper[1] - ball[1]) / (keeper[0] - ball[0])
        proj = np.clip(grad * 20 + ball[1] - grad * ball[0], -7.01, 14.02)
    f = np.concatenate([s, unit, [proj]])
    return 2 * (f - LOW) / (HIGH - LOW) - 1


# CONFORMANCE -----------------------------------------------------------------------------------
CASES = sorted(FIXTURES.glob("goal-*.json"))


def test_fixtures_are_present():
    assert len(CASES) == 5 and (FIXTURES / "returns-101.json").is_file()


def test_matches_the_recorded_trajectories_in_float64(x64):
    env, step = compiled()
    raw = jax.jit(env.raw_observation)
    tol = dict(rtol=0, atol=1e-6)
    scored = 0
    for path in CASES:
        case = json.loads(path.read_text())
        rec = case["initial"]["state"]
        # the reset is the original's for the recorded player y
        start = env.start_state(rec["player_pos"][1])
        for name in FIELDS:
            np.testing.assert_allclose(getattr(start, name), rec[name], **tol, err_msg=name)
        state = set_state(start, rec)
        np.testing.assert_allclose(raw(state), case["initial"]["obs"], **tol)
        for t, want in enumerate(case["steps"]):
            where = f"{path.name} step {t}"
            act = action(env, want["kind"], want["param"], jnp.float64)
            obs, state, reward, done, info = step(jax.random.PRNGKey(t), state, act)
            assert obs.dtype == reward.dtype == state.ball_pos.dtype == jnp.float64, where
            for name in FIELDS:
                np.testing.assert_allclose(
                    getattr(state, name), want["state"][name], **tol, err_msg=f"{where} {name}"
                )
            np.testing.assert_allclose(raw(state), want["obs"], **tol, err_msg=where)
            np.testing.assert_allclose(obs[0], agent_view(want["obs"]), **tol, err_msg=where)
            np.testing.assert_allclose(reward, [want["reward"]], **tol, err_msg=where)
            assert int(info["substeps"]) == want["substeps"], where
            assert bool(done) == want["terminal"] == (t == len(case["steps"]) - 1), where
            assert bool(info["terminated"]) == want["terminal"] and not info["truncated"], where
            assert bool(info["success"]) == (want["reward"] == 50), where
            scored += int(info["success"])
    assert scored == 1  # case 0 ends in a goal; the others in a catch or the ball out


# DISTRIBUTION WITH NOISE ON -----------------------------------------------------------------
# fixtures/pamdp/README.md's open-loop policies: (kind, numbers) per action, the last repeated.
POLICIES = {
    "goal/kick-then-shoot-left": [(0, [10, 0]), (1, [-5])],
    "goal/shoot-right-3": [(2, [3])],
    "goal/kick5-8-12-shoot0": [(0, [5, 0]), (0, [8, 0]), (0, [12, 0]), (1, [0])],
}
HORIZON = 5  # every policy's episodes end within 4 actions (a shot always ends one)


def policy_table(env, policy):
    acts = [action(env, *policy[min(t, len(policy) - 1)]) for t in range(HORIZON)]
    return jnp.concatenate([a.kind for a in acts]), jnp.concatenate([a.param for a in acts])


@functools.cache
def episodes():
    env = envs_jax.make("goal")

    def one(key, kinds, params):
        _, s = env.reset(key)

        def body(carry, x):
            s, alive, ret, most = carry
            k, kind, param = x
            _, s, r, done, info = env.step(k, s, HybridAction(kind[None], param[None]))
            ret = ret + jnp.where(alive, r[0], 0.0)
            most = jnp.maximum(most, jnp.where(alive, info["substeps"], 0))
            return (s, alive & ~done, ret, most), None

        start = (s, jnp.ones((), bool), jnp.zeros(()), jnp.zeros((), jnp.int32))
        keys = jax.random.split(key, HORIZON)
        (_, alive, ret, most), _ = jax.lax.scan(body, start, (keys, kinds, params))
        return ret, alive, most

    return env, jax.jit(jax.vmap(one, in_axes=(0, None, None)))


@pytest.mark.parametrize("name", list(POLICIES))
def test_returns_match_the_original_in_distribution(name):
    # The key is fixed (a test that fails by chance helps nobody). Measured: pooled, our returns
    # and the original's agree (kick-then-shoot-left 20 000 vs 8 000 episodes p = 0.41,
    # shoot-right-3 100 000 vs 20 000 p = 0.13, kick5-8-12-shoot0 10 000 vs 4 000 p = 0.60), but
    # the recorded kick-then-shoot-left sample is itself off-centre (p = 0.05 against our 20 000,
    # 0.22 against the original's 8 000), so 1000 of ours give p < 0.01 against it for 1 key of
    # 0-9 (key 0, p = 0.005); keys 1-9 pass every policy, P(goal) included.
    env, run = episodes()
    recorded = np.asarray(json.loads((FIXTURES / "returns-101.json").read_text())[name])
    keys = jax.random.split(jax.random.PRNGKey(1), recorded.size)
    ret, alive, most = jax.device_get(run(keys, *policy_table(env, POLICIES[name])))
    assert not alive.any() and most.max() < env.config.max_substeps // 4, most.max()
    assert stats.ks_2samp(ret, recorded).pvalue > 0.01
    ours = int(np.sum(ret == 50))
    ci = stats.binomtest(int(np.sum(recorded == 50)), recorded.size).proportion_ci(0.99)
    assert ci.low <= ours / ret.size <= ci.high, (ours, ci)


# ROBUSTNESS -----------------------------------------------------------------------------------
SPECIAL = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, 0.0, -0.0], np.float32)
BAD_KINDS = np.array([-(2**31), -1, 3, 7, 2**31 - 1], np.int32)


def wild_actions(env, rng, shape):
    """(kind i32[*shape, 1], param f32[*shape, 1, 4]): uniform kinds and in-range parameters,
    with each kind replaced by an out-of-range one with probability 1/4, and each parameter
    equally often kept, made NaN, ±inf, ±1e30 or ±0, set to a bound, or uniform in 3× the
    range (made in numpy: the rollout's program then holds only the env)."""
    low, high = env.param_low.astype(np.float32), env.param_high.astype(np.float32)
    size = (*shape, 1, env.param_dim)
    span = 3 * (high - low)
    pool = [
        rng.uniform(low, high, size),
        rng.choice(SPECIAL, size),
        np.where(rng.random(size) < 0.5, low, high),
        rng.uniform(low - span, high + span, size),
    ]
    param = np.choose(rng.integers(0, 4, size), pool).astype(np.float32)
    kind = rng.integers(0, env.num_kinds, (*shape, 1)).astype(np.int32)
    kind = np.where(rng.random(kind.shape) < 0.25, rng.choice(BAD_KINDS, kind.shape), kind)
    return kind, param


# A step costs its batch's longest macro-action (~300 sub-steps among 10⁴ envs; the median is
# 14) plus ~0.2 ms per sub-step of loop overhead on CPU, so wide batches and few steps are
# cheapest: 10⁵ actions take ~10 s on 2 cores; the default suite runs 5000 of them.
@pytest.mark.parametrize(
    "envs, steps", [(250, 20), pytest.param(10_000, 10, marks=pytest.mark.slow, id="1e5")]
)
def test_random_and_extreme_actions_keep_the_state_finite_and_in_the_field(envs, steps):
    env = AutoReset(envs_jax.make("goal"))
    c = env.config

    def rollout(key, kinds, params):
        _, s = jax.vmap(env.reset)(jax.random.split(key, envs))

        def body(s, x):
            k, kind, param = x
            ks = jax.random.split(k, envs)
            o, s2, r, done, info = jax.vmap(env.step)(ks, s, HybridAction(kind, param))
            leaves = jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(s2)])
            out = (o, r[:, 0], done, info["terminated"], info["success"], info["substeps"])
            return s2, (*out, info["final_obs"][:, 0], jnp.all(leaves))

        return jax.lax.scan(body, s, (jax.random.split(key, steps), kinds, params))[1]

    kinds, params = wild_actions(env, np.random.default_rng(0), (steps, envs))
    obs, reward, done, terminated, success, substeps, final, finite = jax.device_get(
        jax.jit(rollout)(jax.random.PRNGKey(1), kinds, params)
    )
    assert np.isnan(params).mean() > 0.02 and (kinds > 2).mean() > 0.05  # extremes were tried
    assert finite.all() and np.isfinite(obs).all() and np.isfinite(final).all()
    assert np.isfinite(reward).all()
    assert 1 <= substeps.max() < c.max_substeps // 2  # the bound is never reached
    assert done.sum() > envs * steps / 2 and success.sum() > 0  # episodes end, some in a goal
    # the pre-reset state, read back from the last observation (float32: 1e-4 m)
    raw = LOW + (final.astype(np.float64) + 1) / 2 * (HIGH - LOW)
    ball, player, keeper = raw[..., 10:12], raw[..., 0:2], raw[..., 5:7]
    tol = 1e-4
    # while the episode runs the ball is in the field (leaving it ends the episode) ...
    live = ball[~done]
    assert (live[:, 0] >= -tol).all() and (live[:, 0] <= 20 + tol).all()
    assert (np.abs(live[:, 1]) <= 15 + tol).all()
    # ... and it leaves by at most one sub-step's move (2.7 m) plus two collision pushes (1.3 m)
    out = 2.7 + 1.3
    assert (ball[..., 0] >= -out).all() and (ball[..., 0] <= 20 + 2.44 + out).all()
    assert (np.abs(ball[..., 1]) <= 15 + out).all()
    # the original bounds only the ball; player and keeper chase it, so stay near the field
    for who in (player, keeper):
        assert (who[..., 0] >= -5).all() and (who[..., 0] <= 25).all()
        assert (np.abs(who[..., 1]) <= 20).all()
    # rewards: 50 for a goal, else −(distance to the goal mouth) at the end, 0 while playing
    assert (reward[~done] == 0).all() and ((reward == 50) == success).all()
    assert (success <= terminated).all()
    assert (
        (reward[done] == 50) | ((reward[done] <= 0) & (reward[done] >= -(7.01 + 15 + out)))
    ).all()


# CONTRACT -------------------------------------------------------------------------------------
def test_contract_attributes_and_empty_graph():
    env = envs_jax.make("goal")
    assert (env.num_agents, env.obs_dim, env.num_kinds, env.max_steps) == (1, 17, 3, 100)
    assert env.kind_names == ("kick_to", "shoot_goal_left", "shoot_goal_right")
    assert env.param_sizes == (2, 1, 1) and env.param_dim == 4 and env.num_neighbors == 0
    np.testing.assert_array_equal(env.param_low, [0, -15, -7.01, -7.01])
    np.testing.assert_array_equal(env.param_high, [40, 15, 7.01, 7.01])
    assert env.kind_has_param.all() and np.isnan(env.noop_param).all()
    assert (env.config.player_rand, env.config.ball_rand, env.config.max_substeps) == (
        0.1,
        0.05,
        1000,
    )
    np.testing.assert_allclose(env.feature_low, LOW)
    np.testing.assert_allclose(env.feature_high, HIGH)
    assert "goal" in envs_jax.names()
    obs, state = env.reset(jax.random.PRNGKey(0))
    assert obs.shape == (1, 17) and obs.dtype == jnp.float32
    neighbors, mask = env.graph(state)
    assert neighbors.shape == mask.shape == (1, 0)
    assert neighbors.dtype == jnp.int32 and mask.dtype == bool


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"ball_decay": 1.0}, ["ball_decay", "[0, 1)"]),
        ({"player_size": 0.0}, ["player_size", "> 0"]),
        ({"max_substeps": 0}, ["max_substeps"]),
        ({"catch_probability": 1.5}, ["catch_probability"]),
        ({"kick_power_dist_weight": 0.9}, ["kick_power"]),
        ({"kick_to_uses_y": 1}, ["kick_to_uses_y", "bool"]),
        ({"player_noise": 0.1}, ["player_noise", "player_rand"]),
    ],
)
def test_bad_overrides_are_one_line(overrides, words):
    with pytest.raises(ConfigError) as err:
        envs_jax.make("goal", **overrides)
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), str(err.value)


def test_autoreset_step_contract_and_a_fresh_episode():
    env = AutoReset(envs_jax.make("goal"))
    obs, state = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    shoot = action(env, 1, [0.0], jnp.float32)
    obs, state2, reward, done, info = step(jax.random.PRNGKey(1), state, shoot)  # a shot ends it
    check_contract(env, *jax.device_get((obs, reward, done, info)), "goal shot")
    assert bool(done) and int(state2.time) == 0 and info["substeps"].dtype == jnp.int32
    assert info["success"].shape == () and info["success"].dtype == bool
    assert info["final_obs"].shape == (1, 17) and not np.allclose(info["final_obs"], obs)
    np.testing.assert_array_equal(state2.ball_vel, [0, 0])  # the new episode is at rest


# HAND-COMPUTED CASES ---------------------------------------------------------------------------
def test_time_limit_ends_the_episode_unplayed(x64):
    env, step = compiled()
    state = env.start_state(3.0).replace(time=jnp.asarray(99, jnp.int32))
    obs, after, reward, done, info = step(jax.random.PRNGKey(0), state, action(env, 2, [3.0]))
    # the original's terminal rule (its flag and penalty), not a truncation to bootstrap through
    assert bool(done) and bool(info["terminated"]) and not info["truncated"]
    assert int(info["substeps"]) == 0 and int(after.time) == 100 and not info["success"]
    np.testing.assert_array_equal(after.ball_pos, state.ball_pos)  # no simulation
    np.testing.assert_allclose(reward, [-(20 - float(state.ball_pos[0]))], rtol=1e-12)
    # one step earlier the shot is played
    state = state.replace(time=jnp.asarray(98, jnp.int32))
    _, _, _, done, info = step(jax.random.PRNGKey(0), state, action(env, 2, [3.0]))
    assert bool(info["terminated"]) and not info["truncated"] and int(info["substeps"]) > 0


@pytest.mark.parametrize(
    "ball, want",
    [
        ((10.0, 0.0), 10.0),  # in front of the mouth: the distance to the goal line
        ((10.0, 10.0), math.hypot(10.0, 10.0 - 7.01)),  # beside it: to the post
        ((15.0, -12.0), math.hypot(5.0, 12.0 - 7.01)),
        ((21.0, 0.0), 0.0),  # in the goal
        ((21.0, 9.0), 9.0 - 7.01),  # behind the line above the goal
        ((21.0, -9.0), 7.01 + 9.0),  # the original's quirk below it: goal_width/2 − y
    ],
)
def test_goal_distance(ball, want, x64):
    got = goal_distance(GoalConfig(), jnp.asarray(ball, jnp.float64))
    assert float(got) == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize(
    "keeper, ball, want",
    [
        ((14.5, 2.0), (10.5, 0.0), 4.75),  # slope 1/2 from (10.5, 0): y(20) = 4.75
        ((19.0, 10.0), (10.0, 0.0), 100 / 9),  # above 7.01: only clipped at the whole width
        ((15.0, 10.0), (10.0, 0.0), 14.02),  # y(20) = 20, clipped to 14.02 (the quirk)
        ((15.0, -10.0), (10.0, 0.0), -7.01),  # y(20) = −20, clipped to −7.01
        ((12.0, -1.0), (12.0, 3.0), -7.01),  # level in x, keeper below the ball
        ((12.0, 5.0), (12.0, 3.0), 7.01),  # level in x, keeper above
    ],
)
def test_keeper_projection(keeper, ball, want, x64):
    c = GoalConfig()
    got = keeper_projection(c, jnp.asarray(keeper, jnp.float64), jnp.asarray(ball, jnp.float64))
    assert float(got) == pytest.approx(want, abs=1e-12)


def test_keeper_to_ball_unit_vector_in_the_observation(x64):
    env = envs_jax.make("goal")
    state = env.start_state(0.0).replace(
        keeper_pos=jnp.array([14.5, 2.0]), ball_pos=jnp.array([10.5, -1.0])
    )
    np.testing.assert_allclose(env.features(state)[14:16], [-0.8, -0.6], atol=1e-15)
    coincide = state.replace(ball_pos=state.keeper_pos)  # the original divides by 0 here
    np.testing.assert_array_equal(env.features(coincide)[14:16], [0.0, 0.0])


def test_norm_angle_wraps_like_the_original_loop(x64):
    def loop(a):  # gym_goal's util.norm_angle
        while a > np.pi:
            a -= 2 * np.pi
        while a < -np.pi:
            a += 2 * np.pi
        return a

    angles = [0.0, 3.0, np.pi, -np.pi, 3.5, -3.5, 7.0, -7.0, 7 * np.pi / 2, -5 * np.pi, 20.0]
    got = norm_angle(jnp.asarray(angles, jnp.float64))
    np.testing.assert_allclose(got, [loop(a) for a in angles], rtol=0, atol=1e-14)


@pytest.mark.parametrize("uses_y", [False, True])
def test_kick_to_quirk_and_its_correction(uses_y, x64):
    # The original passes only x on: kick-to (x, y) kicks towards (x, x). The kick cancels the
    # ball's velocity and adds (1 − decay)·(target − player), then the ball moves and decays.
    env = envs_jax.make("goal", player_rand=0.0, ball_rand=0.0, kick_to_uses_y=uses_y)
    c = env.config
    state = env.start_state(-4.0)
    kind, param = env.clip_params(action(env, 0, [12.0, -9.0], jnp.float64))
    target = env.target(kind[0], param[0])
    np.testing.assert_array_equal(target, [12.0, -9.0] if uses_y else [12.0, 12.0])
    after, reward, end, _ = substep(c, state, target, jnp.zeros(6), 0.0)
    want_vel = c.ball_decay * (1 - c.ball_decay) * (target - state.player_pos)
    np.testing.assert_allclose(after.ball_vel, want_vel, rtol=1e-12)
    np.testing.assert_allclose(after.ball_pos, state.ball_pos + want_vel / c.ball_decay, rtol=1e-12)
    assert not end and float(reward) == 0.0


def test_shots_aim_just_behind_the_goal_line_at_their_own_column(x64):
    env = envs_jax.make("goal")
    param = jnp.array([1.0, 2.0, -3.0, 5.0])
    np.testing.assert_array_equal(env.target(jnp.array(1), param), [20.4, -3.0])
    np.testing.assert_array_equal(env.target(jnp.array(2), param), [20.4, 5.0])


@pytest.mark.parametrize(
    "probability, gap, caught",
    [
        (1.0, 1.5, True),
        (0.4, 1.5, True),  # u_catch = 0.35 <= 0.4
        (0.3, 1.5, False),  # the draw misses
        (1.0, 6.0, False),  # a sure catch, but the ball is out of the keeper's reach (2 m)
    ],
)
def test_catch_needs_the_keeper_within_reach_and_the_draw(probability, gap, caught, x64):
    c = GoalConfig(player_rand=0.0, ball_rand=0.0, catch_probability=probability)
    env = envs_jax.make("goal")
    # the player far from the ball (it only turns), the ball at rest `gap` m from the keeper
    state = env.start_state(-10.0).replace(
        keeper_pos=jnp.array([15.0, 0.0]), ball_pos=jnp.array([15.0 - gap, 0.0])
    )
    after, reward, end, scored = substep(c, state, jnp.array([5.0, 5.0]), jnp.zeros(6), 0.35)
    keeper_to_ball = float(np.linalg.norm(np.asarray(after.keeper_pos - after.ball_pos)))
    assert (keeper_to_ball < c.catchable) == (gap < c.catchable)  # as placed, after its move
    assert bool(end) == caught and not scored
    if caught:
        assert float(reward) == pytest.approx(-(20 - float(after.ball_pos[0])), abs=1e-12)
    else:
        assert float(reward) == 0.0


def test_substep_bound_stops_a_macro_action():
    env, step = compiled((*NOISE_OFF, ("max_substeps", 3)))
    _, state = env.reset(jax.random.PRNGKey(0))
    _, after, reward, done, info = step(jax.random.PRNGKey(1), state, action(env, 1, [0.0]))
    assert int(info["substeps"]) == 3 and not done and float(reward[0]) == 0.0
    assert int(after.time) == 1  # the episode goes on with the next action


def test_every_float32_reset_starts_with_the_ball_in_reach():
    # the original's ε = 1e-12 vanishes in float32: 22 % of those resets started out of reach
    env = envs_jax.make("goal")
    start = jax.jit(jax.vmap(env.start_state))(jnp.linspace(-15, 15, 10_001, dtype=jnp.float32))
    gap = np.linalg.norm(np.asarray(start.ball_pos) - np.asarray(start.player_pos), axis=-1)
    assert start.ball_pos.dtype == jnp.float32 and (gap <= env.config.kickable).all()
    assert (gap > env.config.kickable - 1e-4).all()
