"""Engagement motion (SPEC §5.2): target dynamics, the map border, the mission rally and the
neighbour cap of graph C, on hand-built states (the shared helpers: engagement_helpers.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from engagement_helpers import ENV, KEY, SMALL, STEP, TURN0, action, kill_target_0, make_state

import envs_jax
from envs_jax import engagement_rewards as rw
from envs_jax.engagement import EngagementConfig
from envs_jax.engagement_dynamics import move_targets, spawn
from envs_jax.engagement_obs import observe
from envs_jax.fire import NO_FIRE

# One mission env for the rally tests (one compile); the centroid rally point is checked apart.
MISSION = envs_jax.make("engagement", **SMALL, mission=True, rally_steps=3, rally_point="center")
MISSION_STEP = jax.jit(MISSION.step)
MOVE_TARGETS = jax.jit(move_targets, static_argnums=1)  # one compile per shape, not per op


# TARGETS (§4.1.3) --------------------------------------------------------------------------------


def test_move_targets_by_hand():
    # ENV: σ = 0 (no noise), k = 10 m/s², R_task = 1.5, buffers 5 (walls) / 2 (obstacles) /
    # 3 (UAVs), dt = 0.05, |v| ≤ 3. Each target feels one push, by construction.
    c = ENV.config
    pos = jnp.array(
        [
            [3.0, 25.0],  # 0: wall gap 1.5 -> +x 10·3.5/5 = 7
            [20.0, 20.0],  # 1: obstacle (20, 24) r 1, gap 4 − 2.5 = 1.5 -> −y 10·0.5/2 = 2.5
            [35.0, 35.0],  # 2: UAV at (37, 35), gap 2 − 1.5 = 0.5 -> −x 10·2.5/3
            [1.52, 30.0],  # 3: wall gap 0.02 -> +x 9.96, but v_x = −2.9 carries it into the wall
            [3.0, 10.0],  # 4: destroyed: frozen although inside the wall's zone
            [25.0, 46.0],  # 5: top wall gap 2.5 -> −y 5 on top of v = −3: speed clipped to 3
        ]
    )
    vel = jnp.array([[0, 0], [0, 0], [0, 0], [-2.9, 0.5], [1.0, 1.0], [0, -3.0]])
    alive = jnp.array([True, True, True, True, False, True])
    obstacles, radii = jnp.array([[20.0, 24.0], [45.0, 5.0]]), jnp.array([1.0, 1.0])
    uavs = jnp.array([[37.0, 35.0], [45.0, 20.0]])
    p, v = MOVE_TARGETS(KEY, c, pos, vel, alive, obstacles, radii, uavs)
    want_v = np.array([[0.35, 0], [0, -0.125], [-25 / 3 * 0.05, 0], [0.0, 0.5], [0, 0], [0, -3.0]])
    np.testing.assert_allclose(v, want_v, atol=1e-5)
    want_p = np.array(pos) + want_v * 0.05
    want_p[3] = [1.5, 30.025]  # clamped to x = R_task, v_x zeroed, y moves on
    want_p[4] = [3.0, 10.0]
    np.testing.assert_allclose(p, want_p, atol=1e-5)


def test_target_repulsion_ramps_linearly_in_the_buffer_zone():
    # a target at gap g from the left wall: push 10·(5 − g)/5 for g < 5, 0 beyond
    c = ENV.config
    gaps = np.array([0.0, 1.0, 2.5, 4.0, 5.0, 7.0])
    pos = jnp.asarray(np.stack([1.5 + gaps, np.full(6, 25.0)], 1), jnp.float32)
    far = jnp.array([[45.0, 45.0]])
    _, v = MOVE_TARGETS(KEY, c, pos, jnp.zeros((6, 2)), jnp.ones(6, bool), far, jnp.ones(1), far)
    accel = np.asarray(v[:, 0]) / c.dt
    np.testing.assert_allclose(accel, np.maximum(5 - gaps, 0) * 2, atol=1e-4)
    np.testing.assert_array_equal(v[:, 1], 0.0)


# MAP BORDER --------------------------------------------------------------------------------------


def test_an_agent_outside_the_border_keeps_an_inward_heading():
    # agent 0 at x = 0.05 (< r = 0.1) heading inwards at π/2 − 0.1: its step (+0.025 in x)
    # still ends outside [r, L − r], so x is clamped, but the heading must stay inward. Agent 1
    # likewise under the top wall, heading −0.1. Agent 2 steps out through the right wall: mirrored.
    heading = [math.pi / 2 - 0.1, -0.1, 0.3, 0, 0, 0]
    s = make_state(agents={0: (0.05, 20.0), 1: (30.0, 49.97), 2: (49.95, 10.0)}, heading=heading)
    _, s2, *_ = STEP(KEY, s, TURN0)
    np.testing.assert_allclose(s2.agent_pos[0, 0], 0.1, atol=1e-6)
    np.testing.assert_allclose(s2.agent_pos[1, 1], 49.9, atol=1e-5)
    want = [math.pi / 2 - 0.1, -0.1, math.pi - 0.3]
    np.testing.assert_allclose(s2.agent_heading[:3], want, atol=1e-6)


def test_spawn_keeps_agents_inside_the_border():
    # a box as large as the map: many agents are drawn within r = 0.1 of a wall
    cfg = EngagementConfig(**{**SMALL, "map_size": 10.05, "spawn_box": 10.0, "num_obstacles": 0})
    pos = jax.jit(jax.vmap(lambda k: spawn(k, cfg)["agent_pos"]))(jax.random.split(KEY, 64))
    assert float(pos.min()) >= 0.1 and float(pos.max()) <= 10.05 - 0.1 + 1e-6


# MISSION RALLY -----------------------------------------------------------------------------------


def test_mission_rally_ignores_actions_then_resumes():
    s, fire = kill_target_0(ENV)  # ENV's state: the same shapes, no second reset compile
    _, s, _, _, info = MISSION_STEP(KEY, s, fire)
    assert bool(info["reallocated"]) and not bool(info["rally"]) and int(s.rally_left) == 3
    other = action([0] * 6, [20.0] * 6)
    rally = []
    for t in range(5):
        k = jax.random.fold_in(KEY, t)
        out_a, out_b = MISSION_STEP(k, s, fire), MISSION_STEP(k, s, other)
        rally.append(bool(out_a[4]["rally"]))
        same = np.allclose(out_a[1].agent_pos, out_b[1].agent_pos)
        assert same == rally[-1]  # during the rally the given action does not matter
        if rally[-1]:
            assert np.all(np.asarray(out_a[4]["fire_outcome"]) == NO_FIRE)
        s = out_a[1]
    assert rally == [True, True, True, False, False]


def test_rally_to_the_center_converges_and_stays_in_the_map():
    # agents start at the walls and corners, two heading out of the map, all ordered to fire
    pos = [(0.3, 25.0), (49.7, 10.0), (10.0, 49.8), (40.0, 0.2), (5.0, 5.0), (45.0, 45.0)]
    s = make_state(
        agents=dict(enumerate(pos)),
        heading=[math.pi, 0.0, math.pi / 2, -math.pi / 2, -2.3, 0.8],
        targets=[(40.0, 30.0), (20.0, 40.0)],
        rally_left=jnp.array(1000, jnp.int32),
    )
    s = s.replace(obstacle_pos=jnp.array([[30.0, 10.0], [10.0, 30.0]]))
    fire = action([2] * 6, [0.0] * 6)
    dist = []
    for t in range(150):  # 7.5 s; at ≥ 5 m/s the farthest agent needs ~4.5 s to reach the centre
        _, s, _, _, info = MISSION_STEP(jax.random.fold_in(KEY, t), s, fire)
        assert bool(info["rally"]) and np.all(np.asarray(info["fire_outcome"]) == NO_FIRE)
        p = np.asarray(s.agent_pos)
        assert p.min() >= 0.1 and p.max() <= 49.9 + 1e-5
        dist.append(np.linalg.norm(p - 25.0, axis=1))
    dist = np.array(dist)
    assert dist[0].min() > 18  # they start far out
    assert dist[120:].max() < 4.0  # and stay circling near the centre (they cannot hover)


def test_rally_point_centroid_is_the_agents_mean_position():
    centroid_env = envs_jax.make("engagement", **SMALL, mission=True)
    pos = [(20.0, 20.0), (30.0, 30.0), (20.0, 30.0), (30.0, 20.0), (24.0, 25.0), (26.0, 25.0)]
    s = make_state(agents=dict(enumerate(pos)), heading=[0.0, 1.0, 2.0, 3.0, -1.0, -2.0])
    moved = s.replace(agent_pos=s.agent_pos + jnp.array([-10.0, -10.0]))  # centroid (15, 15)

    @jax.jit  # one compile for the four calls (eager ops would compile one by one)
    def controls(s, moved):
        both = (centroid_env._rally_controls, MISSION._rally_controls)
        return [jnp.stack(f(x)) for x in (s, moved) for f in both]

    centroid, center, centroid_moved, center_moved = controls(s, moved)
    np.testing.assert_allclose(centroid, center, atol=1e-5)  # the centroid is the map centre
    assert not np.allclose(centroid_moved, center_moved, atol=1e-3)


# GRAPH C: MORE THAN K AGENTS WITHIN R_COM --------------------------------------------------------


def test_more_than_seven_within_r_com_keeps_the_seven_nearest_first():
    # 9 agents: agent 0 at (20, 20) and 8 others at 0.25, 0.35, …, 0.95 m from it (all within
    # R_com = 3 and the 1 m collision radius), in a scrambled index order and spread in angle.
    order = np.array([5, 2, 8, 1, 7, 3, 6, 4])  # agent order[k] is the k-th nearest
    d = 0.25 + 0.1 * np.arange(8)
    ang = np.arange(8) * 2 * np.pi / 8
    pos = np.zeros((9, 2))
    pos[0] = (20.0, 20.0)
    pos[order] = pos[0] + d[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    n = 9
    s = make_state().replace(
        agent_pos=jnp.asarray(pos, jnp.float32),
        agent_speed=jnp.full((n,), 5.0),
        agent_heading=jnp.zeros((n,)),
        agent_type=jnp.zeros((n,), jnp.int32),
        assignment=jnp.zeros((n,), jnp.int32),
    )

    @jax.jit  # one compile (eager ops would compile one by one)
    def graph_obs_collision(s):
        s = ENV.with_graph(s)
        obs = observe(ENV.config, s, s.neighbors, s.neighbor_mask)
        return s, obs, rw.collision_reward(s.agent_pos, s.neighbors, s.neighbor_mask)

    s, obs, r = graph_obs_collision(s)
    assert s.neighbors[0].tolist() == order[:7].tolist() and bool(s.neighbor_mask[0].all())
    assert 4 not in s.neighbors[0].tolist()  # the 8th nearest (0.95 m) is cut
    # the observation's neighbour rows 6–12 follow, nearest first
    rows = np.asarray(obs)[0].reshape(13, 5)
    np.testing.assert_allclose(rows[6:, :2] * 50, pos[order[:7]] - pos[0], atol=1e-4)
    # and B_0 of the collision reward holds those 7 only: −Σ 1/D over the 7 nearest
    assert float(r[0]) == pytest.approx(-np.sum(1 / d[:7]), rel=1e-5)
