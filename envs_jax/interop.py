"""Gymnasium and PettingZoo adapters: any `envs_jax` env driven from the host, numpy in and out.

    from envs_jax.interop import GymnasiumEnv, PettingZooEnv
    gym_env = GymnasiumEnv(envs_jax.make("probe", num_agents=1, num_neighbors=0))  # num_agents 1
    par_env = PettingZooEnv(envs_jax.make("spread", num_agents=3))                 # any num_agents

An agent's action is the tuple (kind, param): kind an int in [0, num_kinds), param f32[P] holding
every kind's numbers side by side (kind k's are param[env.param_slice(k)]; the env reads only the
chosen kind's and clips them to [param_low, param_high]). Observations are f32[obs_dim].

Seeding: `reset(seed=s)` starts the JAX key stream at `jax.random.PRNGKey(s)`; every reset and
step then draws `key, sub = jax.random.split(key)` and passes `sub` to the env. So a seed fixes the
whole episode, a `reset()` without a seed continues the stream (the next episode of the same run),
and the first reset without any seed starts from fresh OS entropy. The env's reset and step compile
once per env object: adapters on the same env share the programs.

gymnasium and pettingzoo are the `interop` extra: `import envs_jax` never imports this module.
"""

from __future__ import annotations

try:
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as err:  # one line naming what to install, not a traceback
    raise ImportError(
        f"envs_jax.interop needs gymnasium and pettingzoo ({err.name} is missing): "
        "pip install 'pdgn-jax[interop]'"
    ) from None

import functools
import numbers
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax.core import ConfigError, Environment, HybridAction
from envs_jax.wrappers import AutoReset

# PRNGKey takes a signed 64-bit seed.
_MAX_SEED = 2**63


# The env is a static argument (hashed by identity), so each env object compiles once and every
# adapter on it shares the program; a fresh jax.jit(env.step) per adapter would compile again.
@functools.partial(jax.jit, static_argnums=0)
def _reset(env: Environment, key: jax.Array):
    obs, state = env.reset(key)
    return obs, state, env.graph(state)


@functools.partial(jax.jit, static_argnums=0)
def _step(env: Environment, key: jax.Array, state, action: HybridAction):
    return env.step(key, state, action)


def agent_action_space(env: Environment) -> spaces.Tuple:
    """One agent's Tuple((Discrete(K), Box(param_low, param_high, (P,), f32)))."""
    low = np.asarray(env.param_low, np.float32)
    high = np.asarray(env.param_high, np.float32)
    return spaces.Tuple(
        (spaces.Discrete(env.num_kinds), spaces.Box(low, high, (env.param_dim,), np.float32))
    )


def agent_observation_space(env: Environment) -> spaces.Box:
    """One agent's Box(obs_low, obs_high, (obs_dim,), f32); ±inf unless the env declares bounds
    (optional attributes `obs_low`, `obs_high`: f[obs_dim])."""

    def bound(name: str, unbounded: float) -> np.ndarray:
        value = getattr(env, name, None)
        if value is None:
            return np.full(env.obs_dim, unbounded, np.float32)
        return np.asarray(value, np.float32)

    low, high = bound("obs_low", -np.inf), bound("obs_high", np.inf)
    return spaces.Box(low, high, (env.obs_dim,), np.float32)


def parse_action(env: Environment, action: Any, who: str = "action") -> tuple[int, np.ndarray]:
    """(kind, param f32[P]) from one agent's (kind, param), or a one-line ValueError saying what is
    wrong with it (checked on the host, before it reaches the jitted step)."""
    k, p = env.num_kinds, env.param_dim
    if not isinstance(action, (tuple, list)) or len(action) != 2:
        raise ValueError(f"{env.name}: {who} must be a (kind, param) pair, got {action!r}")
    kind, param = action
    if isinstance(kind, np.ndarray) and kind.shape == ():
        kind = kind[()]
    if isinstance(kind, (bool, np.bool_)) or not isinstance(kind, numbers.Integral):
        raise ValueError(f"{env.name}: {who} kind must be an int in [0, {k}), got {kind!r}")
    if not 0 <= kind < k:
        raise ValueError(
            f"{env.name}: {who} kind {int(kind)} is out of range; valid kinds are 0..{k - 1} "
            f"({', '.join(env.kind_names)})"
        )
    try:
        param = np.asarray(param, np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{env.name}: {who} param must be {p} numbers, got {param!r}") from None
    if param.shape != (p,):
        raise ValueError(
            f"{env.name}: {who} param has shape {param.shape}, expected ({p},) "
            f"(param_dim; kind k's numbers are param[env.param_slice(k)])"
        )
    return int(kind), param


def agent_info(info: dict[str, np.ndarray], agent: int, num_agents: int) -> dict[str, Any]:
    """Agent `agent`'s view of the env's info: arrays whose leading axis is the agents' (length
    num_agents) give that agent's row, the rest are whole; 0-d arrays become numpy scalars."""
    out = {}
    for name, value in info.items():
        if value.ndim and value.shape[0] == num_agents:
            value = value[agent]
        out[name] = value[()] if value.ndim == 0 else value.copy()
    return out


class HostSession:
    """One env run from the host: its key stream, its current state and numpy conversions."""

    def __init__(self, env: Environment):
        if isinstance(env, AutoReset):
            raise ConfigError(
                "wrap the raw env, not AutoReset: the adapters end episodes and the caller resets"
            )
        self.env = env
        self.key: jax.Array | None = None
        self.state = None  # the env's state (a flax.struct dataclass of JAX arrays)
        self.over = True  # no episode in progress: step() needs a reset() first

    def _next_key(self) -> jax.Array:
        self.key, sub = jax.random.split(self.key)
        return sub

    def reset(self, seed: int | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(obs f32[N, obs_dim], info {"neighbors", "neighbor_mask"}: the graph of obs)."""
        if seed is not None:
            if not isinstance(seed, numbers.Integral) or not 0 <= seed < _MAX_SEED:
                raise ValueError(f"seed must be an int in [0, 2**63), got {seed!r}")
            self.key = jax.random.PRNGKey(int(seed))
        elif self.key is None:
            self.key = jax.random.PRNGKey(int(np.random.default_rng().integers(_MAX_SEED)))
        obs, self.state, (neighbors, mask) = _reset(self.env, self._next_key())
        self.over = False
        info = {"neighbors": np.array(neighbors), "neighbor_mask": np.array(mask)}
        return np.array(obs, np.float32), info

    def step(self, kind: np.ndarray, param: np.ndarray):
        """kind i32[N], param f32[N, P] -> (obs f32[N, obs_dim], reward f32[N], terminated,
        truncated, info: the env's info as numpy, less terminated/truncated)."""
        if self.over:
            raise RuntimeError(f"{self.env.name}: no episode in progress; call reset() first")
        action = HybridAction(kind=jnp.asarray(kind, jnp.int32), param=jnp.asarray(param))
        obs, self.state, reward, _, info = _step(self.env, self._next_key(), self.state, action)
        terminated, truncated = bool(info["terminated"]), bool(info["truncated"])
        self.over = terminated or truncated
        rest = {k: np.array(v) for k, v in info.items() if k not in ("terminated", "truncated")}
        return np.array(obs, np.float32), np.array(reward, np.float32), terminated, truncated, rest


def _check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None:
        raise ValueError(
            f"render_mode={render_mode!r}: the adapters do not render (render_mode=None only); "
            "draw recorded episodes with envs_jax.render"
        )


class GymnasiumEnv(gymnasium.Env):
    """A single-agent (num_agents == 1) envs_jax env as a gymnasium.Env.

    action: (kind, param f32[P]); observation: f32[obs_dim]; reward: float; info: the env's info
    arrays for the one agent (agent_info), e.g. the graph and any reward terms.
    """

    metadata = {"render_modes": []}

    def __init__(self, env: Environment, render_mode: str | None = None):
        if env.num_agents != 1:
            raise ConfigError(
                f"GymnasiumEnv needs num_agents == 1, {env.name} has {env.num_agents}; "
                "use PettingZooEnv for several agents"
            )
        _check_render_mode(render_mode)
        self.render_mode = render_mode
        self.session = HostSession(env)
        self.env = env
        self.action_space = agent_action_space(env)
        self.observation_space = agent_observation_space(env)
        self.metadata = {"render_modes": [], "name": f"envs_jax/{env.name}"}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """options are accepted and ignored (no env reads any)."""
        super().reset(seed=seed)  # seeds self.np_random, as gymnasium expects
        obs, info = self.session.reset(seed)
        return obs[0], agent_info(info, 0, 1)

    def step(self, action):
        kind, param = parse_action(self.env, action)
        obs, reward, terminated, truncated, info = self.session.step(
            np.array([kind]), param[None, :]
        )
        return obs[0], float(reward[0]), terminated, truncated, agent_info(info, 0, 1)

    def render(self) -> None:
        return None


class PettingZooEnv(ParallelEnv):
    """An envs_jax env as a PettingZoo ParallelEnv with agents "agent_0" … "agent_{N-1}".

    Every agent acts every step; the env ends the episode for all agents at once, so after the
    last step (terminated or truncated for all) `agents` is empty until the next reset.
    """

    def __init__(self, env: Environment, render_mode: str | None = None):
        _check_render_mode(render_mode)
        self.render_mode = render_mode
        self.session = HostSession(env)
        self.env = env
        self.metadata = {
            "name": f"envs_jax/{env.name}",
            "render_modes": [],
            "is_parallelizable": True,
        }
        self.possible_agents = [f"agent_{i}" for i in range(env.num_agents)]
        self.agents: list[str] = []
        # PettingZoo wants the same space object on every call (so that seeding one sticks).
        self.observation_spaces = {a: agent_observation_space(env) for a in self.possible_agents}
        self.action_spaces = {a: agent_action_space(env) for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Tuple:
        return self.action_spaces[agent]

    def _per_agent(self, obs: np.ndarray, info: dict[str, np.ndarray]):
        n = self.env.num_agents
        observations = {a: obs[i].copy() for i, a in enumerate(self.possible_agents)}
        infos = {a: agent_info(info, i, n) for i, a in enumerate(self.possible_agents)}
        return observations, infos

    def reset(self, seed: int | None = None, options: dict | None = None):
        """options are accepted and ignored (no env reads any)."""
        obs, info = self.session.reset(seed)
        self.agents = list(self.possible_agents)
        return self._per_agent(obs, info)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError(f"{self.env.name}: no episode in progress; call reset() first")
        unknown = sorted(set(actions) - set(self.agents))
        missing = [a for a in self.agents if a not in actions]
        if unknown or missing:
            raise ValueError(
                f"{self.env.name}: actions must have one entry per live agent; "
                f"unknown: {unknown}, missing: {missing}"
            )
        parsed = [parse_action(self.env, actions[a], f"action for {a}") for a in self.agents]
        kind = np.array([k for k, _ in parsed])
        param = np.stack([p for _, p in parsed])
        obs, reward, terminated, truncated, info = self.session.step(kind, param)
        observations, infos = self._per_agent(obs, info)
        rewards = {a: float(reward[i]) for i, a in enumerate(self.possible_agents)}
        terminations = dict.fromkeys(self.possible_agents, terminated)
        truncations = dict.fromkeys(self.possible_agents, truncated)
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self) -> None:
        return None
