"""The frozen pass-through layer of the parameter network (Bester et al. 2019's
`set_action_parameter_passthrough_weights`): u(s) = W·s + b in [−1, 1] units, the domain's
designers' initial parameters, which start every kind's parameters where a hand-written policy
would put them. W and b are config (`param_init` = b, `param_init_weights` = W), not parameters,
so nothing trains them and the target network shares them.

Bester's deterministic head adds u(s) to its output (agents_bester.py). The P-DGN paper's
Gaussian head squashes its mean with tanh, so it adds atanh(u(s)) to the mean instead: its mode
then starts at u(s) exactly (agents.ParamAgent)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax.core import ConfigError

# |u| is held this far inside ±1 before atanh, so a pass-through at a bound stays finite
# (atanh(0.999) ≈ 3.8, where tanh's slope is 0.002)
ATANH_LIMIT = 0.999


def configured(config) -> bool:
    return bool(config.param_init or config.param_init_weights)


def pass_through(config, env) -> tuple[jax.Array, jax.Array]:
    """(W f[P, obs_dim], b f[P]) from the config (zeros where not given), checked against the
    env's shapes with a one-line error."""
    p, d = env.param_dim, env.obs_dim
    bias = np.asarray(config.param_init or np.zeros(p), np.float32)
    weights = np.asarray(config.param_init_weights or np.zeros((p, d)), np.float32)
    if bias.shape != (p,):
        raise ConfigError(f"param_init has {bias.size} numbers; {env.name} has P = {p}")
    if weights.shape != (p, d):
        raise ConfigError(
            f"param_init_weights is {'×'.join(map(str, weights.shape))}; {env.name} needs "
            f"P × obs_dim = {p}×{d}"
        )
    return jnp.asarray(weights), jnp.asarray(bias)


def squashed_offset(obs: jax.Array, weights: jax.Array, bias: jax.Array) -> jax.Array:
    """atanh(u(s)), u clipped to ±ATANH_LIMIT: what a tanh-squashed mean adds so that its mode
    starts at u(s)."""
    u = obs @ weights.T + bias
    return jnp.arctanh(jnp.clip(u, -ATANH_LIMIT, ATANH_LIMIT))
