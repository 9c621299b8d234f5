"""Property-based tests (hypothesis) of every env's invariants under random and extreme actions,
seeds and overrides (SPEC §3, §5); the invariants themselves are tests/env_invariants.py. Most
are slow (`make test-slow`); each prints how many examples it tried. Regenerate the figures in
docs/reliability.md with
    pytest -m slow tests/test_env_properties.py -q
(PDGN_PROPS_RANDOM=1 draws fresh examples instead of the fixed ones; PDGN_PROPS_SCALE=k tries k×.)

Compiles are the cost: each config is jitted once, as a scan over a whole AutoReset rollout, and
hypothesis varies only the key and the actions (fixed shapes), so an example costs milliseconds.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import os
import typing

import jax
import numpy as np
import pytest
from env_invariants import (
    CHECKS,
    check_autoreset,
    check_contract,
    check_engagement_state,
    check_graph,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import envs_jax
from envs_jax import AutoReset, ConfigError, HybridAction
from envs_jax.engagement_obs import observe
from envs_jax.fire import HIT

SCALE = float(os.environ.get("PDGN_PROPS_SCALE", "1"))


def _settings(examples: int):
    # Fixed examples by default (a slow suite that fails by chance helps nobody); no example
    # database (it would write .hypothesis/ into the checkout).
    return settings(
        max_examples=max(1, int(examples * SCALE)),
        deadline=None,
        database=None,
        derandomize=os.environ.get("PDGN_PROPS_RANDOM") != "1",
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(scope="module")
def tally(request):
    """label -> event counts (examples, env steps, …) of every property that held; printed at
    the end of the module."""
    held: dict[str, collections.Counter] = {}
    yield held
    plugins = request.config.pluginmanager
    with plugins.get_plugin("capturemanager").global_and_fixture_disabled():
        print()  # past the progress dots, and not swallowed by output capture
        for label, events in held.items():
            what = ", ".join(f"{v} {k}" for k, v in events.items())
            print(f"env properties: {label}: {what}; invariants held")


# Small configs, each compiled once. key_free: the step ignores its key (spread; engagement without
# the targets' random walk), so AutoReset's final_obs can be compared with a plain env.step.
# Engagement: targets may spawn next to the agents and the ray reaches across the map, so shots hit
# and targets die within a few steps.
NEAR = dict(target_spawn_dist=0.0, hit_range=12.0, target_radius=2.0, spawn_box=10.0, map_size=12.0)
CONFIGS = {
    "spread/n1": ("spread", dict(num_agents=1, num_landmarks=1, max_steps=3), True),
    "spread/n3": ("spread", dict(num_agents=3, num_landmarks=2, max_steps=4), True),
    "spread/n6-crowded": (
        "spread",
        dict(num_agents=6, num_landmarks=3, num_neighbors=3, agent_size=0.15, spawn_range=0.3),
        True,
    ),
    "engagement/n3-m1": (
        "engagement",
        dict(
            NEAR, num_agents=3, num_targets=1, target_hp=(2,), demand=(1,), num_obstacles=0,
            max_steps=5, target_accel_std=0.0,
        ),
        True,
    ),
    "engagement/n6-m3-walk": (
        "engagement",
        dict(
            NEAR, num_agents=6, num_targets=3, target_hp=(3, 1, 2), demand=(2, 1, 1),
            num_obstacles=2, obstacle_radius_max=1.5, max_steps=6, map_size=16.0,
        ),
        False,
    ),
    "engagement/n4-m2-mission": (
        "engagement",
        dict(
            NEAR, num_agents=4, num_targets=2, target_hp=(1, 2), demand=(1, 1), num_obstacles=1,
            max_steps=6, mission=True, rally_steps=2, target_accel_std=0.0,
        ),
        True,
    ),
    "probe/default": ("probe", {}, False),
    "probe/n5-k4": (
        "probe",
        dict(num_agents=5, obs_dim=2, peak=(0.0, 1.0, -1.0, 0.5), best_param=(-1.0, 1.0, 0, 0.3)),
        False,
    ),
}  # fmt: skip
EXAMPLES = {"spread": 40, "engagement": 25, "probe": 40}


class Rollout:
    """One compiled AutoReset rollout of `steps` steps from env.reset(key) (2 episodes + 1 step).

    Per step it returns the state acted on, the plain env.step outputs on it (the pre-reset
    transition), the AutoReset outputs, and the graph (and for engagement the observation) that
    the env computes for the AutoReset state, all as numpy.
    """

    def __init__(self, name: str, overrides: tuple):
        self.env = envs_jax.make(name, **dict(overrides))
        self.steps = 2 * self.env.max_steps + 1
        self._run = jax.jit(self._rollout)

    def _rollout(self, key, kinds, params):
        env, auto = self.env, AutoReset(self.env)
        k_reset, k_steps = jax.random.split(key)
        obs0, s0 = env.reset(k_reset)

        def body(s, x):
            k, kind, param = x
            action = HybridAction(kind, param)
            raw = env.step(k, s, action)
            out = auto.step(k, s, action)
            extra = {"raw_graph": env.graph(raw[1]), "graph": env.graph(out[1])}
            if env.name == "engagement":
                extra["obs_of_state"] = observe(env.config, out[1], *extra["graph"])
            return out[1], (s, raw, out, extra)

        _, ys = jax.lax.scan(body, s0, (jax.random.split(k_steps, self.steps), kinds, params))
        return (obs0, s0, env.graph(s0)), ys

    def __call__(self, seed: int, kinds: np.ndarray, params: np.ndarray):
        return jax.device_get(self._run(jax.random.PRNGKey(seed), kinds, params))


@functools.cache
def compiled(name: str, overrides: tuple, copy: int = 0) -> Rollout:
    """The Rollout of a config; `copy` builds an independent env and jit (determinism test)."""
    return Rollout(name, overrides)


def rollout_for(label: str, copy: int = 0) -> Rollout:
    name, overrides, _ = CONFIGS[label]
    return compiled(name, tuple(sorted(overrides.items())), copy)


# STRATEGIES
F32_MAX = float(np.finfo(np.float32).max)
SEEDS = st.integers(0, 2**32 - 1)


def actions(env, steps: int):
    """(kinds i32[T, N], params f32[T, N, P]): kinds far outside [0, K), params NaN, ±inf,
    ±1e6, ±f32 max, subnormal, the bounds, or uniform in 3× the widest bound."""
    n, k, p = env.num_agents, env.num_kinds, env.param_dim
    bounds = [float(b) for b in (*env.param_low, *env.param_high)]
    span = 3 * max(abs(b) for b in bounds)
    special = [math.nan, math.inf, -math.inf, 1e6, -1e6, F32_MAX, -F32_MAX, 0.0, -0.0]
    special += [float(np.float32(1e-45)), *bounds]
    param = st.one_of(st.sampled_from(special), st.floats(-span, span, width=32))
    kind = st.one_of(st.integers(-2, k + 1), st.sampled_from([-(2**31), 2**31 - 1]))
    return st.tuples(
        hnp.arrays(np.int32, (steps, n), elements=kind),
        hnp.arrays(np.float32, (steps, n, p), elements=param),
    )


def check_rollout(label: str, run: Rollout, seed, kinds, params, events, key_free=None):
    """Check every invariant on one rollout; add what happened to `events` (name -> count)."""
    env = run.env
    key_free = CONFIGS[label][2] if key_free is None else key_free
    (obs0, s0, graph0), (states, raws, outs, extras) = run(seed, kinds, params)
    where = f"{label} seed={seed} reset"
    assert obs0.shape == (env.num_agents, env.obs_dim) and np.isfinite(obs0).all(), where
    check_graph(s0.agent_pos, *graph0, env.config.comm_radius, where)
    if env.name == "engagement":
        check_engagement_state(env, s0, where, fresh=True)
    episode_t = 0
    for t in range(run.steps):
        where = f"{label} seed={seed} step {t}"
        s, raw, out, extra = jax.tree.map(lambda x, t=t: x[t], (states, raws, outs, extras))
        for obs, _, reward, done, info in (raw, out):
            check_contract(env, obs, reward, done, info, where)
        check_graph(raw[1].agent_pos, *extra["raw_graph"], env.config.comm_radius, where)
        check_graph(out[1].agent_pos, *extra["graph"], env.config.comm_radius, where)
        np.testing.assert_array_equal(raw[4]["neighbors"], extra["raw_graph"][0], err_msg=where)
        # the time limit: an episode that has not terminated is truncated at max_steps exactly
        episode_t += 1
        limit, terminated, truncated = (
            episode_t >= env.max_steps,
            raw[4]["terminated"],
            raw[4]["truncated"],
        )
        assert raw[1].t == episode_t and (not truncated or limit), f"{where}: truncated early"
        assert terminated or truncated == limit, f"{where}: not truncated at max_steps"
        check_autoreset(raw, out, extra, key_free, where)
        CHECKS[env.name](env, s, (kinds[t], params[t]), raw, out, extra, where)
        episode_t = 0 if out[3] else episode_t
        events["env steps"] += 1
        events["resets"] += int(out[3])
        if env.name == "engagement":
            events["hits"] += int((raw[4]["fire_outcome"] == HIT).sum())
            events["kills"] += int(raw[4]["targets_destroyed"])
            events["rally steps"] += int(raw[4]["rally"])


# TESTS
@pytest.mark.slow
@pytest.mark.parametrize("label", list(CONFIGS))
def test_invariants_under_extreme_actions(label, tally):
    run = rollout_for(label)
    events = collections.Counter()

    @_settings(EXAMPLES[run.env.name])
    @given(seed=SEEDS, action=actions(run.env, run.steps))
    def prop(seed, action):
        events["examples"] += 1
        check_rollout(label, run, seed, *action, events)

    prop()
    # the invariants were exercised, not held vacuously
    assert events["resets"] >= 2 * events["examples"], events
    if run.env.name == "engagement":
        assert events["hits"] > 0 and events["kills"] > 0, events
        assert events["rally steps"] > 0 or not run.env.config.mission, events
    tally[label] = events


SPREAD_OVERRIDES = st.fixed_dictionaries(
    {
        "num_agents": st.integers(1, 6),
        "num_landmarks": st.integers(1, 4),
        "num_neighbors": st.integers(0, 4),
        "max_steps": st.integers(1, 3),
    },
    optional={
        "agent_size": st.floats(0.0, 0.5),
        "comm_radius": st.floats(0.0, 3.0),
        "local_ratio": st.floats(0.0, 1.0),
        "w_base": st.floats(-2.0, 2.0),
        "w_local": st.floats(-2.0, 2.0),
    },
)


@pytest.mark.slow
def test_random_spread_configs_hold_the_invariants(tally):
    # Shapes vary here, so every example compiles (~2 s): few examples, spread only (an
    # engagement compile is ~10 s; its configs are the fixed ones above).
    events = collections.Counter()

    @_settings(5)
    @given(overrides=SPREAD_OVERRIDES, seed=SEEDS, data=st.data())
    def prop(overrides, seed, data):
        events["examples"] += 1
        run = compiled("spread", tuple(sorted(overrides.items())))
        kinds, params = data.draw(actions(run.env, run.steps))
        check_rollout(f"spread {overrides}", run, seed, kinds, params, events, key_free=True)

    prop()
    tally["spread random configs"] = events


@pytest.mark.slow
@pytest.mark.parametrize("label", ["spread/n3", "engagement/n6-m3-walk", "probe/default"])
def test_same_key_same_outputs(label, tally):
    # Two envs built and compiled separately agree bit for bit on the same key and actions (no
    # trace-time randomness or hidden state), and another key gives another episode.
    run, twin = rollout_for(label), rollout_for(label, copy=1)
    assert run is not twin
    count = collections.Counter()

    @_settings(10)
    @given(seed=SEEDS, action=actions(run.env, run.steps))
    def prop(seed, action):
        count["examples"] += 1
        a, b = run(seed, *action), twin(seed, *action)
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_array_equal(x, y)
        other = run(seed ^ 1, *action)
        assert not np.array_equal(a[0][1].agent_pos, other[0][1].agent_pos)

    prop()
    tally[f"{label} determinism"] = count


# OVERRIDES: every env accepts a config or rejects it in one line
def _override_values(annotation):
    extreme = [0, -1, 1, 2, 3, 7, 10**9, -(10**9)]
    floats = [0.0, -1.0, 0.5, 1.0, 3.0, 1e9, math.nan, math.inf, -math.inf]
    if annotation is bool:
        return st.booleans() | st.sampled_from([0, 1, "yes"])
    if annotation is int:
        return st.sampled_from(extreme) | st.integers(-3, 12) | st.sampled_from([1.5, "3", None])
    if annotation is float:
        return st.sampled_from(floats) | st.floats(-100, 100) | st.integers(-3, 60) | st.just("1")
    if annotation is str:
        return st.sampled_from(["centroid", "center", "", "CENTER"]) | st.integers()
    elem = _override_values(typing.get_args(annotation)[0])  # tuple[X, ...]
    return st.lists(elem, max_size=4).map(tuple) | st.just(3)


def _fields(name) -> dict:
    """field name -> type annotation of env `name`'s config."""
    return typing.get_type_hints(type(envs_jax.make(name).config))


def _near(default):
    """Values a user would plausibly set for a field whose default is `default`: of its type
    (tuples of its length), an int shifted by up to 3, a float scaled by 0.7 to 1.4 (or, for 0,
    drawn in ±1), a bool either way, a string as it is."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):  # a count: positive unless its default is 0
        return st.integers(max(min(default, 1), default - 3), default + 3)
    if isinstance(default, float):
        if default == 0.0:
            return st.floats(-1.0, 1.0)
        return st.floats(0.7, 1.4).map(lambda f: default * f)
    if isinstance(default, tuple):
        return st.tuples(*(_near(x) for x in default)) if default else st.just(())
    return st.just(default)


def _override_dicts(name):
    """Up to 4 overrides: mostly plausible values near the defaults (an env must accept most
    and take them consistently), else any value of the field's type or another (wrong types,
    extremes, non-finite), which it may refuse; now and then a misspelt name too."""
    hints = _fields(name)
    defaults = dataclasses.asdict(envs_jax.make(name).config)

    def value(k):
        near = _near(defaults[k])
        # a draw picks its branch by index: the plausible values 4 times in 5
        return st.integers(0, 4).flatmap(lambda i: _override_values(hints[k]) if i == 2 else near)

    fields = st.lists(st.sampled_from(sorted(hints)), max_size=4, unique=True)
    # a misspelt name in about one draw in ten
    names = {3: "num_agent", 6: "Num_agents", 8: "seed"}
    misspelt = st.integers(0, 29).map(names.get)
    return st.tuples(fields, misspelt).flatmap(
        lambda km: st.fixed_dictionaries(
            {k: value(k) for k in km[0]} | ({km[1]: st.integers()} if km[1] else {})
        )
    )


# Found by this test: probe accepted num_agents, obs_dim <= 0 and num_neighbors < 0 (its
# validate() checked only peak/best_param and max_steps); it refuses them now. Once most draws
# were plausible values near the defaults: engagement accepted a_max = -1 (action ranges with
# param_low > param_high); a negative a_max, omega_max or aim_max is refused now.
@pytest.mark.parametrize("name", envs_jax.names())
def test_overrides_accept_or_refuse_in_one_line(name, tally):
    # No compile: make() only. An accepted config has a consistent contract; a refused one says
    # why in one line (ConfigError, printed by the CLI as `pdgn: error: ...`).
    count = collections.Counter()

    @_settings(150)
    @given(overrides=_override_dicts(name))
    def prop(overrides):
        count["examples"] += 1
        try:
            env = envs_jax.make(name, **overrides)
        except ConfigError as e:
            assert "\n" not in str(e) and str(e), repr(e)
            count["refused"] += 1
            return
        count["accepted"] += 1
        low, high = np.asarray(env.param_low), np.asarray(env.param_high)
        assert env.num_agents >= 1 and env.max_steps >= 1 and env.obs_dim >= 1
        assert low.shape == high.shape == (env.param_dim,)
        assert env.kind_has_param.shape == (env.num_kinds,) == (len(env.param_sizes),)
        assert (low <= high).all() and env.num_neighbors >= 0

    prop()
    # both sides are reached, and a good share of examples reach the contract checks above
    # (78-133 of 150 per env, by which tests share the process; it was 3-17 before)
    assert count["refused"] and count["accepted"] >= 0.4 * count["examples"], count
    tally[f"{name} overrides"] = count


# Found by this file: no env refused non-finite float overrides (spread w_base=nan gave NaN
# rewards, dt=inf NaN positions); envs_jax.core.apply_overrides now refuses them for every config.
@pytest.mark.slow
@pytest.mark.parametrize("name", envs_jax.names())
def test_non_finite_float_overrides_are_refused(name, tally):
    floats = sorted(k for k, a in _fields(name).items() if a is float)
    count = collections.Counter()

    @_settings(30)
    @given(key=st.sampled_from(floats), value=st.sampled_from([math.nan, math.inf, -math.inf]))
    def prop(key, value):
        count["examples"] += 1
        with pytest.raises(ConfigError):
            envs_jax.make(name, **{key: value})

    prop()
    tally[f"{name} non-finite overrides"] = count
