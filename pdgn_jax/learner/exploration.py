"""ε-greedy exploration of a hybrid action (SPEC §4), shared by every agent that explores a
kind and its parameters (agents.py; agents_bester.py keeps the greedy parameters with OU noise)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def epsilon_greedy(
    key, epsilon, greedy_kind, greedy_x, num_kinds, low, high, guide=None, guide_share=0.0
):
    """ε-greedy per agent: on an ε event the kind is uniform and every parameter uniform in
    range (SPEC §4). With `guide` (a HybridAction of every agent: a fixed controller's, the
    `explore_guide` setting), an ε event takes the guide's kind and parameters instead with
    probability `guide_share`; the uniform draws are the same either way (the guide's coin
    has a key of its own), so without a guide the draws are the ones they always were."""
    k_event, k_kind, k_param = jax.random.split(key, 3)
    n = greedy_kind.shape[0]
    event = jax.random.uniform(k_event, (n,)) < epsilon
    kind = jnp.where(event, jax.random.randint(k_kind, (n,), 0, num_kinds, jnp.int32), greedy_kind)
    x = jnp.where(
        event[:, None],
        jax.random.uniform(k_param, greedy_x.shape, greedy_x.dtype, low, high),
        greedy_x,
    )
    if guide is not None:
        coin = jax.random.uniform(jax.random.fold_in(key, 1), (n,))
        guided = event & (coin < guide_share)
        kind = jnp.where(guided, guide.kind.astype(kind.dtype), kind)
        x = jnp.where(guided[:, None], guide.param.astype(x.dtype), x)
    return kind, x
