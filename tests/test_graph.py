"""knn_graph (SPEC §3): the K nearest other agents within a radius, nearest first, ties to the
lower index, empty slots hold the agent's own index with mask False."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_jax import graph
from envs_jax.graph import gather_relative, knn_graph, pairwise_sq_dist

KEY = jax.random.PRNGKey(0)


def reference_knn(pos: np.ndarray, k: int, radius: float):
    """A plain loop over agents: sort the others by (squared distance, index), keep ≤ radius."""
    n = pos.shape[0]
    neighbors = np.repeat(np.arange(n)[:, None], k, axis=1)
    mask = np.zeros((n, k), bool)
    for i in range(n):
        others = [j for j in range(n) if j != i]
        d2 = [float(np.sum((pos[i] - pos[j]) ** 2)) for j in others]
        # lexsort keys are given last-first: primary key distance, secondary key index
        order = np.lexsort((others, d2))
        kept = [others[o] for o in order if d2[o] <= radius * radius][:k]
        neighbors[i, : len(kept)] = kept
        mask[i, : len(kept)] = True
    return neighbors, mask


def test_hand_computed_order_ties_and_padding():
    # agent 0 at the origin; 1, 2, 3 all at distance 0.2 (a three-way tie); 4 at 0.1; 5 far away
    pos = jnp.array(
        [[0.0, 0.0], [0.0, 0.2], [-0.2, 0.0], [0.2, 0.0], [0.1, 0.0], [5.0, 5.0]], jnp.float32
    )
    neighbors, mask = knn_graph(pos, k=3, radius=0.5)
    # nearest first (4 at 0.1), then the tie between 1, 2, 3 goes to the lower indices 1, 2
    np.testing.assert_array_equal(neighbors[0], [4, 1, 2])
    np.testing.assert_array_equal(mask[0], [True, True, True])
    # agent 5 has nobody within R: every slot holds its own index, masked out
    np.testing.assert_array_equal(neighbors[5], [5, 5, 5])
    np.testing.assert_array_equal(mask[5], [False, False, False])
    # agent 2 at (−0.2, 0): 0 at 0.2, 4 at 0.3, 1 at √0.08 ≈ 0.283, 3 at 0.4
    np.testing.assert_array_equal(neighbors[2], [0, 1, 4])
    assert neighbors.dtype == jnp.int32 and mask.dtype == jnp.bool_


def test_radius_is_inclusive_and_partial_rows_pad_with_self():
    # 0.5 and 0.25 are exact in binary: distance exactly R_com counts as a neighbour (≤ R)
    pos = jnp.array([[0.0, 0.0], [0.5, 0.0], [1.25, 0.0]], jnp.float32)
    neighbors, mask = knn_graph(pos, k=2, radius=0.5)
    np.testing.assert_array_equal(neighbors, [[1, 0], [0, 1], [2, 2]])
    np.testing.assert_array_equal(mask, [[True, False], [True, False], [False, False]])


def test_more_slots_than_other_agents():
    pos = jnp.array([[0.0, 0.0], [0.1, 0.0]], jnp.float32)
    neighbors, mask = knn_graph(pos, k=3, radius=1.0)
    np.testing.assert_array_equal(neighbors, [[1, 0, 0], [0, 1, 1]])
    np.testing.assert_array_equal(mask, [[True, False, False], [True, False, False]])
    # a single agent has no neighbours at all
    neighbors, mask = knn_graph(jnp.zeros((1, 2)), k=2, radius=1.0)
    np.testing.assert_array_equal(neighbors, [[0, 0]])
    assert not mask.any()


def test_zero_slots():
    neighbors, mask = knn_graph(jnp.zeros((4, 2)), k=0, radius=1.0)
    assert neighbors.shape == (4, 0) and mask.shape == (4, 0)


# n = 23 selects by argmin passes, n = 40 by top_k (graph.SELECT_BY_ARGMIN_MAX_AGENTS = 24)
@pytest.mark.parametrize("n", [23, 40])
@pytest.mark.parametrize("seed", range(3))
def test_matches_loop_reference_with_many_ties(seed, n):
    assert (n <= graph.SELECT_BY_ARGMIN_MAX_AGENTS) == (n == 23)
    # integer grid positions make many exactly equal distances, which exercise the tie rule
    rng = np.random.default_rng(seed)
    k, radius = 4, 2.5
    pos = rng.integers(-3, 4, size=(n, 2)).astype(np.float32)
    neighbors, mask = jax.jit(knn_graph, static_argnums=(1, 2))(jnp.asarray(pos), k, radius)
    ref_neighbors, ref_mask = reference_knn(pos, k, radius)
    np.testing.assert_array_equal(mask, ref_mask)
    np.testing.assert_array_equal(neighbors, ref_neighbors)


def test_coincident_agents_are_neighbours_at_distance_zero():
    pos = jnp.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], jnp.float32)
    neighbors, mask = knn_graph(pos, k=2, radius=0.1)
    np.testing.assert_array_equal(neighbors, [[1, 2], [0, 2], [0, 1]])
    assert mask.all()


def test_vmaps_over_a_batch():
    pos = jax.random.uniform(jax.random.PRNGKey(0), (6, 9, 2), minval=-1.0, maxval=1.0)
    batched = jax.vmap(lambda p: knn_graph(p, 2, 0.7))(pos)
    for b in range(pos.shape[0]):
        single = knn_graph(pos[b], 2, 0.7)
        np.testing.assert_array_equal(batched[0][b], single[0])
        np.testing.assert_array_equal(batched[1][b], single[1])


def test_argmin_and_top_k_selections_agree():
    d2 = jax.random.randint(KEY, (12, 30), 0, 6).astype(jnp.float32)  # many ties
    val, idx = graph._smallest_by_argmin(d2, 5)
    neg, ref_idx = jax.lax.top_k(-d2, 5)
    np.testing.assert_array_equal(val, -neg)
    np.testing.assert_array_equal(idx, ref_idx)


def test_pairwise_sq_dist_to_another_set():
    a = jnp.array([[0.0, 0.0], [1.0, 1.0]])
    b = jnp.array([[3.0, 4.0], [1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(pairwise_sq_dist(a, b), [[25.0, 1.0, 2.0], [13.0, 1.0, 0.0]])


def test_pairwise_sq_dist_keeps_small_distances_exact():
    # the |a|²+|b|²−2a·b expansion would lose these 1e-4 offsets next to coordinates of 1e3
    pos = jnp.array([[1000.0, 0.0], [1000.0, 1e-2], [1000.01, 0.0]], jnp.float32)
    d2 = np.asarray(pairwise_sq_dist(pos))
    np.testing.assert_allclose(d2[0, 1], 1e-4, rtol=1e-3)
    assert d2[0, 0] == 0 and np.allclose(d2, d2.T)


def test_gather_relative_zeroes_empty_slots():
    pos = jnp.array([[0.0, 0.0], [0.3, 0.4], [3.0, 0.0]], jnp.float32)
    neighbors, mask = knn_graph(pos, k=2, radius=1.0)
    rel = np.asarray(gather_relative(pos, neighbors, mask))
    np.testing.assert_allclose(rel[0], [[0.3, 0.4], [0.0, 0.0]])
    np.testing.assert_allclose(rel[1], [[-0.3, -0.4], [0.0, 0.0]])
    np.testing.assert_allclose(rel[2], np.zeros((2, 2)))
