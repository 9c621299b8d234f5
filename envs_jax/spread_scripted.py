"""Fixed policies on the modified simple spread: the references a learned policy is read against.

`still_action`: every agent takes no_action (the floor a learner must clear: standing still).
`nearest_landmark_action`: every agent pushes towards its own nearest landmark, a proportional
push on the axis with the larger error, velocity-damped (the 15-line controller of
benchmarks/spread_reference.py). It does not coordinate: two agents whose nearest landmark is
the same both go there. Both run as algorithms (`still`, `nearest-landmark`) through the
trainer's evaluation, so an experiment reports them like any learner.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs_jax.core import HybridAction, float_dtype


def still_action(env, state, key: jax.Array | None = None) -> HybridAction:
    del state, key
    n = env.num_agents
    return HybridAction(
        kind=jnp.zeros(n, jnp.int32), param=jnp.zeros((n, env.num_kinds), float_dtype())
    )


def nearest_landmark_action(
    env, state, key: jax.Array | None = None, gain: float = 3.0
) -> HybridAction:
    del key
    n = env.num_agents
    rows = jnp.arange(n)
    delta = state.landmark_pos[None] - state.agent_pos[:, None]  # [N, L, 2]
    target = delta[rows, jnp.argmin(jnp.sum(delta**2, -1), 1)]
    err = target - 0.5 * state.agent_vel  # brake on the way in
    axis = jnp.argmax(jnp.abs(err), 1)
    negative = err[rows, axis] < 0
    # kinds: 1 left, 2 right, 3 down, 4 up (envs_jax.spread.KIND_NAMES); 0 once there
    kind = jnp.where(axis == 0, jnp.where(negative, 1, 2), jnp.where(negative, 3, 4))
    kind = jnp.where(jnp.linalg.norm(err, axis=1) < 0.02, 0, kind).astype(jnp.int32)
    magnitude = jnp.clip(gain * jnp.abs(err[rows, axis]), 0.0, 1.0)
    param = jnp.zeros((n, env.num_kinds), magnitude.dtype).at[rows, kind].set(magnitude)
    return HybridAction(kind=kind, param=param)
