"""Hybrid-action multi-agent environments in pure JAX (SPEC §3).

Usage:
    import envs_jax
    env = envs_jax.make("spread", num_agents=3)
    obs, state = env.reset(key)
    obs, state, reward, done, info = env.step(key, state, envs_jax.HybridAction(kind, param))
"""

from __future__ import annotations

import importlib

from envs_jax.core import ConfigError, Environment, HybridAction, apply_overrides
from envs_jax.graph import knn_graph
from envs_jax.wrappers import AutoReset

# name -> (module, env class, config class); modules are imported on first use.
_REGISTRY = {
    "spread": ("envs_jax.spread", "Spread", "SpreadConfig"),
    "engagement": ("envs_jax.engagement", "Engagement", "EngagementConfig"),
    "probe": ("envs_jax.probe", "Probe", "ProbeConfig"),
    "platform": ("envs_jax.platform", "Platform", "PlatformConfig"),
    "goal": ("envs_jax.goal", "Goal", "GoalConfig"),
}


def names() -> list[str]:
    """The registered environment names."""
    return sorted(_REGISTRY)


def make(name: str, **overrides) -> Environment:
    """Build environment `name` with its default config updated by `overrides`.

    Unknown names, unknown override keys and ill-typed values raise ConfigError (one line that
    names the valid choices).
    """
    if name not in _REGISTRY:
        raise ConfigError(f"unknown env {name!r}; valid: {', '.join(names())}")
    module_name, env_cls, config_cls = _REGISTRY[name]
    module = importlib.import_module(module_name)
    config = apply_overrides(getattr(module, config_cls)(), overrides, f"{name} env")
    return getattr(module, env_cls)(config)


__all__ = [
    "AutoReset",
    "ConfigError",
    "Environment",
    "HybridAction",
    "knn_graph",
    "make",
    "names",
]
