"""The neighbour graph C shared by both environments (SPEC §3).

For every agent: the K nearest *other* agents within a radius, nearest first, ties to the lower
index; empty slots hold the agent's own index with mask False. Shapes are fixed, so the graph
jits and vmaps; the cost is one N×N distance matrix plus a top-k per row, O(N²) per step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def pairwise_sq_dist(pos: jax.Array) -> jax.Array:
    """Squared distances f[N, N] between rows of pos f[N, D] (exact differences, no expansion
    trick: |a|² + |b|² − 2a·b loses the small distances that decide neighbour order)."""
    delta = pos[:, None, :] - pos[None, :, :]
    return jnp.sum(delta * delta, axis=-1)


def knn_graph(pos: jax.Array, k: int, radius: float) -> tuple[jax.Array, jax.Array]:
    """The K nearest other agents within `radius` of each agent.

    pos: f[N, D] -> (neighbors i32[N, K], mask bool[N, K])
    """
    n = pos.shape[0]
    if k == 0:
        return jnp.zeros((n, 0), jnp.int32), jnp.zeros((n, 0), bool)
    d2 = pairwise_sq_dist(pos)
    inf = jnp.asarray(jnp.inf, d2.dtype)
    d2 = jnp.where(jnp.eye(n, dtype=bool), inf, d2)
    kk = min(k, n - 1)
    # top_k of −d² returns the smallest distances, lower index first among equal values.
    neg, idx = jax.lax.top_k(-d2, kk) if kk > 0 else (jnp.zeros((n, 0), d2.dtype),) * 2
    idx = idx.astype(jnp.int32)
    mask = -neg <= radius * radius
    if kk < k:  # fewer other agents than slots: pad with empty slots
        idx = jnp.concatenate([idx, jnp.zeros((n, k - kk), jnp.int32)], axis=1)
        mask = jnp.concatenate([mask, jnp.zeros((n, k - kk), bool)], axis=1)
    self_idx = jnp.arange(n, dtype=jnp.int32)[:, None]
    neighbors = jnp.where(mask, idx, self_idx)
    return neighbors, mask


def gather_relative(pos: jax.Array, neighbors: jax.Array, mask: jax.Array) -> jax.Array:
    """Neighbour positions relative to each agent, zero in empty slots.

    pos: f[N, D], neighbors: i32[N, K], mask: bool[N, K] -> f[N, K, D]
    """
    rel = pos[neighbors] - pos[:, None, :]
    return jnp.where(mask[..., None], rel, jnp.zeros_like(rel))
