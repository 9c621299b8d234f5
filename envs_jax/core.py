"""The environment contract shared by every env (SPEC §3).

An environment is a plain Python object holding a frozen config; its methods are pure functions of
(key, state, action), so they jit and vmap. States are `flax.struct` dataclasses.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class HybridAction:
    """A parametrized action per agent.

    kind:  i32[N]        the discrete kind of each agent
    param: f32[N, P]      every kind's parameters side by side, P = env.param_dim =
                          sum(env.param_sizes); kind k's are param[i, env.param_slice(k)].
                          Where every kind has one number (spread, engagement, probe) P = K and
                          the env uses param[i, kind[i]].
    """

    kind: jax.Array
    param: jax.Array


class ConfigError(ValueError):
    """A bad environment name or override; the message is one line naming the valid choices."""


def float_dtype():
    """float64 when `jax_enable_x64` is on, else float32: envs are float64 end to end under x64."""
    return jax.dtypes.canonicalize_dtype(jnp.float64)


def _check_type(name: str, value: Any, annotation: Any) -> Any:
    """Validate one override against its dataclass annotation and return the coerced value."""
    origin = typing.get_origin(annotation)
    if annotation is bool:
        if isinstance(value, bool):
            return value
    elif annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif annotation is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            # NaN or ±inf in a constant poisons every state downstream (e.g. spread dt=inf)
            if not math.isfinite(value):
                raise ConfigError(f"{name}={float(value)} must be a finite number")
            return float(value)
    elif annotation is str:
        if isinstance(value, str):
            return value
    elif origin is tuple:
        (elem, *_rest) = typing.get_args(annotation)
        if isinstance(value, (list, tuple)):
            return tuple(_check_type(name, v, elem) for v in value)
        if not isinstance(value, (dict, str)) and value is not None:
            # one number for a tuple field is that one-element tuple (`--set policy_hidden=128`)
            return (_check_type(name, value, elem),)
    else:  # pragma: no cover - configs only use the types above
        return value
    expected = getattr(annotation, "__name__", str(annotation))
    raise ConfigError(
        f"override {name}={value!r} has type {type(value).__name__}, expected {expected}"
    )


def apply_overrides(config, overrides: dict[str, Any], what: str):
    """Return `config` with `overrides` applied; unknown or ill-typed keys raise ConfigError."""
    fields = {f.name: f for f in dataclasses.fields(config)}
    hints = typing.get_type_hints(type(config))
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown {what} override(s) {', '.join(unknown)}; valid: {', '.join(sorted(fields))}"
        )
    checked = {k: _check_type(k, v, hints[k]) for k, v in overrides.items()}
    new = dataclasses.replace(config, **checked)
    if hasattr(new, "validate"):
        new.validate()
    return new


class Environment:
    """Base class: subclasses set `config` and implement `reset`, `step` and `graph`.

    Attributes every env exposes (SPEC §3): num_agents, obs_dim, num_kinds, param_low, param_high
    (f[P]), param_sizes (parameters per kind; one each unless the env says otherwise), max_steps,
    num_neighbors, kind_names, and kind_has_param (bool[num_kinds]: False for kinds that ignore
    their parameter, e.g. spread's no_action; DQN discretises only the others) and noop_param
    (f[num_kinds]: the parameter at which kind k does nothing, NaN where it always acts; only
    meaningful for kinds with one parameter).
    """

    name: str
    config: Any
    kind_names: tuple[str, ...]

    @property
    def num_kinds(self) -> int:
        return len(self.kind_names)

    @property
    def num_agents(self) -> int:
        return self.config.num_agents

    @property
    def max_steps(self) -> int:
        return self.config.max_steps

    @property
    def param_sizes(self) -> tuple[int, ...]:
        """How many numbers each kind takes (Goal's kick-to: 2); P = their sum."""
        return (1,) * self.num_kinds

    @property
    def param_dim(self) -> int:
        """P: the width of HybridAction.param."""
        return sum(self.param_sizes)

    def param_slice(self, kind: int) -> slice:
        """The columns of HybridAction.param that belong to `kind`."""
        start = sum(self.param_sizes[:kind])
        return slice(start, start + self.param_sizes[kind])

    @property
    def param_kind(self) -> np.ndarray:
        """i32[P]: the kind each parameter column belongs to."""
        return np.repeat(np.arange(self.num_kinds), self.param_sizes).astype(np.int32)

    @property
    def noop_param(self) -> np.ndarray:
        """Where kind k with this parameter (any, for a kind without one) leaves the world as doing
        nothing would; every such no-op has the same effect, so DQN keeps only one of them."""
        return np.full(self.num_kinds, np.nan, np.float32)

    def reset(self, key: jax.Array):  # -> (obs, state)
        raise NotImplementedError

    def step(self, key: jax.Array, state, action: HybridAction):
        raise NotImplementedError

    def graph(self, state):  # -> (neighbors i32[N, K], mask bool[N, K])
        raise NotImplementedError

    def clip_params(self, action: HybridAction) -> tuple[jax.Array, jax.Array]:
        """Return (kind i32[N], param f[N, P]): the kind clipped into range and every parameter
        clipped to [param_low, param_high]. NaN parameters become param_low, ±inf the matching
        bound. Envs whose kinds take several numbers slice the result with `param_slice`."""
        kind = jnp.clip(jnp.asarray(action.kind).astype(jnp.int32), 0, self.num_kinds - 1)
        low = jnp.asarray(self.param_low, float_dtype())
        high = jnp.asarray(self.param_high, float_dtype())
        param = jnp.asarray(action.param, float_dtype())
        param = jnp.where(jnp.isnan(param), low, param)
        return kind, jnp.clip(param, low, high)

    def clip_action(self, action: HybridAction) -> tuple[jax.Array, jax.Array]:
        """For envs with one parameter per kind (P = K): return (kind i32[N], param f[N]), the
        kind clipped into range and its own parameter clipped to [param_low, param_high]. NaN
        parameters become param_low, ±inf the matching bound."""
        if self.param_dim != self.num_kinds:
            raise TypeError(f"{self.name}: clip_action needs one number per kind; use clip_params")
        kind = jnp.clip(jnp.asarray(action.kind).astype(jnp.int32), 0, self.num_kinds - 1)
        low = jnp.asarray(self.param_low, float_dtype())
        high = jnp.asarray(self.param_high, float_dtype())
        param = jnp.asarray(action.param, float_dtype())
        param = jnp.take_along_axis(param, kind[:, None], axis=1)[:, 0]
        lo, hi = low[kind], high[kind]
        param = jnp.where(jnp.isnan(param), lo, param)
        return kind, jnp.clip(param, lo, hi)

    def sample_action(self, key: jax.Array) -> HybridAction:
        """A uniformly random hybrid action (kinds uniform, parameters uniform in range)."""
        k_kind, k_param = jax.random.split(key)
        n = self.num_agents
        kind = jax.random.randint(k_kind, (n,), 0, self.num_kinds)
        param = jax.random.uniform(
            k_param,
            (n, self.param_dim),
            float_dtype(),
            jnp.asarray(self.param_low, float_dtype()),
            jnp.asarray(self.param_high, float_dtype()),
        )
        return HybridAction(kind=kind, param=param)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"
