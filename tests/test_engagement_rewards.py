"""The target-engagement env's Table 1 rewards (SPEC §5.2), term by term and in total, by hand on
constructed states (tests/engagement_helpers.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from engagement_helpers import KEY, SMALL, STEP, TURN0, action, make_state

import envs_jax
from envs_jax import engagement_rewards as rw
from envs_jax.engagement import REWARD_TERMS
from envs_jax.fire import HIT, MISS, NO_FIRE


def test_reward_terms_and_total_by_hand():
    # Agent 0 at (10, 10) fires along +x at target 0 (16, 10; surface 4.5 m away): a hit. Agent 2,
    # also assigned to target 0, flies at it from the other side; agent 3 fires at nothing. An
    # obstacle (r 1) stands 2.5 m from agent 0's post-step position (10.25, 10).
    assignment = jnp.array([0, -1, 0, -1, -1, -1])
    s = make_state(
        agents={0: (10.0, 10.0), 2: (26.0, 10.0)},
        heading=[0.0, 0, math.pi, 0, 0, 0],
        targets=[(16.0, 10.0), (15.0, 45.0)],
        assignment=assignment,
    )
    s = s.replace(obstacle_pos=jnp.array([[10.25, 12.5], [45.0, 38.0]]))
    _, _, r, _, info = STEP(KEY, s, action([2, 1, 1, 2, 1, 1], [0.0] * 6))
    assert info["fire_outcome"].tolist() == [HIT, NO_FIRE, NO_FIRE, MISS, NO_FIRE, NO_FIRE]
    want = {
        "r_orientation": [0.2, 0, 0.2, 0, 0, 0],  # both head straight at the target
        "r_approach": [-0.5 * 5.75, 0, -0.5 * 9.75, 0, 0, 0],
        # continuous reading, obstacle zone [1, 3]: −5·(5 + 1 − 2·2.5)/(5 − 1)
        "r_clearance": [-1.25, 0, 0, 0, 0, 0],
        # T_0 = {0, 2} at azimuths π and 0 seen from the target: 2·(1 − cos π)/(N_d − 1 = 2)
        "r_hit": [2.0, 0, 0, 0, 0, 0],
        "r_miss": [0, 0, 0, -2.0, 0, 0],
    }
    for k in REWARD_TERMS:
        np.testing.assert_allclose(info[k], want.get(k, [0.0] * 6), atol=1e-5, err_msg=k)
    np.testing.assert_allclose(r, [0.2 - 2.875 - 1.25 + 2, 0, 0.2 - 4.875, -2, 0, 0], atol=1e-5)


def test_orientation_and_approach_by_hand():
    dtheta = jnp.array([0.0, math.pi / 4 - 1e-6, math.pi / 2, math.pi])
    r = rw.orientation_reward(dtheta, jnp.ones(4, bool))
    np.testing.assert_allclose(r, [0.2, 0.2, 0.2 * (1 - 1 / 3), 0.0], atol=1e-6)
    np.testing.assert_allclose(rw.approach_reward(jnp.array([7.0]), jnp.array([True])), [-3.5])
    # in the env, on the post-step state: agent 0 moves 0.25 m towards a target 10 m ahead of it
    s = make_state(
        agents={0: (10.0, 10.0), 1: (10.0, 20.0)},
        heading=[0.0, 0.0, 0, 0, 0, 0],
        targets=[(20.25, 10.0), (10.25, 30.0)],
        assignment=jnp.array([0, 1, 0, 1, 0, 0]),
    )
    _, _, _, _, info = STEP(KEY, s, TURN0)
    assert float(info["r_approach"][0]) == pytest.approx(-5.0, abs=1e-5)
    assert float(info["r_orientation"][0]) == pytest.approx(0.2)
    # agent 1 ends at (10.25, 20): target straight up, Δθ = π/2 -> 0.2·(1 − 1/3)
    assert float(info["r_approach"][1]) == pytest.approx(-5.0, abs=1e-5)
    assert float(info["r_orientation"][1]) == pytest.approx(0.4 / 3, abs=1e-6)


def test_collision_reward_by_hand():
    # agents 2, 3 0.5 m apart (−2 each); 4, 5 0.1 m apart (floored at 0.2: −5 each)
    agents = {2: (20.0, 10.0), 3: (20.0, 10.5), 4: (20.0, 30.0), 5: (20.0, 30.1)}
    s = make_state(agents=agents)
    _, _, _, _, info = STEP(KEY, s, TURN0)  # same heading and speed: spacing unchanged
    np.testing.assert_allclose(info["r_collision"], [0, 0, -2, -2, -5, -5], rtol=1e-4)
    # and at 1.5 m nothing
    pos = jnp.array([[0.0, 0.0], [1.5, 0.0]])
    nb, mask = envs_jax.knn_graph(pos, 7, 3.0)
    np.testing.assert_allclose(rw.collision_reward(pos, nb, mask), [0.0, 0.0])


def test_clearance_reward_by_hand():
    # obstacle radius 2 at (30, 30): zone [2, 3.5]; post-step agent distances 3, 1, 4, 2
    agents = {0: (32.75, 30.0), 1: (30.75, 30.0), 2: (33.75, 30.0), 3: (31.75, 30.0)}
    s = make_state(agents=agents)
    s = s.replace(
        obstacle_pos=jnp.array([[30.0, 30.0], [45, 38]]), obstacle_radius=jnp.array([2.0, 1.0])
    )
    _, _, _, _, info = STEP(KEY, s, TURN0)
    # default reading, continuous: −5·(R_hit + R_j − 2D)/(R_hit − R_j) = −5·(7 − 2D)/3
    np.testing.assert_allclose(info["r_clearance"][:4], [-5 / 3, -5.0, 0.0, -5.0], atol=1e-5)


@pytest.mark.parametrize(
    "reading, want",
    [
        # R_j = 1.5, R_hit = 5: zone [1.5, 3.25]; D = 1.49 (inside), 1.5 (surface), 2.5, 3.25, 3.3
        ("continuous", [-5.0, -5.0, -5 * 1.5 / 3.5, 0.0, 0.0]),  # −5·(6.5 − 2D)/3.5
        ("literal", [-5.0, -2.5, -5 * 0.75 / 3.5, 0.0, 0.0]),  # −5·(3.25 − D)/3.5
    ],
)
def test_clearance_readings_by_hand(reading, want):
    env = envs_jax.make("engagement", **SMALL, clearance_reading=reading)
    pos = jnp.array([[1.49, 0.0], [1.5, 0.0], [2.5, 0.0], [3.25, 0.0], [3.3, 0.0]])
    centers, radii = jnp.array([[0.0, 0.0]]), jnp.array([1.5])

    @jax.jit  # one small compile (eager ops would compile one by one)
    def clearance(s):
        alive, dead = (rw.clearance_reward(pos, centers, radii, jnp.array([v]), reading=reading)
                       for v in (True, False))  # fmt: skip
        in_env = env._motion_rewards(s, s.neighbors, s.neighbor_mask)["r_clearance"]
        return alive, dead, in_env

    # in the env: agent 0 on target 0's surface (D = 1.5)
    s = make_state(agents={0: (21.5, 20.0)}, targets=[(20.0, 20.0), (30.0, 40.0)])
    alive, dead, in_env = clearance(s)
    np.testing.assert_allclose(alive, want, atol=1e-5)
    np.testing.assert_array_equal(dead, 0.0)  # a dead target does not count
    assert float(in_env[0]) == pytest.approx(want[1], abs=1e-5)  # the env passes its setting on


@pytest.mark.parametrize("hp", [3, 1])  # 3: exactly killed; 1: overkill, every hit still paid
def test_hit_and_coordinated_rewards_by_hand(hp):
    # three attackers of target 0 (N_d = 3) at azimuths 0, π/2, π, 2 m out, all firing inwards.
    agents = {0: (22.0, 20.0), 1: (20.0, 22.0), 2: (18.0, 20.0)}
    heading = [math.pi, -math.pi / 2, 0.0, 0, 0, 0]
    s = make_state(
        agents=agents,
        heading=heading,
        targets=[(20.0, 20.0), (30.0, 40.0)],
        assignment=jnp.array([0, 0, 0, 1, 1, 1]),
        target_hp=jnp.array([hp, 2]),
    )
    _, s2, _, _, info = STEP(KEY, s, action([2, 2, 2, 1, 1, 1], [0.0] * 6))
    assert info["fire_outcome"][:3].tolist() == [HIT] * 3 and s2.target_hp.tolist() == [0, 2]
    assert int(info["targets_destroyed"]) == 1 and bool(info["reallocated"])
    # r_hit = 2·Σ_j (1 − cos(θ_i − θ_j)) / (N_d − 1): agent 0: (1 + 2)·2/2 = 3; agent 1: 2
    np.testing.assert_allclose(info["r_hit"], [3.0, 2.0, 3.0, 0, 0, 0], atol=1e-5)
    # neighbours within R_com = 3: 0–1 and 1–2 (2.83 m), not 0–2 (4 m); 2/N_d per hitting one
    np.testing.assert_allclose(info["r_coordinated"], [2 / 3, 4 / 3, 2 / 3, 0, 0, 0], atol=1e-6)


def test_hit_reward_is_zero_for_a_lone_attacker_and_pays_only_hits():
    pos = jnp.array([[3.0, 0.0], [0.0, 3.0]])
    targets = jnp.array([[0.0, 0.0], [10.0, 10.0]])
    outcome = jnp.array([HIT, MISS])
    r = rw.hit_reward(
        outcome, jnp.array([0, -1]), pos, targets, jnp.array([0, 1]), jnp.array([5, 5])
    )
    np.testing.assert_array_equal(r, [0.0, 0.0])
    # with own_hit=False everyone is paid for neighbours' positive hits (2/N_d of its own
    # target), except a stranded agent (assignment −1), which has no N_d
    nb = jnp.array([[1], [0], [0]])
    mask = jnp.array([[True], [True], [True]])
    rh = jnp.array([1.0, 1.0, 0.0])
    out = rw.coordinated_reward(jnp.array([HIT, MISS, MISS]), rh, jnp.array([0, -1, -1]),
                                jnp.array([0, 1, -1]), jnp.array([4, 5]), nb, mask,
                                own_hit=False)  # fmt: skip
    np.testing.assert_allclose(out, [0.5, 0.4, 0.0])
    own = rw.coordinated_reward(jnp.array([HIT, MISS, MISS]), rh, jnp.array([0, -1, -1]),
                                jnp.array([0, 1, -1]), jnp.array([4, 5]), nb, mask)  # fmt: skip
    np.testing.assert_allclose(own, [0.5, 0.0, 0.0])


def test_hit_reward_scales_with_n_k_not_n_d_and_pays_unassigned_shooters():
    # target 0 at (0, 0), N_d = 3, n_0 = 4 members at azimuths 0, π/2, π, 3π/2 (2 m out);
    # target 1 at (10, 0), N_d = 5, n_1 = 2 members at azimuths 0, π/2; agent 6 (assigned to the
    # far target 2) hits target 1 from azimuth π.
    pos = jnp.array([[2.0, 0], [0, 2], [-2, 0], [0, -2], [12, 0], [10, 2], [8, 0]])
    targets = jnp.array([[0.0, 0.0], [10.0, 0.0], [40.0, 40.0]])
    assignment = jnp.array([0, 0, 0, 0, 1, 1, 2])
    outcome = jnp.array([HIT, MISS, MISS, MISS, HIT, MISS, HIT])
    hit_target = jnp.array([0, -1, -1, -1, 1, -1, 1])
    r = jax.jit(rw.hit_reward)(outcome, hit_target, pos, targets, assignment, jnp.array([3, 5, 2]))
    # agent 0: 2·[(1 − 0) + (1 + 1) + (1 − 0)]/(3 − 1) = 4 = 2·n_0/(N_d − 1), not ≈ 2
    # agent 4: 2·(1 − cos π/2)/(5 − 1) = 0.5
    # agent 6, not in T_1: 2·[(1 − cos π) + (1 − cos π/2)]/(5 − 1) = 1.5
    np.testing.assert_allclose(r, [4.0, 0, 0, 0, 0.5, 0, 1.5], atol=1e-6)
