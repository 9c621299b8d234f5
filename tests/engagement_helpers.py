"""What the engagement tests share (tests/test_engagement*.py): one tiny deterministic env, its
jitted step (compiled once per session, whichever file runs first), and hand-built states."""

import jax
import jax.numpy as jnp
import numpy as np

import envs_jax
from envs_jax import HybridAction

KEY = jax.random.PRNGKey(0)
# env settings of a tiny mission engagement in which uniformly random agents destroy targets
# within a few steps (rallies): tests/test_trainer.py, tests/bitwise_cases.py
MISSION = {
    "mission": True,
    "rally_steps": 3,
    "num_agents": 4,
    "num_targets": 2,
    "target_hp": (1, 1),
    "demand": (1, 1),
    "num_obstacles": 0,
    "map_size": 16.0,
    "spawn_box": 4.0,
    "target_spawn_dist": 2.0,
    "max_steps": 30,
}
# A tiny, deterministic env for constructed states: targets do not random-walk.
SMALL = dict(
    num_agents=6,
    num_targets=2,
    target_hp=(3, 2),
    demand=(3, 2),
    num_obstacles=2,
    max_steps=20,
    target_accel_std=0.0,
)
ENV = envs_jax.make("engagement", **SMALL)
STEP_TRACES = []  # one entry per trace of STEP (a Python side effect runs only while tracing)


def _counted_step(key, state, act):
    STEP_TRACES.append(1)
    return ENV.step(key, state, act)


STEP = jax.jit(_counted_step)
RESET = jax.jit(ENV.reset)
FAR = [(40.0, 5.0 + 6 * i) for i in range(6)]  # parking spots: > R_com apart, far from the action


def make_state(env=ENV, agents=None, heading=None, speed=None, targets=None, **fields):
    """A reset state with the given agents/targets/obstacles; the rest parked far away."""
    _, s = RESET(KEY) if env is ENV else jax.jit(env.reset)(KEY)
    n = env.num_agents
    pos = np.array(FAR[:n] if n <= len(FAR) else s.agent_pos)
    for i, p in (agents or {}).items():
        pos[i] = p
    head = np.zeros(n) if heading is None else np.asarray(heading, float)
    spd = np.full(n, env.config.v_min) if speed is None else np.asarray(speed, float)
    s = s.replace(
        agent_pos=jnp.asarray(pos, jnp.float32),
        agent_heading=jnp.asarray(head, jnp.float32),
        agent_speed=jnp.asarray(spd, jnp.float32),
        obstacle_pos=jnp.array([[45.0, 45.0], [45.0, 38.0]]),
        obstacle_radius=jnp.array([1.0, 1.0]),
        target_vel=jnp.zeros((env.config.num_targets, 2)),
    )
    if targets is None:  # out of the way of everything the tests construct
        targets = [(5.0, 45.0), (15.0, 45.0)][: env.config.num_targets]
    s = s.replace(target_pos=jnp.asarray(targets, jnp.float32))
    return env.with_graph(s.replace(**{k: jnp.asarray(v) for k, v in fields.items()}))


def action(kind, param, n=6):
    """kind i32[N]; param: the chosen kind's parameter f[N] (copied into every column)."""
    param = jnp.asarray(param, jnp.float32)
    return HybridAction(jnp.asarray(kind, jnp.int32), jnp.tile(param[:, None], (1, 3)))


TURN0 = action([1] * 6, [0.0] * 6)  # go straight: turn at rate 0


def fire_only(i, phi=0.0):
    kind = [1] * 6
    kind[i] = 2
    param = [0.0] * 6
    param[i] = phi
    return action(kind, param)


def kill_target_0(env):
    """A state where agent 0 destroys target 0 (HP 1) this step, and the action doing it."""
    s = make_state(
        env,
        agents={0: (10.0, 10.0)},
        targets=[(13.0, 10.0), (30.0, 20.0)],
        target_hp=jnp.array([1, 2]),
        assignment=jnp.array([0, 0, 0, 1, 0, 0]),
    )
    return s, fire_only(0)
