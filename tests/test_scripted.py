"""The os-scripted engagement baseline (envs_jax/scripted.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from envs_jax.engagement import FIRE
from envs_jax.scripted import evaluate, os_scripted_action

KEY = jax.random.PRNGKey(0)
ENV = envs_jax.make(
    "engagement",
    num_agents=6,
    num_targets=2,
    target_hp=(3, 2),
    demand=(2, 2),
    num_obstacles=2,
    max_steps=20,
    target_accel_std=0.0,
)
ACT = jax.jit(lambda s: os_scripted_action(ENV, s))
RESET = jax.jit(ENV.reset)


def lone_shooter(target, friend=None, heading=0.0):
    """Agent 0 at (10, 10) assigned to target 0; the others parked far apart."""
    _, s = RESET(KEY)
    pos = np.array([(10.0, 10.0)] + [(40.0, 5.0 + 6 * i) for i in range(1, 6)])
    if friend is not None:
        pos[1] = friend
    s = s.replace(
        agent_pos=jnp.asarray(pos, jnp.float32),
        agent_heading=jnp.zeros(6).at[0].set(heading),
        agent_speed=jnp.full(6, 5.0),
        target_pos=jnp.array([target, (5.0, 45.0)]),
        target_vel=jnp.zeros((2, 2)),
        obstacle_pos=jnp.array([[45.0, 45.0], [45.0, 38.0]]),
        obstacle_radius=jnp.array([1.0, 1.0]),
        assignment=jnp.array([0, 1, 1, 1, 0, 0]),
    )
    return ENV.with_graph(s)


def test_actions_are_valid_and_vmap():
    _, states = jax.jit(jax.vmap(ENV.reset))(jax.random.split(KEY, 4))
    a = jax.jit(jax.vmap(lambda s: os_scripted_action(ENV, s)))(states)
    assert a.kind.shape == (4, 6) and a.param.shape == (4, 6, 3) and a.kind.dtype == jnp.int32
    assert np.all((np.asarray(a.kind) >= 0) & (np.asarray(a.kind) < 3))
    assert np.all(np.asarray(a.param) >= ENV.param_low - 1e-6)
    assert np.all(np.asarray(a.param) <= ENV.param_high + 1e-6)
    assert np.all(np.isfinite(np.asarray(a.param)))


def test_fires_only_with_a_clear_aligned_shot():
    # target 4.5 m ahead: surface at 3 m < R_hit, outside the clearance zone (3.25 m)
    a = ACT(lone_shooter((14.5, 10.0)))
    assert int(a.kind[0]) == FIRE and abs(float(a.param[0, 2])) < 1e-5
    # 30° off the heading: fires with the aim offset φ = 30°
    d = 4.5
    a = ACT(lone_shooter((10 + d * math.cos(math.pi / 6), 10 + d * math.sin(math.pi / 6))))
    assert int(a.kind[0]) == FIRE and abs(float(a.param[0, 2]) - math.pi / 6) < 1e-5
    # a friend in the line of fire, the target behind, or the target out of range: no shot
    assert int(ACT(lone_shooter((14.5, 10.0), friend=(12.0, 10.0))).kind[0]) != FIRE
    assert int(ACT(lone_shooter((5.5, 10.0))).kind[0]) != FIRE
    assert int(ACT(lone_shooter((17.0, 10.0))).kind[0]) != FIRE
    # too close (inside the clearance zone): steer instead of flying straight in
    assert int(ACT(lone_shooter((12.5, 10.0))).kind[0]) != FIRE


def test_turns_towards_a_target_behind():
    a = ACT(lone_shooter((5.0, 12.0)))  # behind and to the left
    assert int(a.kind[0]) == 1 and float(a.param[0, 1]) > 0  # turn left (counter-clockwise)


def _small_mission_env():
    return envs_jax.make(
        "engagement",
        num_agents=12,
        num_targets=2,
        target_hp=(15, 15),
        demand=(3, 3),
        num_obstacles=2,
        max_steps=150,
    )


# ~15-40 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_scripted_destroys_targets_without_wasting_shots():
    out = evaluate(_small_mission_env(), KEY, 4)
    assert out["targets_destroyed"] >= 0.75 and out["episode_length"] < 150
    assert out["terms"]["r_fratricide"] == 0.0 and out["terms"]["r_miss"] == 0.0
    assert out["terms"]["r_hit"] > 0


@pytest.mark.slow
def test_scripted_beats_random():
    env = _small_mission_env()
    scripted = evaluate(env, KEY, 4)
    random = evaluate(env, KEY, 4, lambda e, s, k: e.sample_action(k))
    assert random["targets_destroyed"] < scripted["targets_destroyed"]
    assert scripted["episode_reward"] > random["episode_reward"] + 100


def test_command_line_sets_parse_bare_strings_and_refuse_bad_input_in_one_line(capsys):
    from envs_jax.scripted import main, parse_sets

    assert parse_sets(["clearance_reading=literal", "num_agents=6", "a_max=2.5"]) == {
        "clearance_reading": "literal",
        "num_agents": 6,
        "a_max": 2.5,
    }
    for bad, needle in [("num_agents", "malformed --set"), ("a_max=nan", "must be a finite")]:
        with pytest.raises(SystemExit) as exc:
            main(["--set", bad])
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2 and needle in err[-1] and "Traceback" not in "".join(err)
