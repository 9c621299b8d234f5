"""Spread's landmark layout option (issue 18's lever): nearest first, and only the nearest k."""

import jax
import numpy as np
import pytest

import envs_jax
from envs_jax.core import ConfigError
from envs_jax.spread import SpreadState

KEY = jax.random.PRNGKey(0)
# agent 0 at the origin, agent 1 at (1, 0); the landmarks' distances to agent 0: 2, 0.5, 1, 3
POS = np.array([[0.0, 0.0], [1.0, 0.0]], np.float32)
LANDMARKS = np.array([[0.0, 2.0], [0.5, 0.0], [-1.0, 0.0], [0.0, -3.0]], np.float32)


def observe(**settings):
    env = envs_jax.make("spread", num_agents=2, num_landmarks=4, **settings)
    state = SpreadState(
        agent_pos=POS, agent_vel=np.zeros_like(POS), landmark_pos=LANDMARKS, t=np.int32(0)
    )
    return env, np.asarray(jax.jit(lambda s: env._observe(s, *env.graph(s)))(state))


def test_nearest_first_lists_each_agents_landmarks_by_distance():
    env, obs = observe(landmark_order="nearest")
    assert env.obs_dim == obs.shape[1] == 4 + 8 + 4  # K = 2 neighbours
    rel0, rel1 = LANDMARKS - POS[0], LANDMARKS - POS[1]
    np.testing.assert_allclose(obs[0, 4:12], rel0[[1, 2, 0, 3]].ravel())
    # agent 1 at (1, 0): distances 2.24, 0.5, 2, 3.16 -> 1, 2, 0, 3 as well; its own offsets
    np.testing.assert_allclose(obs[1, 4:12], rel1[[1, 2, 0, 3]].ravel())
    _, index = observe()
    np.testing.assert_allclose(index[0, 4:12], rel0.ravel())  # the paper's layout: env order
    np.testing.assert_array_equal(obs[:, :4], index[:, :4])  # own velocity and position
    np.testing.assert_array_equal(obs[:, 12:], index[:, 12:])  # the neighbours


def test_observed_landmarks_keeps_the_nearest_k():
    env, obs = observe(landmark_order="nearest", observed_landmarks=2)
    assert env.obs_dim == obs.shape[1] == 4 + 4 + 4
    np.testing.assert_allclose(obs[0, 4:8], (LANDMARKS - POS[0])[[1, 2]].ravel())
    np.testing.assert_array_equal(obs[0, 8:], np.zeros(4))  # agent 1 is beyond R_com: padding
    assert env.reset(KEY)[0].shape == (2, env.obs_dim)
    env, obs = observe(landmark_order="nearest", observed_landmarks=9)  # at most all four
    assert env.obs_dim == obs.shape[1] == 4 + 8 + 4


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"landmark_order": "random"}, "landmark_order='random': valid index, nearest"),
        ({"landmark_order": "nearest", "observed_landmarks": -1}, "observed_landmarks=-1 must be"),
        ({"observed_landmarks": 1}, "observed_landmarks > 0 needs landmark_order=nearest"),
    ],
)
def test_bad_layouts_are_refused_in_one_line(settings, message):
    with pytest.raises(ConfigError, match=message):
        envs_jax.make("spread", num_landmarks=4, **settings)
