"""Spread's fixed references (envs_jax/spread_scripted.py), by hand and through the trainer as
the `still` and `nearest-landmark` algorithms of the learnability ladder."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from envs_jax.core import ConfigError
from envs_jax.spread import SpreadState
from envs_jax.spread_scripted import nearest_landmark_action, still_action
from pdgn_jax.config import resolve
from pdgn_jax.driver.rollout import record_rollout
from pdgn_jax.learner.trainer import Trainer

ENV = envs_jax.make("spread", num_agents=3, num_landmarks=2)


def state(pos, vel, landmarks):
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return SpreadState(agent_pos=f(pos), agent_vel=f(vel), landmark_pos=f(landmarks), t=0)


def test_controller_by_hand():
    # agent 0: nearest landmark (0.5, 0.1) -> push right, 3 × 0.5 clipped to 1; agent 1 moving
    # up at 0.4 towards (0, 0.1) above it: err = 0.1 − 0.2 < 0 on y -> brake down, 3 × 0.1;
    # agent 2 sitting on a landmark, at rest -> no_action
    s = state(
        [[0.0, 0.0], [-0.5, 0.0], [0.5, 0.1]],
        [[0.0, 0.0], [0.0, 0.4], [0.0, 0.0]],
        [[0.5, 0.1], [-0.5, 0.1]],
    )
    a = jax.jit(lambda s: nearest_landmark_action(ENV, s))(s)
    np.testing.assert_array_equal(a.kind, [2, 3, 0])
    np.testing.assert_allclose(a.param[0], [0, 0, 1, 0, 0])
    np.testing.assert_allclose(a.param[1], [0, 0, 0, 0.3, 0], rtol=1e-5)
    np.testing.assert_array_equal(a.param[2], np.zeros(5))
    still = still_action(ENV, s)
    np.testing.assert_array_equal(still.kind, [0, 0, 0])
    np.testing.assert_array_equal(still.param, np.zeros((3, 5)))


def greedy_episode(algo):
    config = resolve("spread", algo, "smoke", {}, {"num_agents": 1, "num_landmarks": 1})
    trainer = Trainer(config)
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    play = jax.jit(lambda k: record_rollout(trainer, agent, k))
    return jax.device_get(play(jax.random.PRNGKey(4)))


def test_still_runs_as_an_algorithm_and_never_moves():
    rec = greedy_episode("still")
    pos = rec["state"].agent_pos[:, 0]
    np.testing.assert_array_equal(pos, np.broadcast_to(pos[0], pos.shape))
    d0 = np.linalg.norm(pos[0] - rec["state"].landmark_pos[0, 0])
    # paper reward mix with one agent and one landmark: −(0.4 · 0.8 + 0.6) · d per step
    np.testing.assert_allclose(rec["reward"], -0.92 * d0, rtol=1e-5)
    np.testing.assert_allclose(rec["episode_reward"], -0.92 * d0 * 25, rtol=1e-5)


def test_the_controller_runs_as_an_algorithm_and_reaches_its_landmark():
    rec = greedy_episode("nearest-landmark")
    landmark = rec["state"].landmark_pos[0, 0]
    d = np.linalg.norm(rec["next_state"].agent_pos[:, 0] - landmark, axis=-1)
    assert d[0] > 0.3 and d[-1] < 0.05, d  # from 0.3+ away to on the landmark in 25 steps


def test_spread_references_need_spread():
    with pytest.raises(ConfigError, match="algo nearest-landmark needs env spread, not 'platform'"):
        resolve("platform", "nearest-landmark", "smoke")
