"""The target-engagement env (SPEC §5.2): kinematics, reallocation, observation layout, spawn
constraints, robustness and the SPEC §3 contract. Fire control: test_engagement_fire.py; Table 1
rewards: test_engagement_rewards.py; shared env and states: engagement_helpers.py."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from engagement_helpers import (
    ENV,
    KEY,
    RESET,
    SMALL,
    STEP,
    STEP_TRACES,
    TURN0,
    kill_target_0,
    make_state,
)

import envs_jax
from envs_jax import AutoReset, ConfigError, HybridAction
from envs_jax.engagement import REWARD_TERMS
from envs_jax.engagement_dynamics import authorization, unicycle_step
from envs_jax.engagement_obs import observe
from envs_jax.fire import HIT, MISS


def test_default_attributes_match_the_paper():
    env = envs_jax.make("engagement")
    assert (env.num_agents, env.obs_dim, env.num_kinds, env.max_steps) == (60, 65, 3, 400)
    assert env.kind_names == ("accelerate", "turn", "fire") and env.num_neighbors == 7
    np.testing.assert_allclose(env.param_low, [-20, -5, -math.pi / 4], rtol=1e-6)
    np.testing.assert_allclose(env.param_high, [20, 5, math.pi / 4], rtol=1e-6)
    assert env.kind_has_param.tolist() == [True, True, True]
    c = env.config
    assert (c.target_hp, c.demand, c.num_obstacles, c.map_size) == (
        (500, 200, 200),
        (10, 15, 20),
        4,
        50.0,
    )
    assert (c.dt, c.comm_radius, c.target_radius, c.hit_range) == (0.05, 3.0, 1.5, 5.0)
    assert (c.v_min, c.v_max, c.r_min) == (5.0, 10.0, 0.2)


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"target_hp": (1, 2)}, ["target_hp", "num_targets=3"]),
        ({"num_targets": 2}, ["target_hp", "demand"]),
        ({"demand": (1, 2, 3, 4)}, ["demand"]),
        ({"rally_point": "north"}, ["rally_point", "centroid", "center"]),
        ({"v_min": 12.0}, ["v_min"]),
        ({"num_agent": 5}, ["num_agent", "num_agents"]),
        ({"mission": 1}, ["mission", "bool"]),
        ({"buffer_boundary": 0.0}, ["buffer_boundary", "> 0"]),
        ({"buffer_obstacle": 0.0}, ["buffer_obstacle"]),
        ({"buffer_uav": -1.0}, ["buffer_uav"]),
        ({"buffer_uav": float("nan")}, ["buffer_uav"]),
        ({"collision_floor": 0.0}, ["collision_floor", "> 0"]),
        ({"a_max": -1.0}, ["a_max=-1.0", ">= 0"]),  # found by tests/test_env_properties.py
        ({"omega_max": -5.0}, ["omega_max"]),
        ({"aim_max": -0.1}, ["aim_max"]),
        ({"clearance_reading": "exact"}, ["clearance_reading", "continuous", "literal"]),
        ({"obs_frame": "body"}, ["obs_frame='body'", "world", "ego"]),
    ],
)
def test_config_errors_are_one_line(overrides, words):
    with pytest.raises(ConfigError) as err:
        envs_jax.make("engagement", **overrides)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_step_outputs_shapes_and_the_stored_graph():
    obs, s = RESET(KEY)
    assert obs.shape == (6, ENV.obs_dim) and obs.dtype == jnp.float32
    assert ENV.obs_dim == 65
    nb, mask = ENV.graph(s)
    assert nb.shape == mask.shape == (6, 7) and nb.dtype == jnp.int32
    a = ENV.sample_action(KEY)
    obs2, s2, r, done, info = STEP(KEY, s, a)
    assert obs2.shape == (6, 65) and r.shape == (6,) and done.shape == () and done.dtype == bool
    for k in ("terminated", "truncated", "reallocated", "rally"):
        assert info[k].shape == () and info[k].dtype == bool
    nb2, mask2 = ENV.graph(s2)
    np.testing.assert_array_equal(info["neighbors"], nb2)
    np.testing.assert_array_equal(info["neighbor_mask"], mask2)
    # the state keeps the graph of its observation (B_i of the next step's coordinated reward)
    np.testing.assert_array_equal(s2.neighbors, nb2)
    np.testing.assert_array_equal(s2.neighbor_mask, mask2)
    np.testing.assert_array_equal(s.neighbors, nb)
    assert int(s2.t) == 1


def test_float64_end_to_end_under_x64():
    # eval_shape traces reset and step under x64 without compiling them again
    with jax.enable_x64(True):
        obs, s = jax.eval_shape(ENV.reset, KEY)
        a = jax.eval_shape(ENV.sample_action, KEY)
        obs2, s2, r, _, info = jax.eval_shape(ENV.step, KEY, s, a)
    floats = [obs, obs2, r, s2.agent_pos, s2.agent_speed, s2.target_pos, s2.obstacle_radius]
    floats += [info[k] for k in REWARD_TERMS]
    assert {x.dtype for x in floats} == {jnp.dtype("float64")}
    assert s2.target_hp.dtype == s2.assignment.dtype == jnp.int32
    assert jnp.zeros(()).dtype == jnp.float32


def test_no_retrace_when_targets_die():
    # Feeding step's own output back in, across both destructions and past the end, must reuse
    # the one trace: the state keeps its shapes, dtypes and weak types when targets die.
    s, fire = kill_target_0(ENV)
    s = s.replace(target_hp=jnp.array([1, 1]), target_pos=jnp.array([[13.0, 10.0], [10.0, 13.0]]))
    s = ENV.with_graph(s)
    STEP(KEY, s, fire)  # traced here at the latest
    before = len(STEP_TRACES)
    _, s, *_ = STEP(KEY, s, fire)
    assert s.target_alive.tolist() == [False, True]
    s = ENV.with_graph(
        s.replace(
            agent_pos=s.agent_pos.at[0].set((10.0, 10.0)),
            agent_heading=s.agent_heading.at[0].set(math.pi / 2),
        )
    )
    _, s, _, _, info = STEP(KEY, s, fire)
    assert s.target_alive.tolist() == [False, False] and bool(info["terminated"])
    STEP(KEY, s, ENV.sample_action(KEY))
    assert len(STEP_TRACES) == before


# KINEMATICS (Eq. 9-10) ---------------------------------------------------------------------------


def test_unicycle_order_and_bounds_by_hand():
    c = ENV.config
    pos = jnp.array([[10.0, 10.0], [20.0, 20.0], [30.0, 30.0]])
    speed = jnp.array([5.0, 9.0, 6.0])
    heading = jnp.array([0.0, 0.0, 1.0])
    accel = jnp.array([20.0, 1e6, -1e6])
    omega = jnp.array([2.0, -1e6, 0.0])
    p, v, th = unicycle_step(pos, speed, heading, accel, omega, c)
    # v first: 5 + 20·0.05 = 6; 9 + 1 → 10 (a clipped to 20); 6 − 1 → 5 (v_min)
    np.testing.assert_allclose(v, [6.0, 10.0, 5.0], rtol=1e-6)
    # then θ: ω clipped to min(5, v/0.2) = 5
    np.testing.assert_allclose(th, [0.1, -0.25, 1.0], rtol=1e-6)
    # then the position with the new v and θ
    want = np.array(pos) + (np.array(v) * np.stack([np.cos(th), np.sin(th)]) * 0.05).T
    np.testing.assert_allclose(p, want, rtol=1e-6)


def test_turn_rate_bound_v_over_rmin_is_active_when_smaller():
    # With R_min = 2 the bound v/R_min = 2.5..5 rad/s is tighter than ω_max = 5.
    env = envs_jax.make("engagement", **{**SMALL, "r_min": 2.0})
    rng = np.random.default_rng(0)
    n = 1000
    pos = jnp.asarray(rng.uniform(10, 40, (n, 2)), jnp.float32)
    speed = jnp.asarray(rng.uniform(5, 10, n), jnp.float32)
    heading = jnp.asarray(rng.uniform(-3, 3, n), jnp.float32)
    accel = jnp.asarray(rng.uniform(-50, 50, n), jnp.float32)
    omega = jnp.asarray(rng.uniform(-50, 50, n), jnp.float32)
    p, v, th = unicycle_step(pos, speed, heading, accel, omega, env.config)
    assert float(v.min()) >= 5.0 and float(v.max()) <= 10.0
    turned = np.abs(np.asarray(rw_wrap(th - heading))) / 0.05
    assert np.all(turned <= np.asarray(v) / 2.0 + 1e-3)
    assert np.any(turned > 2.4)  # the bound is reached, not merely respected


def rw_wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def test_kinds_not_chosen_are_zero():
    s = make_state(speed=[7.0] * 6, heading=[0.5] * 6)
    # accelerate with a = 10: θ unchanged; turn with ω = 2: v unchanged; fire: neither
    a = HybridAction(jnp.array([0, 1, 2, 0, 1, 2]), jnp.tile(jnp.array([[10.0, 2.0, 0.3]]), (6, 1)))
    _, s2, _, _, _ = STEP(KEY, s, a)
    np.testing.assert_allclose(s2.agent_speed, [7.5, 7, 7, 7.5, 7, 7], rtol=1e-6)
    np.testing.assert_allclose(s2.agent_heading, [0.5, 0.6, 0.5, 0.5, 0.6, 0.5], rtol=1e-6)


def test_agents_are_kept_in_the_map_and_turned_back():
    s = make_state(agents={0: (49.95, 20.0), 1: (20.0, 0.05)}, heading=[0.3, -1.2, 0, 0, 0, 0])
    _, s2, *_ = STEP(KEY, s, TURN0)
    assert float(s2.agent_pos[0, 0]) == pytest.approx(49.9)
    assert math.cos(float(s2.agent_heading[0])) < 0  # now flying back into the map
    assert float(s2.agent_pos[1, 1]) == pytest.approx(0.1)
    assert math.sin(float(s2.agent_heading[1])) > 0


# REALLOCATION (Algorithm 2; the mission rally: test_engagement_motion.py) ---------------------


def test_a_destroyed_target_triggers_exactly_one_reallocation():
    s, fire = kill_target_0(ENV)
    flags = []
    _, s, _, _, info = STEP(KEY, s, fire)
    flags.append(bool(info["reallocated"]))
    assert s.target_alive.tolist() == [False, True] and not bool(info["terminated"])
    # every agent authorised for target 1 (types 0, 1) now holds it; type 2 has none left
    assert s.assignment.tolist() == [1, 1, 1, 1, -1, -1]
    for t in range(5):
        _, s, r, _, info = STEP(jax.random.fold_in(KEY, t), s, fire)  # still firing
        flags.append(bool(info["reallocated"]))
        assert np.all(np.isfinite(r))
    assert flags == [True] + [False] * 5


def test_no_reallocation_without_a_destruction():
    s = make_state(assignment=jnp.array([0, 0, 0, 1, 0, 0]))
    _, s2, _, _, info = STEP(KEY, s, TURN0)
    assert not bool(info["reallocated"]) and s2.assignment.tolist() == [0, 0, 0, 1, 0, 0]


def test_terminated_state_keeps_stepping_finitely():
    s, fire = kill_target_0(ENV)
    s = s.replace(target_hp=jnp.array([1, 0]), target_alive=jnp.array([True, False]))
    _, s, r, done, info = STEP(KEY, s, fire)
    assert bool(info["terminated"]) and bool(done) and not bool(info["reallocated"])
    for t in range(3):
        obs, s, r, done, info = STEP(jax.random.fold_in(KEY, t), s, ENV.sample_action(KEY))
        assert bool(info["terminated"]) and np.all(np.isfinite(obs)) and np.all(np.isfinite(r))


# OBSERVATION -------------------------------------------------------------------------------------


def _rows_state(heading0: float):
    """Three agents near (10, 10), two targets, two obstacles; agent 0 heading `heading0`."""
    s = make_state(
        agents={0: (10.0, 10.0), 1: (11.0, 10.0), 2: (10.0, 12.0)},
        heading=[heading0, -1.0, 3.0, 0, 0, 0],
        speed=[6.0, 8.0, 5.0, 5, 5, 5],
        targets=[(20.0, 10.0), (10.0, 30.0)],
        target_vel=jnp.array([[0.0, 2.0], [0.0, 0.0]]),
        assignment=jnp.array([0, 0, 0, 1, 1, 1]),
    )
    return s.replace(
        obstacle_pos=jnp.array([[10.0, 5.0], [4.0, 10.0]]), obstacle_radius=jnp.array([1.0, 3.0])
    )


def test_observation_rows_by_hand():
    s = _rows_state(0.5)
    nb, mask = ENV.graph(s)
    obs_fn = jax.jit(lambda s, nb, mask: observe(ENV.config, s, nb, mask))
    obs = np.asarray(obs_fn(s, nb, mask))
    rows = obs[0].reshape(13, 5)
    L = 50.0
    np.testing.assert_allclose(rows[0], [10 / L, 0, 2 / 10, 0.5, 1.5 / 5], atol=1e-6)  # target 0
    # obstacles by surface distance: (4, 10) r 3 → 3 m; (10, 5) r 1 → 4 m
    np.testing.assert_allclose(rows[1], [-6 / L, 0, 0, 0, 3 / 5], atol=1e-6)
    np.testing.assert_allclose(rows[2], [0, -5 / L, 0, 0, 1 / 5], atol=1e-6)
    np.testing.assert_allclose(rows[3], [0, 20 / L, 0, 0, 0.3], atol=1e-6)  # the other target
    np.testing.assert_array_equal(rows[4], 0)  # only one other target
    np.testing.assert_allclose(rows[5], [10 / L, 10 / L, 0.6, 0.5 / math.pi, 0.02], atol=1e-6)
    np.testing.assert_allclose(rows[6], [1 / L, 0, 0.8, -1 / math.pi, 0.02], atol=1e-6)
    np.testing.assert_allclose(rows[7], [0, 2 / L, 0.5, 3 / math.pi, 0.02], atol=1e-6)
    np.testing.assert_array_equal(rows[8:], 0)  # nobody else within R_com
    # a destroyed assigned target leaves its row empty and is not among the "other" targets
    s_dead = s.replace(target_alive=jnp.array([False, True]))
    o2 = np.asarray(obs_fn(s_dead, nb, mask))[0].reshape(13, 5)
    np.testing.assert_array_equal(o2[0], 0)
    np.testing.assert_allclose(o2[3], rows[3], atol=1e-6)


def test_the_ego_frame_observation_by_hand():
    """obs_frame="ego": agent 0 faces +y (θ = π/2), so world (x, y) reads (y, −x): ahead, left."""
    s = _rows_state(math.pi / 2)
    nb, mask = ENV.graph(s)
    ego = dataclasses.replace(ENV.config, obs_frame="ego")
    rows = np.asarray(observe(ego, s, nb, mask))[0].reshape(13, 5)
    world = np.asarray(observe(ENV.config, s, nb, mask))[0].reshape(13, 5)
    L = 50.0
    # target 0, 10 m to the east: on the right; it flies north, as the agent does: heading 0
    np.testing.assert_allclose(rows[0], [0, -10 / L, 2 / 10, 0, 1.5 / 5], atol=1e-6)
    np.testing.assert_allclose(rows[1], [0, 6 / L, 0, 0, 3 / 5], atol=1e-6)  # west: left
    np.testing.assert_allclose(rows[2], [-5 / L, 0, 0, 0, 1 / 5], atol=1e-6)  # south: behind
    np.testing.assert_allclose(rows[3], [20 / L, 0, 0, 0, 0.3], atol=1e-6)  # north, at rest
    np.testing.assert_array_equal(rows[5], world[5])  # the ego row stays absolute
    np.testing.assert_allclose(
        rows[6], [0, -1 / L, 0.8, (-1 - math.pi / 2) / math.pi, 0.02], atol=1e-6
    )
    np.testing.assert_allclose(
        rows[7], [2 / L, 0, 0.5, (3 - math.pi / 2) / math.pi, 0.02], atol=1e-6
    )
    np.testing.assert_array_equal(rows[8:], 0)
    # the aim at the assigned target's centre is atan2(y, x) of its row: −π/2, on the right
    assert math.atan2(rows[0, 1], rows[0, 0]) == pytest.approx(-math.pi / 2)


# SPAWN -------------------------------------------------------------------------------------------


def test_spawn_constraints_and_initial_allocation():
    env = envs_jax.make("engagement")
    c = env.config
    _, s = jax.jit(jax.vmap(env.reset))(jax.random.split(KEY, 32))
    pos, tp = np.asarray(s.agent_pos), np.asarray(s.target_pos)
    lo, hi = pos.min(1), pos.max(1)  # the agents' bounding box lies inside the spawn box
    assert np.all(hi - lo <= c.spawn_box) and np.all(lo >= 0) and np.all(hi <= c.map_size)
    gap = np.maximum(np.maximum(lo[:, None] - tp, tp - hi[:, None]), 0)
    assert np.all(np.linalg.norm(gap, axis=-1) >= c.target_spawn_dist - 1e-4)
    op, orad = np.asarray(s.obstacle_pos), np.asarray(s.obstacle_radius)
    assert np.all((orad >= 1) & (orad <= 3))
    assert np.all(op - orad[..., None] >= 0) and np.all(op + orad[..., None] <= c.map_size)
    d_to = np.linalg.norm(op[:, :, None] - tp[:, None], axis=-1)
    assert np.all(d_to > orad[..., None] + c.target_radius)
    d_ag = np.linalg.norm(op[:, :, None] - pos[:, None], axis=-1)
    assert np.all(d_ag > orad[..., None])  # no agent starts inside an obstacle
    np.testing.assert_array_equal(s.agent_speed, 5.0)
    assert np.std(np.asarray(s.agent_heading)) > 1.5  # uniform on [−π, π): std ≈ 1.81
    assert np.bincount(np.asarray(s.agent_type[0])).tolist() == [20, 20, 20]
    # CPPC-GS at reset: every agent holds an authorised target and every demand is met
    auth = np.asarray(authorization(s.agent_type[0], 3))
    a = np.asarray(s.assignment)
    assert np.all(auth[np.arange(60)[None, :], a])
    loads = np.stack([np.bincount(row, minlength=3) for row in a])
    assert np.all(loads >= np.array(c.demand))


# ROBUSTNESS ------------------------------------------------------------------------------------


def _extreme_action(key, n, num_kinds):
    k1, k2, k3 = jax.random.split(key, 3)
    kind = jax.random.randint(k1, (n,), -1, 5)  # also outside [0, 3): clipped
    special = jnp.array([jnp.nan, jnp.inf, -jnp.inf, 1e30, -1e30, 20.0, -20.0, 0.0])
    uniform = jax.random.uniform(k2, (n, num_kinds), minval=-100, maxval=100)
    pick = jax.random.randint(k3, (n, num_kinds), 0, 16)
    param = jnp.where(pick < 8, special[jnp.minimum(pick, 7)], uniform)
    return HybridAction(kind, param)


@pytest.mark.slow  # ~10 s; the default suite's budget (the env property tests run there too)
def test_1e5_random_hybrid_actions_stay_finite_in_the_map_and_auto_reset():
    # 128 envs × 132 steps × 6 agents ≈ 1.01e5 actions, a third of them NaN/±inf/huge, with
    # auto-reset every 40 steps and targets random-walking (default σ).
    cfg = {**SMALL, "target_accel_std": 3.0, "max_steps": 40, "target_hp": (60, 40)}
    env = AutoReset(envs_jax.make("engagement", **cfg))
    c = env.config
    batch, steps = 128, 132

    def run(key):
        _, s = env.reset(key)

        def body(s, k):
            obs, s2, r, done, info = env.step(k, s, _extreme_action(k, 6, 3))
            ok = jnp.all(jnp.isfinite(obs)) & jnp.all(jnp.isfinite(r))
            ok &= jnp.all(jnp.isfinite(s2.agent_pos)) & jnp.all(jnp.isfinite(s2.target_pos))
            inside = jnp.all((s2.agent_pos >= 0) & (s2.agent_pos <= c.map_size))
            inside &= jnp.all((s2.target_pos >= 0) & (s2.target_pos <= c.map_size))
            ok &= jnp.all(jnp.isfinite(info["final_obs"]))
            speed = (s2.agent_speed.min(), s2.agent_speed.max())
            t_speed = jnp.sqrt(jnp.sum(s2.target_vel**2, -1)).max()
            # AutoReset: an episode ends at the time limit (or earlier, if all are destroyed)
            # and the returned state is a fresh one
            ends = (done == ((s.t + 1 == c.max_steps) | info["terminated"])) & (
                jnp.where(done, s2.t == 0, s2.t == s.t + 1)
            )
            stats = (ok & ends, inside, *speed, t_speed, s2.target_hp.min(), info["fire_outcome"])
            return s2, (*stats, done)

        return jax.lax.scan(body, s, jax.random.split(key, steps))[1]

    ok, inside, vmin, vmax, tmax, hpmin, outcome, done = jax.jit(jax.vmap(run))(
        jax.random.split(KEY, batch)
    )
    assert batch * steps * 6 >= 1e5
    assert bool(ok.all()) and bool(inside.all())
    assert float(vmin.min()) >= 5.0 and float(vmax.max()) <= 10.0
    assert float(tmax.max()) <= 3.0 + 1e-4 and int(hpmin.min()) >= 0
    assert int(done.sum()) >= batch * 3  # every env auto-reset at least at steps 40, 80, 120
    counts = np.bincount(np.asarray(outcome).ravel(), minlength=4)
    assert counts[HIT] > 0 and counts[MISS] > 0  # the fire paths were exercised


@pytest.mark.slow
def test_jit_vmap_matches_single_calls():
    keys = jax.random.split(KEY, 3)
    obs, s = jax.jit(jax.vmap(ENV.reset))(keys)
    acts = jax.vmap(ENV.sample_action)(keys)
    out = jax.jit(jax.vmap(ENV.step))(keys, s, acts)
    for b in range(3):
        o, sb = RESET(keys[b])
        np.testing.assert_allclose(obs[b], o, atol=1e-5)
        ob, _, rb, _, ib = STEP(keys[b], sb, HybridAction(acts.kind[b], acts.param[b]))
        np.testing.assert_allclose(out[0][b], ob, atol=1e-5)
        np.testing.assert_allclose(out[2][b], rb, atol=1e-4)
        np.testing.assert_array_equal(out[4]["neighbors"][b], ib["neighbors"])
