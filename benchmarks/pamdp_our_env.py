"""Their agent and their loop on *our* Platform (envs_jax): the env-side ablation of
benchmarks/pamdp_original.py (`train --our-env`, `--our-env64`; docs/pamdp-original.md).

Not project code and not run on its own: `pamdp_original.py train` imports it when one of the two
flags is given. Everything is theirs (agent, run-script defaults, wrappers' action scaling, loop,
time limit, reward), except the env the loop steps: our `envs_jax.platform.Platform`, jitted and
stepped from the host, in float32 (as our trainer runs it) or, with `--our-env64`, in float64 (as
their env computes). The observation is our env's own (2·features − 1, what their
ScaledStateWrapper gives), cast to float32 as their loop casts theirs; the env noise comes from
a JAX key stream seeded by the run's seed (theirs: the env's RandomState). Their env class is
still built, but only for its action space (the pass-through bias and their action wrappers'
scaling read it); it is never stepped.

Needs a venv with both worlds (`make install-hybrid`: the project, torch 2.13 CPU, gym 0.26.2,
pygame, click), since ours needs NumPy 2 and .venv-orig pins NumPy < 2.
"""

from __future__ import annotations

import numpy as np
from pamdp_original import Domain  # this file's folder is on sys.path: the script's own


class HostJax:
    """What OurPlatform and OurAgent (pamdp_our_agent.py) share: a JAX key stream kept as numpy
    key data, and pickling for checkpoints: everything but what `_build` makes (the names in
    BUILT: jitted functions, our objects), with `state` (a JAX pytree) as numpy."""

    BUILT: tuple[str, ...] = ()

    def __getstate__(self):
        import jax

        out = {k: v for k, v in self.__dict__.items() if k not in self.BUILT}
        out["state"] = jax.device_get(self.state)
        return out

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._build()

    def _next_key(self):
        import jax

        key, sub = jax.random.split(jax.random.wrap_key_data(self.key))
        self.key = np.asarray(jax.random.key_data(key))
        return sub


class OurPlatform(HostJax):
    """Our Platform with the raw gym-platform env's interface as their loop uses it:
    reset() -> (obs, steps); step((act, params)) -> ((obs, steps), reward, terminal, {})."""

    BUILT = ("env", "_reset", "_step")

    def __init__(self, seed: int, x64: bool, action_space):
        self.seed, self.x64, self.action_space = seed, x64, action_space
        self._build()
        import jax

        self.key = np.asarray(jax.random.key_data(jax.random.PRNGKey(seed)))
        self.state, self.success = None, False

    def _build(self):
        import jax

        if self.x64:
            jax.config.update("jax_enable_x64", True)
        from envs_jax.platform import Platform

        self.env = Platform()
        self._reset = jax.jit(self.env.reset)
        self._step = jax.jit(self.env.step)

    def reset(self):
        obs, self.state = self._reset(self._next_key())
        self.success = False
        return np.asarray(obs[0]), 0

    def step(self, action):
        import jax.numpy as jnp

        from envs_jax.core import HybridAction

        kind, params = action
        param = np.array([float(p[0]) for p in params])
        dtype = jnp.float64 if self.x64 else jnp.float32
        hybrid = HybridAction(
            kind=jnp.asarray([kind], jnp.int32), param=jnp.asarray(param[None], dtype)
        )
        obs, self.state, reward, _, info = self._step(self._next_key(), self.state, hybrid)
        self.success = bool(info["success"])
        terminal = bool(info["terminated"])
        return (np.asarray(obs[0]), int(info["substeps"])), float(reward[0]), terminal, {}


class OurDomain(Domain):
    """pamdp_original.Domain whose envs are ours (platform only); picklable (checkpoints)."""

    def __init__(self, env_name: str, seed: int, opts: dict, x64: bool = False):
        self.x64 = x64
        super().__init__(env_name, seed, opts)

    def _make_env(self, seed: int):
        theirs = super()._make_env(seed)  # for its action space only
        return OurPlatform(seed, self.x64, theirs.action_space)

    def _wrappers(self, env):
        from gym_platform.envs.platform_env import PlatformEnv

        _, scale_action, space = super()._wrappers(PlatformEnv())

        def observe(obs):  # ours is already their ScaledStateWrapper's
            return obs[0]

        return observe, scale_action, space

    def success(self, env, episode_return: float) -> bool:
        return env.success
