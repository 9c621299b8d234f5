"""envs_jax.interop: the Gymnasium and PettingZoo adapters pass the libraries' own checkers, seed
deterministically, replay the JAX env exactly, and refuse bad actions with one-line errors."""

import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import jax
import numpy as np
import pytest

import envs_jax
from envs_jax import AutoReset, ConfigError, HybridAction

pytest.importorskip("gymnasium", reason="the interop extra: pip install 'pdgn-jax[interop]'")
pytest.importorskip("pettingzoo", reason="the interop extra: pip install 'pdgn-jax[interop]'")

from gymnasium.utils.env_checker import check_env  # noqa: E402

with warnings.catch_warnings():  # pettingzoo.test imports its classic envs, which warn
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from envs_jax.interop import GymnasiumEnv, PettingZooEnv  # noqa: E402

# Every registered single-agent env at its defaults (platform and goal once merged), plus probe.
SINGLE = [(n, {}) for n in envs_jax.names() if envs_jax.make(n).num_agents == 1]
SINGLE.append(("probe", {"num_agents": 1, "num_neighbors": 0}))
# The multi-agent envs at small settings (cheap compiles; episodes end within the checkers' cycles).
MULTI = [
    ("spread", {"num_agents": 3, "num_landmarks": 3, "max_steps": 4}),
    (
        "engagement",  # experiments/engagement.py's smoke env, shorter
        {
            "num_agents": 6,
            "num_targets": 2,
            "target_hp": (3, 2),
            "demand": (1, 2),
            "num_obstacles": 1,
            "map_size": 20.0,
            "max_steps": 5,
        },
    ),
    ("probe", {"max_steps": 2}),
]
ENVS = {}  # one env object per setting: adapters on it share the jitted reset/step/graph


def env_of(name, overrides):
    key = (name, tuple(sorted(overrides.items())))
    if key not in ENVS:
        ENVS[key] = envs_jax.make(name, **overrides)
    return ENVS[key]


def ids(cases):
    return [f"{n}-{'-'.join(f'{k}{v}' for k, v in o.items())}" if o else n for n, o in cases]


# The checkers report most failures as warnings: all are errors here, except these advisories
# about spaces that the env contract fixes (unbounded observations, unnormalised parameters).
ADVISORIES = (
    "space minimum value is -infinity",
    "space maximum value is infinity",
    "we recommend using a symmetric and normalized space",
)


def run_without_warnings(check, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(*args, **kwargs)
    unexpected = [
        str(w.message) for w in caught if not any(a in str(w.message) for a in ADVISORIES)
    ]
    assert not unexpected, unexpected


def random_actions(space_of, agents, seed, steps):
    """Sampled (kind, param) actions per step, from seeded action spaces."""
    for i, agent in enumerate(agents):
        space_of(agent).seed(seed + i)
    return [{agent: space_of(agent).sample() for agent in agents} for _ in range(steps)]


def direct_rollout(env, seed, actions):
    """The same episode through the jitted JAX env, with the key stream the adapters document:
    one record per reset and step, numpy, until the episode ends."""
    reset, step, graph = jax.jit(env.reset), jax.jit(env.step), jax.jit(env.graph)
    key = jax.random.PRNGKey(seed)
    key, sub = jax.random.split(key)
    obs, state = reset(sub)
    neighbors, mask = graph(state)
    records = [dict(obs=obs, neighbors=neighbors, mask=mask)]
    for act in actions:
        kind = np.array([a[0] for a in act.values()], np.int32)
        param = np.stack([a[1] for a in act.values()]).astype(np.float32)
        key, sub = jax.random.split(key)
        obs, state, reward, done, info = step(sub, state, HybridAction(kind=kind, param=param))
        records.append(
            dict(
                obs=obs,
                reward=reward,
                terminated=bool(info["terminated"]),
                truncated=bool(info["truncated"]),
                neighbors=info["neighbors"],
                mask=info["neighbor_mask"],
            )
        )
        if done:
            break
    return [
        {k: np.asarray(v) if k not in ("terminated", "truncated") else v for k, v in r.items()}
        for r in records
    ]


# THE LIBRARIES' CHECKERS ---------------------------------------------------------------------


@pytest.mark.parametrize("name, overrides", SINGLE, ids=ids(SINGLE))
def test_gymnasium_check_env_passes(name, overrides):
    adapter = GymnasiumEnv(env_of(name, overrides))
    run_without_warnings(check_env, adapter, skip_render_check=True)


@pytest.mark.parametrize("name, overrides", MULTI, ids=ids(MULTI))
def test_pettingzoo_parallel_api_and_seed_tests_pass(name, overrides):
    env = env_of(name, overrides)
    cycles = env.max_steps + 2  # long enough that the episode ends and the agents leave
    run_without_warnings(parallel_api_test, PettingZooEnv(env), num_cycles=cycles)
    run_without_warnings(parallel_seed_test, lambda: PettingZooEnv(env), num_cycles=cycles)


def test_every_registered_env_is_covered_by_a_checker():
    covered = {n for n, _ in SINGLE} | {n for n, _ in MULTI}
    assert set(envs_jax.names()) <= covered, set(envs_jax.names()) - covered


# SPACES ----------------------------------------------------------------------------------------


def test_spaces_follow_the_env_contract():
    env = env_of(*MULTI[1])  # engagement: parameter ranges differ per kind
    adapter = PettingZooEnv(env)
    assert adapter.possible_agents == [f"agent_{i}" for i in range(6)]
    assert adapter.metadata["name"] == "envs_jax/engagement"
    kind_space, param_space = adapter.action_space("agent_3").spaces
    assert kind_space.n == env.num_kinds == 3
    assert param_space.shape == (env.param_dim,) and param_space.dtype == np.float32
    np.testing.assert_array_equal(param_space.low, env.param_low)
    np.testing.assert_array_equal(param_space.high, env.param_high)
    obs_space = adapter.observation_space("agent_3")
    assert obs_space.shape == (env.obs_dim,) and obs_space.dtype == np.float32
    assert np.all(np.isneginf(obs_space.low)) and np.all(np.isposinf(obs_space.high))


def test_observation_bounds_an_env_declares_become_the_space():
    class BoundedProbe(type(env_of(*SINGLE[-1]))):  # probe's observations are uniform in [-1, 1]
        obs_low = property(lambda self: -np.ones(self.obs_dim))
        obs_high = property(lambda self: np.ones(self.obs_dim))

    adapter = GymnasiumEnv(BoundedProbe(env_of(*SINGLE[-1]).config))
    np.testing.assert_array_equal(adapter.observation_space.low, -np.ones(4, np.float32))
    np.testing.assert_array_equal(adapter.observation_space.high, np.ones(4, np.float32))
    run_without_warnings(check_env, adapter, skip_render_check=True)  # obs lie within them


# SEEDING AND EQUALITY WITH THE JAX ENV -----------------------------------------------------------


def test_gymnasium_seed_fixes_the_observation_and_a_new_seed_changes_it():
    adapter = GymnasiumEnv(env_of(*SINGLE[-1]))
    first, _ = adapter.reset(seed=7)
    again, _ = adapter.reset(seed=7)
    other, _ = adapter.reset(seed=8)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    # an unseeded reset continues the seeded stream: reproducible, and a new episode
    adapter.reset(seed=7)
    next_1, _ = adapter.reset()
    adapter.reset(seed=7)
    next_2, _ = adapter.reset()
    np.testing.assert_array_equal(next_1, next_2)
    assert not np.array_equal(next_1, first)


@pytest.mark.parametrize("name, overrides", SINGLE, ids=ids(SINGLE))
def test_gymnasium_rollout_equals_the_jax_env(name, overrides):
    env = env_of(name, overrides)
    adapter = GymnasiumEnv(env)
    actions = random_actions(lambda _: adapter.action_space, ["agent_0"], seed=3, steps=6)
    expected = direct_rollout(env, 11, actions)
    obs, info = adapter.reset(seed=11)
    assert obs.dtype == np.float32 and obs.shape == (env.obs_dim,)
    np.testing.assert_array_equal(obs, expected[0]["obs"][0])
    np.testing.assert_array_equal(info["neighbors"], expected[0]["neighbors"][0])
    for act, exp in zip(actions, expected[1:]):
        obs, reward, terminated, truncated, info = adapter.step(act["agent_0"])
        np.testing.assert_array_equal(obs, exp["obs"][0])
        assert isinstance(reward, float) and reward == float(exp["reward"][0])
        assert (terminated, truncated) == (exp["terminated"], exp["truncated"])
        np.testing.assert_array_equal(info["neighbors"], exp["neighbors"][0])  # agent 0's row


# Not engagement: the plumbing is the same for every env, and its reference compile costs ~5 s.
REPLAYED = [case for case in MULTI if case[0] != "engagement"]


@pytest.mark.parametrize("name, overrides", REPLAYED, ids=ids(REPLAYED))
def test_pettingzoo_rollout_equals_the_jax_env(name, overrides):
    env = env_of(name, overrides)
    adapter = PettingZooEnv(env)
    agents = adapter.possible_agents
    actions = random_actions(adapter.action_space, agents, seed=5, steps=env.max_steps)
    expected = direct_rollout(env, 13, actions)
    assert expected[-1]["terminated"] or expected[-1]["truncated"]  # a whole episode
    obs, infos = adapter.reset(seed=13)
    for exp, act in zip(expected, [None, *actions]):
        if act is not None:
            assert adapter.agents == agents  # everyone acts until the episode ends
            obs, rewards, terms, truncs, infos = adapter.step(act)
            for i, agent in enumerate(agents):
                assert rewards[agent] == float(exp["reward"][i])
                assert (terms[agent], truncs[agent]) == (exp["terminated"], exp["truncated"])
        for i, agent in enumerate(agents):
            np.testing.assert_array_equal(obs[agent], exp["obs"][i])
            np.testing.assert_array_equal(infos[agent]["neighbors"], exp["neighbors"][i])
            np.testing.assert_array_equal(infos[agent]["neighbor_mask"], exp["mask"][i])
    assert adapter.agents == []  # all agents left with the episode's end


def test_float64_envs_still_give_float32_observations_and_float_rewards():
    with jax.enable_x64(True):  # envs are float64 end to end under x64; the spaces stay float32
        adapter = GymnasiumEnv(envs_jax.make("probe", num_agents=1, num_neighbors=0))
        obs, _ = adapter.reset(seed=0)
        assert obs.dtype == np.float32 and obs in adapter.observation_space
        obs, reward, *_ = adapter.step((1, np.array([0.5, 0.5, 0.5])))  # float64 params too
    assert obs.dtype == np.float32 and reward == pytest.approx(1.0)  # kind 1's optimum


# BAD INPUT -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action, words",
    [
        ((3, [0.0, 0.0, 0.0]), ["kind 3 is out of range", "0..2", "kind0, kind1, kind2"]),
        ((-1, [0.0, 0.0, 0.0]), ["kind -1 is out of range"]),
        ((1.5, [0.0, 0.0, 0.0]), ["kind must be an int", "1.5"]),
        ((1, [0.0, 0.0]), ["param has shape (2,), expected (3,)"]),
        ((1, "abc"), ["param must be 3 numbers"]),
        (1, ["must be a (kind, param) pair"]),
    ],
)
def test_a_bad_action_is_a_one_line_value_error_raised_before_jax(action, words):
    adapter = GymnasiumEnv(env_of(*SINGLE[-1]))
    adapter.reset(seed=0)
    with pytest.raises(ValueError) as err:
        adapter.step(action)
    message = str(err.value)
    assert "\n" not in message and message.startswith("probe: action ")
    for word in words:
        assert word in message, (word, message)
    assert err.traceback[-1].path.name == "interop.py"  # raised by the adapter, not inside JAX


def test_pettingzoo_names_the_agent_with_the_bad_action_and_wrong_agent_sets():
    adapter = PettingZooEnv(env_of(*MULTI[0]))
    adapter.reset(seed=0)
    good = (1, np.zeros(5, np.float32))
    with pytest.raises(ValueError, match=r"action for agent_2 kind 5 is out of range"):
        adapter.step({"agent_0": good, "agent_1": good, "agent_2": (5, np.zeros(5))})
    with pytest.raises(ValueError, match=r"unknown: \['agent_9'\], missing: \['agent_2'\]"):
        adapter.step({"agent_0": good, "agent_1": good, "agent_9": good})


def test_stepping_without_an_episode_is_refused():
    adapter = GymnasiumEnv(env_of(*SINGLE[-1]))  # one-step bandit: the first step ends it
    action = (0, np.zeros(3, np.float32))
    with pytest.raises(RuntimeError, match="call reset"):
        adapter.step(action)
    adapter.reset(seed=0)
    assert adapter.step(action)[2] is True
    with pytest.raises(RuntimeError, match="call reset"):
        adapter.step(action)


def test_construction_errors_are_one_line():
    with pytest.raises(ConfigError, match="needs num_agents == 1, spread has 3; use PettingZooEnv"):
        GymnasiumEnv(env_of(*MULTI[0]))
    with pytest.raises(ConfigError, match="not AutoReset"):
        PettingZooEnv(AutoReset(env_of(*MULTI[0])))
    with pytest.raises(ValueError, match="render_mode='human'"):
        PettingZooEnv(env_of(*MULTI[0]), render_mode="human")
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2\*\*63\)"):
        PettingZooEnv(env_of(*MULTI[0])).reset(seed=2**63)


# OPTIONAL DEPENDENCIES -------------------------------------------------------------------------


def test_importing_envs_jax_imports_neither_library():
    code = (
        "import sys, envs_jax; envs_jax.make('spread'); "
        "assert not {'gymnasium', 'pettingzoo'} & set(sys.modules), sorted(sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[1])


@pytest.mark.parametrize("library", ["gymnasium", "pettingzoo"])
def test_a_missing_library_is_a_one_line_error_naming_the_extra(monkeypatch, library):
    monkeypatch.setitem(sys.modules, library, None)  # `import library` now raises ImportError
    monkeypatch.delitem(sys.modules, "envs_jax.interop")
    with pytest.raises(ImportError) as err:
        importlib.import_module("envs_jax.interop")
    message = str(err.value)
    assert "\n" not in message
    assert f"({library} is missing)" in message and "pdgn-jax[interop]" in message
