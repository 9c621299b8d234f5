"""The neighbour graph C shared by both environments (SPEC §3).

For every agent: the K nearest *other* agents within a radius, nearest first, ties to the lower
index; empty slots hold the agent's own index with mask False. Shapes are fixed, so the graph
jits and vmaps; the cost is one N×N distance matrix plus a K-smallest selection per row, O(N²)
per step (O(N) per agent).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def pairwise_sq_dist(pos: jax.Array, other: jax.Array | None = None) -> jax.Array:
    """Squared distances f[N, M] between rows of pos f[N, D] and other f[M, D] (default: pos).

    Exact differences, no expansion trick: |a|² + |b|² − 2a·b loses the small distances that
    decide neighbour order. One [N, M] plane per coordinate, summed in coordinate order (the
    same value as summing a trailing axis of D): a trailing axis of 2 vectorises poorly on CPU.
    """
    other = pos if other is None else other
    total = None
    for d in range(pos.shape[-1]):
        delta = pos[:, None, d] - other[None, :, d]
        total = delta * delta if total is None else total + delta * delta
    return total


# Up to this many agents the K nearest are selected by K fused argmin passes, beyond it by
# top_k: on CPU the TopK custom call has a fixed cost per row that dominates short rows (at
# N = 5, K = 2: 37 vs 53 ns per agent; at N = 20 they meet for K = 2, argmin is 2× faster for
# K = 7; at N = 60 top_k is 1.6× faster). Both give the same result.
SELECT_BY_ARGMIN_MAX_AGENTS = 24


def _smallest_by_argmin(d2: jax.Array, k: int) -> tuple[jax.Array, jax.Array]:
    """The k smallest entries of each row of d2 f[N, M], ascending, ties to the lower index
    (argmin returns the first minimum): (values f[N, k], indices i32[N, k])."""
    cols = jnp.arange(d2.shape[1], dtype=jnp.int32)
    vals, idxs = [], []
    for _ in range(k):
        j = jnp.argmin(d2, axis=1).astype(jnp.int32)
        vals.append(jnp.min(d2, axis=1))
        idxs.append(j)
        d2 = jnp.where(cols[None, :] == j[:, None], jnp.inf, d2)
    return jnp.stack(vals, axis=1), jnp.stack(idxs, axis=1)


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
    if kk == 0:
        val, idx = jnp.zeros((n, 0), d2.dtype), jnp.zeros((n, 0), jnp.int32)
    elif n <= SELECT_BY_ARGMIN_MAX_AGENTS:
        val, idx = _smallest_by_argmin(d2, kk)
    else:
        # top_k of −d² returns the smallest distances, lower index first among equal values.
        neg, idx = jax.lax.top_k(-d2, kk)
        val, idx = -neg, idx.astype(jnp.int32)
    mask = val <= radius * radius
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


def no_neighbors(num_agents: int = 1) -> tuple[jax.Array, jax.Array]:
    """The empty graph of an env without neighbours (Platform, Goal: one agent):
    (neighbors i32[N, 0], mask bool[N, 0])."""
    return jnp.zeros((num_agents, 0), jnp.int32), jnp.zeros((num_agents, 0), bool)
