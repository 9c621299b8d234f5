"""Modified simple spread (SPEC §5.1): conformance with mpe2, the paper's changes by hand, and
robustness to extreme actions."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpe2 import simple_spread_v3
from pettingzoo.utils.env_logger import EnvLogger

import envs_jax
from envs_jax import HybridAction, spread
from envs_jax.spread import SpreadState

KEY = jax.random.PRNGKey(0)

# mpe2's defaults, so that our env is plain MPE: agents of size 0.15, local_ratio 0.5, the MPE
# reward alone (w_base 1, w_local 0), N landmarks. R_com is made huge so that our two graph
# neighbours are mpe2's two nearest agents (its `num_agent_neighbors=2` observation).
MPE_OVERRIDES = dict(agent_size=0.15, local_ratio=0.5, w_base=1.0, w_local=0.0, comm_radius=1e3)

# Tolerances (measured over 12 seeds per case when they were set). float64: both sides run the
# same float64 formulas and differ only in summation order (~1e-16 per step); contact stiffness
# (100·sigmoid/k per unit overlap) amplifies that over 25 steps to ≤ 3e-13, far below 1e-9.
# float32 against mpe2's float64: each step adds ~1e-7 of rounding; with few contacts it stays
# ≤ 3e-5 over 25 steps (bound 1e-4); in a jam the same amplification gives ≤ 4e-4 in velocity
# (bound 1e-3, the drift SPEC §5.1 reports for contact-heavy float32 rollouts).
TOL_X64 = 1e-9
TOL_F32 = {"spawn": 1e-4, "cluster": 1e-4, "crowd": 1e-3}


@pytest.fixture
def x64():
    """float64 for the body of one test only: the context does not leak into other tests."""
    with jax.enable_x64(True):
        yield


def spread_state(pos, landmarks, vel=None, dtype=jnp.float32):
    pos = jnp.asarray(pos, dtype)
    vel = jnp.zeros_like(pos) if vel is None else jnp.asarray(vel, dtype)
    return SpreadState(pos, vel, jnp.asarray(landmarks, dtype), jnp.zeros((), jnp.int32))


def one_kind(kind, param, num_kinds=5):
    """HybridAction with every agent's parameter vector filled with its own `param`."""
    kind = jnp.asarray(kind, jnp.int32)
    param = jnp.broadcast_to(jnp.asarray(param, jnp.float32)[:, None], (kind.shape[0], num_kinds))
    return HybridAction(kind=kind, param=param)


# CONFORMANCE WITH MPE2 -------------------------------------------------------------------------

_STEP = {}


def _our_step(n):
    """One jitted step per N (jit re-traces by itself when x64 is toggled)."""
    if n not in _STEP:
        env = envs_jax.make("spread", num_agents=n, num_landmarks=n, **MPE_OVERRIDES)
        _STEP[n] = jax.jit(env.step)
    return _STEP[n]


def _actions(rng, scenario, inward):
    """(kind i64[N], param f32[N, 5]); params include values outside [0, 1] (mpe2 clips)."""
    n = inward.shape[0]
    param = rng.uniform(-0.5, 1.5, (n, 5)).astype(np.float32)
    param[rng.random((n, 5)) < 0.1] = rng.choice(np.float32([-3.0, 7.0, 1e3]))
    if scenario == "crowd":  # everybody keeps pushing towards the start's centre: a jam
        return inward, np.abs(param) + 0.5
    return rng.integers(0, 5, n), param


def rollout_errors(n, scenario, seed, dtype):
    """Step mpe2 and our env side by side from one initial state for 25 steps.

    Returns the max abs differences {pos, vel, reward, obs} and the number of collisions.
    """
    ref = simple_spread_v3.parallel_env(
        N=n, local_ratio=0.5, max_cycles=25, continuous_actions=True, num_agent_neighbors=2
    )
    ref.reset(seed=seed)
    world = ref.unwrapped.world
    rng = np.random.default_rng(seed)
    if scenario in ("cluster", "crowd"):
        # a ring whose neighbours overlap by ~0.02 (2·size = 0.3): many contacts, none so deep
        # that the first step blows the agents apart
        angle = 2 * np.pi * np.arange(n) / n
        ring = 0.28 / (2 * np.sin(np.pi / n)) * np.stack([np.cos(angle), np.sin(angle)], 1)
        ring += rng.uniform(-0.02, 0.02, (n, 2)) + rng.uniform(-0.5, 0.5, 2)
        for agent, p in zip(world.agents, ring):
            agent.state.p_pos = p
    # the kind that points each agent towards the centre (open loop, so no kind flips)
    rel = np.stack([a.state.p_pos for a in world.agents])
    rel -= rel.mean(axis=0)
    horizontal = np.abs(rel[:, 0]) > np.abs(rel[:, 1])
    inward = np.where(horizontal, np.where(rel[:, 0] > 0, 1, 2), np.where(rel[:, 1] > 0, 3, 4))
    # start both from the same (float32-representable) state
    for entity in world.entities:
        entity.state.p_pos = entity.state.p_pos.astype(np.float32).astype(np.float64)
    state = spread_state(
        np.stack([a.state.p_pos for a in world.agents]),
        np.stack([lm.state.p_pos for lm in world.landmarks]),
        dtype=dtype,
    )
    step = _our_step(n)
    errors = dict.fromkeys(("pos", "vel", "reward", "obs"), 0.0)
    collisions = 0
    obs_width = 4 + 2 * n + 4  # mpe2's PO obs then holds two (always-zero) comm slots of 2
    for t in range(25):
        kind, param = _actions(rng, scenario, inward)
        vectors = np.zeros((n, 5))
        vectors[np.arange(n), kind] = param[np.arange(n), kind]
        ref_obs, ref_reward, ref_term, ref_trunc, _ = ref.step(dict(zip(ref.agents, vectors)))
        action = HybridAction(kind=jnp.asarray(kind, jnp.int32), param=jnp.asarray(param))
        obs, state, _, done, info = step(KEY, state, action)
        names = ref.possible_agents
        diffs = {
            "pos": np.stack([a.state.p_pos for a in world.agents]) - state.agent_pos,
            "vel": np.stack([a.state.p_vel for a in world.agents]) - state.agent_vel,
            "reward": np.array([ref_reward[a] for a in names]) - info["mpe_reward"],
            "obs": np.stack([ref_obs[a][:obs_width] for a in names]) - obs,
        }
        for name, diff in diffs.items():
            errors[name] = max(errors[name], float(np.max(np.abs(diff))))
        assert bool(done) == (t == 24) == all(ref_trunc.values())
        assert not bool(info["terminated"]) and not any(ref_term.values())
        collisions += int(np.sum(info["collisions"]))
    return errors, collisions


@pytest.fixture
def quiet_mpe2():
    """mpe2's clipping wrapper warns on every out-of-range (or float64) action."""
    EnvLogger.suppress_output()
    yield
    EnvLogger.unsuppress_output()


# n = 14 exercises the dense contact path (spread.PAIR_LIST_MAX_AGENTS = 12), 3 and 5 the pairs
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("n", [3, 5, 14])
@pytest.mark.parametrize("scenario", ["spawn", "cluster", "crowd"])
def test_matches_mpe2_in_float64(n, scenario, seed, x64, quiet_mpe2):
    assert (n > spread.PAIR_LIST_MAX_AGENTS) == (n == 14)
    errors, collisions = rollout_errors(n, scenario, seed, dtype=jnp.float64)
    for name in ("pos", "vel", "reward"):
        assert errors[name] <= TOL_X64, (name, errors)
    # mpe2 casts its observations to float32
    assert errors["obs"] <= 1e-6, errors
    # the ring start collides; the jam keeps colliding (measured ≥ 1.5 n and ≥ 8 n)
    if scenario != "spawn":
        assert collisions >= (6 * n if scenario == "crowd" else n), collisions


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("n", [3, 5])
@pytest.mark.parametrize("scenario", ["spawn", "cluster", "crowd"])
def test_matches_mpe2_in_float32(n, scenario, seed, quiet_mpe2):
    assert jnp.zeros(()).dtype == jnp.float32  # x64 did not leak from the tests above
    errors, _ = rollout_errors(n, scenario, seed, dtype=jnp.float32)
    for name in ("pos", "vel", "reward", "obs"):
        assert errors[name] <= TOL_F32[scenario], (name, errors)


# THE PAPER'S CHANGES, BY HAND --------------------------------------------------------------------


def test_reward_mix_local_term_and_collisions(x64):
    # agents 0 and 1 overlap (0.06 < 2·0.05), agent 2 is alone; two landmarks
    env = envs_jax.make("spread", num_agents=3, num_landmarks=2)  # paper defaults
    pos = [[0.0, 0.0], [0.06, 0.0], [1.0, 1.0]]
    landmarks = [[0.0, 0.3], [1.0, 1.5]]
    _, _, reward, _, info = jax.jit(env.step)(
        KEY, spread_state(pos, landmarks, dtype=jnp.float64), one_kind([0, 0, 0], [0.0, 0.0, 0.0])
    )
    np.testing.assert_array_equal(info["collisions"], [1, 1, 0])
    # global coverage: landmark 0's nearest agent is 0 (0.3), landmark 1's is agent 2 (0.5)
    global_term = -(0.3 + 0.5)
    mpe = np.array([0.2 * -1 + 0.8 * global_term, 0.2 * -1 + 0.8 * global_term, 0.8 * global_term])
    local = -np.array([0.3, math.hypot(0.06, 0.3), 0.5])  # each agent's nearest landmark
    np.testing.assert_allclose(info["mpe_reward"], mpe, atol=1e-12)
    np.testing.assert_allclose(info["local_reward"], local, atol=1e-12)
    np.testing.assert_allclose(reward, 0.4 * mpe + 0.6 * local, atol=1e-12)
    # the weights are overrides: the local term alone, then MPE's reward alone
    only_local = envs_jax.make("spread", num_agents=3, num_landmarks=2, w_base=0.0, w_local=1.0)
    _, _, reward, _, _ = jax.jit(only_local.step)(
        KEY, spread_state(pos, landmarks, dtype=jnp.float64), one_kind([0, 0, 0], [0.0, 0.0, 0.0])
    )
    np.testing.assert_allclose(reward, local, atol=1e-12)
    only_mpe = envs_jax.make("spread", num_agents=3, num_landmarks=2, w_base=1.0, w_local=0.0)
    _, _, reward, _, _ = jax.jit(only_mpe.step)(
        KEY, spread_state(pos, landmarks, dtype=jnp.float64), one_kind([0, 0, 0], [0.0, 0.0, 0.0])
    )
    np.testing.assert_allclose(reward, mpe, atol=1e-12)


def test_collision_needs_distance_strictly_below_the_sum_of_sizes(x64):
    env = envs_jax.make("spread", num_agents=2, num_landmarks=1)  # sizes 0.05 + 0.05
    step = jax.jit(env.step)
    for gap, expected in [(0.1, 0), (0.0999, 1)]:
        state = spread_state([[0.0, 0.0], [gap, 0.0]], [[0.0, 0.0]], dtype=jnp.float64)
        _, _, _, _, info = step(KEY, state, one_kind([0, 0], [0.0, 0.0]))
        np.testing.assert_array_equal(info["collisions"], [expected, expected])


def test_contact_force_by_hand(x64):
    # two agents 0.09 apart with radius 0.05 overlap by 0.01: force 100·k·log(1+e^(0.01/k))
    env = envs_jax.make("spread", num_agents=2, num_landmarks=1)
    state = spread_state([[0.0, 0.0], [0.09, 0.0]], [[5.0, 5.0]], dtype=jnp.float64)
    _, new, _, _, _ = jax.jit(env.step)(KEY, state, one_kind([0, 0], [0.0, 0.0]))
    force = 100 * 1e-3 * math.log1p(math.exp(0.01 / 1e-3))
    np.testing.assert_allclose(new.agent_vel, [[-force * 0.1, 0.0], [force * 0.1, 0.0]], rtol=1e-12)
    np.testing.assert_array_equal(new.agent_pos, state.agent_pos)  # moved with the old velocity


@pytest.mark.parametrize("n", [3, 7, 12])
def test_pair_list_and_dense_contact_forces_agree(n, x64, monkeypatch):
    env = envs_jax.make("spread", num_agents=n, num_landmarks=1)
    pos = jax.random.uniform(KEY, (n, 2), jnp.float64, -0.04, 0.04)  # all overlapping
    pos = pos.at[-1].set(pos[0])  # and two coincident agents
    pairs = jax.jit(env.contact_forces)(pos)
    monkeypatch.setattr(spread, "PAIR_LIST_MAX_AGENTS", 0)
    dense = jax.jit(env.contact_forces)(pos)  # a new jit: traced again, on the dense path
    assert float(jnp.max(jnp.abs(dense))) > 1.0  # real contacts
    np.testing.assert_allclose(pairs, dense, rtol=0, atol=1e-13)


def test_observation_layout_and_zero_padding():
    env = envs_jax.make("spread", num_agents=3, num_landmarks=5)
    assert env.obs_dim == 18
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [2.0, 0.0]], np.float32)  # 2 is beyond R_com 0.5
    vel = np.array([[0.5, -0.25], [0.0, 0.0], [0.0, 1.0]], np.float32)
    landmarks = np.array([[1.0, 1.0], [2.0, 2.0], [-1.0, 0.0], [0.0, -1.0], [3.0, 0.5]], np.float32)
    state = spread_state(pos, landmarks, vel)
    obs, new, _, _, info = jax.jit(env.step)(KEY, state, one_kind([0, 0, 0], [0.0, 0.0, 0.0]))
    p = pos + vel * 0.1  # positions move with the old velocity; no contact (0.3 > 0.1)
    assert obs.shape == (3, 18)
    np.testing.assert_allclose(obs[:, 0:2], vel * 0.75, atol=1e-6)  # damped velocity
    np.testing.assert_allclose(obs[:, 2:4], p, atol=1e-6)
    np.testing.assert_allclose(
        obs[:, 4:14], (landmarks[None] - p[:, None]).reshape(3, 10), atol=1e-6
    )
    # agent 0 sees agent 1 then a zero slot; agent 1 sees agent 0; agent 2 sees nobody
    np.testing.assert_allclose(obs[0, 14:], [*(p[1] - p[0]), 0, 0], atol=1e-6)
    np.testing.assert_allclose(obs[1, 14:], [*(p[0] - p[1]), 0, 0], atol=1e-6)
    np.testing.assert_array_equal(obs[2, 14:], np.zeros(4))
    np.testing.assert_array_equal(info["neighbors"], [[1, 0], [0, 1], [2, 2]])
    np.testing.assert_array_equal(
        info["neighbor_mask"], [[True, False], [True, False], [False] * 2]
    )
    graph = jax.jit(env.graph)(new)
    np.testing.assert_array_equal(graph[0], info["neighbors"])


def test_neighbour_order_nearest_first_ties_to_lower_index():
    env = envs_jax.make("spread", num_agents=5, num_landmarks=1)
    # agent 0 at the origin; 3 and 1 tie at 0.2, 4 is nearer (0.1), 2 is out of range
    pos = [[0.0, 0.0], [0.0, 0.2], [3.0, 0.0], [-0.2, 0.0], [0.1, 0.0]]
    neighbors, mask = jax.jit(env.graph)(spread_state(pos, [[9.0, 9.0]]))
    np.testing.assert_array_equal(neighbors[0], [4, 1])
    np.testing.assert_array_equal(neighbors[2], [2, 2])
    assert mask[0].all() and not mask[2].any()


def test_no_action_ignores_its_parameter():
    env = envs_jax.make("spread", num_agents=4, num_landmarks=1)
    state = spread_state([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], [[0.0, 1.0]])
    _, new, _, _, _ = jax.jit(env.step)(KEY, state, one_kind([0] * 4, [0.7, 1e6, -5.0, np.nan]))
    np.testing.assert_array_equal(new.agent_vel, np.zeros((4, 2)))


def test_parameters_and_kinds_are_clipped():
    env = envs_jax.make("spread", num_agents=8, num_landmarks=1)
    far = [[3.0 * i, 0.0] for i in range(8)]  # no contacts
    # kinds: right ×5 (params 7, −3, nan, inf, −inf), then kinds 9 → 4 (up), −3 → 0, 1 (left)
    kind = [2, 2, 2, 2, 2, 9, -3, 1]
    param = [7.0, -3.0, np.nan, np.inf, -np.inf, 1.0, 1.0, 0.25]
    _, new, _, _, _ = jax.jit(env.step)(KEY, spread_state(far, [[0.0, 9.0]]), one_kind(kind, param))
    # from rest, velocity = sensitivity 5 · param · dt 0.1 along the kind's direction
    expected = [[0.5, 0], [0, 0], [0, 0], [0.5, 0], [0, 0], [0, 0.5], [0, 0], [-0.125, 0]]
    np.testing.assert_allclose(new.agent_vel, expected, atol=1e-7)
    kind_c, param_c = jax.jit(env.clip_action)(one_kind(kind, param))
    np.testing.assert_array_equal(kind_c, [2, 2, 2, 2, 2, 4, 0, 1])
    np.testing.assert_array_equal(param_c, [1, 0, 0, 1, 0, 1, 1, 0.25])  # NaN → param_low


def test_episode_ends_after_max_steps():
    env = envs_jax.make("spread", num_agents=2, num_landmarks=2, max_steps=3)
    _, state = env.reset(KEY)
    dones = []
    for _ in range(3):
        _, state, _, done, info = jax.jit(env.step)(KEY, state, one_kind([0, 0], [0.0, 0.0]))
        dones.append((bool(done), bool(info["truncated"]), bool(info["terminated"])))
    assert dones == [(False, False, False)] * 2 + [(True, True, False)]


# ROBUSTNESS ------------------------------------------------------------------------------------


def test_extreme_actions_never_produce_nan_or_inf():
    """10⁵ random hybrid actions (4000 envs × 25 steps, 5 agents each), from random and fully
    coincident starts, with params from {±1e30, ±inf, NaN, normal·1e3, in range} and kinds far
    outside [0, 5): obs, reward and state stay finite (NaN params act as param_low)."""
    env = envs_jax.make("spread")
    batch, steps, n = 4000, 25, env.num_agents
    specials = jnp.array([1e30, -1e30, jnp.inf, -jnp.inf, jnp.nan, 0.5], jnp.float32)

    def random_action(key):
        k1, k2, k3, k4 = jax.random.split(key, 4)
        kind = jax.random.randint(k1, (n,), jnp.iinfo(jnp.int32).min, jnp.iinfo(jnp.int32).max)
        kind = jnp.where(jax.random.bernoulli(k2, 0.5, (n,)), kind % 5, kind)
        param = jax.random.normal(k3, (n, 5)) * 1e3
        pick = jax.random.randint(k4, (n, 5), 0, 2 * specials.shape[0])
        param = jnp.where(pick < specials.shape[0], specials[pick % specials.shape[0]], param)
        return HybridAction(kind=kind, param=param)

    def episode(key):
        k_reset, k_run = jax.random.split(key)
        _, state = env.reset(k_reset)
        # every other env starts with all agents on one point (MPE would divide by zero there)
        coincide = jax.random.bernoulli(k_reset, 0.5)
        state = state.replace(agent_pos=jnp.where(coincide, state.agent_pos[:1], state.agent_pos))

        def body(state, key):
            obs, state, reward, _, _ = env.step(key, state, random_action(key))
            finite = jnp.all(jnp.isfinite(obs)) & jnp.all(jnp.isfinite(reward))
            finite &= jnp.all(jnp.isfinite(state.agent_pos)) & jnp.all(
                jnp.isfinite(state.agent_vel)
            )
            return state, finite

        _, finite = jax.lax.scan(body, state, jax.random.split(k_run, steps))
        return finite

    finite = jax.jit(jax.vmap(episode))(jax.random.split(KEY, batch))
    assert finite.shape == (batch, steps)
    assert bool(finite.all()), f"{int((~finite).sum())} non-finite steps"
