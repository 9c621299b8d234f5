"""The target-engagement env's fire control (SPEC §5.2): the ray against circles, the first thing
on the ray deciding, hits, misses and HP, on constructed states (tests/engagement_helpers.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from engagement_helpers import ENV, KEY, STEP, action, fire_only, make_state

from envs_jax.fire import FRATRICIDE, HIT, MISS, NO_FIRE, ray_circle_entry


def test_ray_circle_entry_matches_dense_sampling():
    rng = np.random.default_rng(1)
    n, c = 100, 5
    origin = rng.uniform(0, 10, (n, 2))
    ang = rng.uniform(-np.pi, np.pi, n)
    direction = np.stack([np.cos(ang), np.sin(ang)], 1)
    center = rng.uniform(0, 10, (c, 2))
    radius = rng.uniform(0.2, 2, c)
    got = np.asarray(
        ray_circle_entry(
            jnp.asarray(origin), jnp.asarray(direction), 5.0, jnp.asarray(center),
            jnp.asarray(radius), jnp.ones((n, c), bool),
        )
    )  # fmt: skip
    s = np.linspace(0, 5, 4001)
    pts = origin[:, None, None, :] + s[None, :, None, None] * direction[:, None, None, :]
    inside = np.linalg.norm(pts - center[None, None], axis=-1) <= radius[None, None]  # [n, S, c]
    first = np.where(inside.any(1), s[np.argmax(inside, axis=1)], np.inf)
    # a ray starting inside a circle meets it only if it points into it: u·(c − o) > 0
    into = np.einsum("nk,nck->nc", direction, center[None] - origin[:, None]) > 0
    starts_in = np.linalg.norm(origin[:, None] - center[None], axis=-1) < radius[None]
    assert starts_in.sum() >= 5 and (starts_in & into).any() and (starts_in & ~into).any()
    first = np.where(starts_in & ~into, np.inf, first)
    assert np.array_equal(np.isfinite(got), np.isfinite(first))
    fin = np.isfinite(got)
    np.testing.assert_allclose(got[fin], first[fin], atol=5 / 4000 + 1e-5)


def test_a_ray_from_inside_a_circle_hits_it_only_pointing_in():
    # unit circle at the origin; rays from inside (aiming in, out), the centre, the rim (in, out)
    o = jnp.array([[0.5, 0.0], [0.5, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    ang = jnp.array([math.pi, 0.0, 0.3, math.pi, 0.0])
    u = jnp.stack([jnp.cos(ang), jnp.sin(ang)], axis=-1)
    got = jax.jit(ray_circle_entry)(o, u, 5.0, jnp.zeros((1, 2)), 1.0, jnp.ones((5, 1), bool))[:, 0]
    assert got.tolist() == [0.0, math.inf, math.inf, 0.0, math.inf]
    # in the env: agent 0 stands 1 m from target 0's centre (inside R_task = 1.5), aiming away
    # (a miss: nothing else on the ray) or at it (a hit)
    for heading, want in ((0.0, MISS), (math.pi, HIT)):
        s = make_state(agents={0: (21.0, 20.0)}, heading=[heading] + [0] * 5,
                       targets=[(20.0, 20.0), (30.0, 40.0)])  # fmt: skip
        _, _, _, _, info = STEP(KEY, s, fire_only(0))
        assert int(info["fire_outcome"][0]) == want


@pytest.mark.parametrize(
    "friend, expected",
    [((13.0, 10.0), HIT), ((11.5, 10.0), FRATRICIDE)],  # target surface at 2.5 m, friend at 2.9/1.4
)
def test_first_thing_on_the_ray_decides(friend, expected):
    s = make_state(agents={0: (10.0, 10.0), 1: friend}, targets=[(14.0, 10.0), (30.0, 30.0)])
    _, s2, r, _, info = STEP(KEY, s, fire_only(0))
    assert int(info["fire_outcome"][0]) == expected
    assert np.all(np.asarray(info["fire_outcome"][1:]) == NO_FIRE)
    if expected == HIT:
        assert s2.target_hp.tolist() == [2, 2] and int(info["hit_target"][0]) == 0
        assert float(info["r_fratricide"][0]) == 0.0 and float(info["r_miss"][0]) == 0.0
    else:
        assert s2.target_hp.tolist() == [3, 2]
        assert float(info["r_fratricide"][0]) == -10.0 and float(info["r_hit"][0]) == 0.0
    assert float(info["r_fratricide"][1]) == 0.0  # the victim is not penalised


@pytest.mark.parametrize(
    "case",
    ["aim_offset_hits", "no_offset_misses", "obstacle_blocks", "out_of_range", "unauthorised"],
)
def test_hits_and_misses(case):
    d = 3.0 / math.sqrt(2)
    target = {"out_of_range": (16.6, 10.0)}.get(case, (13.0, 10.0))
    if case in ("aim_offset_hits", "no_offset_misses"):
        target = (10.0 + d, 10.0 + d)  # at 45°: perpendicular offset 2.12 > R_task for φ = 0
    shooter = 4 if case == "unauthorised" else 0  # agent 4 is type 2: target 0 only
    s = make_state(agents={shooter: (10.0, 10.0)}, targets=[(30.0, 30.0), target])
    if case == "obstacle_blocks":
        s = s.replace(obstacle_pos=jnp.array([[11.6, 10.0], [45.0, 38.0]]))
    phi = math.pi / 4 if case == "aim_offset_hits" else 0.0
    _, s2, _, _, info = STEP(KEY, s, fire_only(shooter, phi))
    outcome = int(info["fire_outcome"][shooter])
    if case == "aim_offset_hits":
        assert outcome == HIT and s2.target_hp.tolist() == [3, 1]
    else:
        assert outcome == MISS and s2.target_hp.tolist() == [3, 2]
        assert float(info["r_miss"][shooter]) == -2.0


def test_hp_never_negative_and_a_dead_target_is_ignored():
    # target 1 (HP 2) is hit by three shooters at once: HP 0, not −1, and destroyed. The
    # shooters stand at azimuths 0, π/2, 5π/4 so that no ray meets another shooter.
    t = np.array([20.0, 20.0])
    agents = {0: (22.0, 20.0), 1: (20.0, 22.0), 2: (18.6, 18.6)}
    heading = [math.pi, -math.pi / 2, math.pi / 4, 0, 0, 0]
    s = make_state(agents=agents, heading=heading, targets=[(30.0, 40.0), t])
    fire3 = action([2, 2, 2, 1, 1, 1], [0.0] * 6)
    _, s2, _, _, info = STEP(KEY, s, fire3)
    assert info["fire_outcome"][:3].tolist() == [HIT] * 3
    assert s2.target_hp.tolist() == [3, 0] and s2.target_alive.tolist() == [True, False]
    assert int(info["targets_destroyed"]) == 1
    # the dead target is no longer on the ray: now a miss, HP stays 0
    s3 = ENV.with_graph(s2.replace(agent_pos=s.agent_pos, agent_heading=s.agent_heading))
    _, s4, _, _, info = STEP(KEY, s3, fire3)
    assert info["fire_outcome"][:3].tolist() == [MISS] * 3 and s4.target_hp.tolist() == [3, 0]
