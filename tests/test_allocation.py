"""CPPC-GS (envs_jax/allocation.py) against the exact oracle and hand-computed cases."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_jax.allocation import (
    CppcGsParams,
    _apply_cycle,
    _best_cycle,
    _greedy_swap,
    _normalised_cost,
    _posterior_prices,
    cppc_gs,
    optimal_assignment,
)

N, M = 60, 3
DEMAND = np.array([10, 15, 20], np.int32)
# the engagement env's three agent types (SPEC §5.2): type 0 → all, 1 → {0, 1}, 2 → {0, 2}
TYPE_MASKS = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 1]], bool)
BATCH = 200

batched = jax.jit(jax.vmap(cppc_gs, in_axes=(0, 0, 0, 0, None)))


def sample(rng, batch, masks="types", spawn="uniform", m=M):
    """Random instances on the 50 m map: cost f[B, N, m] = agent–target distance."""
    if spawn == "box":  # the env's spawn: all agents in one 10 × 10 m box
        agents = rng.uniform(0, 40, (batch, 1, 2)) + rng.uniform(0, 10, (batch, N, 2))
    else:
        agents = rng.uniform(0, 50, (batch, N, 2))
    targets = rng.uniform(0, 50, (batch, m, 2))
    cost = np.linalg.norm(agents[:, :, None] - targets[:, None], axis=-1).astype(np.float32)
    if masks == "types":
        auth = np.broadcast_to(TYPE_MASKS[np.repeat([0, 1, 2], N // 3)], (batch, N, m)).copy()
    else:  # fully random, per-instance density: many are infeasible, some agents stranded
        auth = rng.random((batch, N, m)) < rng.uniform(0.15, 0.9, (batch, 1, 1))
    demand = np.broadcast_to(DEMAND, (batch, m)).copy()
    alive = np.ones((batch, m), bool)
    return cost, auth, demand, alive


def oracle(cost, auth, demand, alive):
    """Per-instance optimum: (assign [B, N], feasible [B], cost [B], total deficit [B])."""
    res = [optimal_assignment(*x) for x in zip(cost, auth, demand, alive)]
    assign = np.stack([r[0] for r in res])
    load = (assign[:, :, None] == np.arange(cost.shape[2])).sum(1)
    deficit = np.where(alive, np.maximum(demand - load, 0), 0).sum(1)
    return assign, np.array([r[1] for r in res]), np.array([r[2] for r in res]), deficit


def check_valid(assign, auth, alive):
    """Every agent with an alive authorised target holds one; the others hold −1."""
    valid = auth & alive[:, None, :]
    has = valid.any(-1)
    np.testing.assert_array_equal(assign >= 0, has)
    picked = np.take_along_axis(valid, np.maximum(assign, 0)[..., None], -1)[..., 0]
    assert np.all(picked[has])


# fixed seeds: hash() of a str differs per process (PYTHONHASHSEED), so the instances did too
SEEDS = {"types-uniform": 0, "types-box": 1, "random-uniform": 2}


@pytest.fixture(scope="module", params=list(SEEDS))
def solved(request):
    masks, spawn = request.param.split("-")
    rng = np.random.default_rng(SEEDS[request.param])
    inst = sample(rng, BATCH, masks, spawn)
    assign, diag = batched(*inst, CppcGsParams())
    return inst, np.asarray(assign), jax.tree.map(np.asarray, diag), oracle(*inst)


def test_valid_and_demand_met_when_feasible(solved):
    (cost, auth, demand, alive), assign, diag, (_, feasible, _, _) = solved
    check_valid(assign, auth, alive)
    np.testing.assert_array_equal(diag.feasible, feasible)  # Hall's condition = the oracle's
    assert np.all(diag.all_met[feasible])
    assert not np.any(diag.all_met[~feasible])
    assert np.all(diag.converged)
    load = (assign[:, :, None] == np.arange(M)).sum(1)
    np.testing.assert_array_equal(diag.load, load)
    np.testing.assert_array_equal(diag.deficit, np.maximum(demand - load, 0))
    if not auth.all(axis=0).any():  # the fully random set exercises infeasible and stranded paths
        assert 0 < feasible.sum() < len(feasible)
        assert diag.stranded.any() and np.all(assign[diag.stranded] == -1)


def test_cost_gap_to_optimum(solved):
    (cost, *_), assign, diag, (_, feasible, best, _) = solved
    ours = np.take_along_axis(cost, np.maximum(assign, 0)[..., None], -1)[..., 0]
    ours = np.where(assign >= 0, ours, 0.0).sum(1)
    np.testing.assert_allclose(diag.cost, ours, rtol=1e-5)
    gap = (ours - best) / best
    assert gap.mean() <= 1e-3 and gap.max() <= 1e-2, (gap.mean(), gap.max())
    # in fact it is exact up to float32 rounding of the sums
    assert np.abs(gap).max() < 1e-5


def test_infeasible_flagged_with_least_deficit(solved):
    """Infeasible: flagged, and the total deficit is the least possible (Hall's defect), then the
    cost is optimal among those."""
    (_, auth, demand, alive), _, diag, (_, feasible, best, deficit) = solved
    np.testing.assert_array_equal(diag.min_deficit, deficit)
    np.testing.assert_array_equal(diag.deficit.sum(1), deficit)
    np.testing.assert_allclose(diag.cost, best, rtol=1e-5, atol=1e-3)
    if not feasible.all():
        assert np.all(diag.deficit[~feasible].sum(1) > 0)
        assert not np.any(diag.feasible[~feasible])


def test_padding_with_dead_targets_changes_nothing():
    rng = np.random.default_rng(3)
    cost, auth, demand, alive = sample(rng, BATCH, "random")
    pad, b = 3, BATCH
    cost_p = np.concatenate([cost, rng.uniform(0, 1, (b, N, pad)).astype(np.float32)], 2)
    auth_p = np.concatenate([auth, rng.random((b, N, pad)) < 0.8], 2)
    demand_p = np.concatenate([demand, rng.integers(0, 30, (b, pad)).astype(np.int32)], 1)
    alive_p = np.concatenate([alive, np.zeros((b, pad), bool)], 1)
    a, d = batched(cost, auth, demand, alive, CppcGsParams())
    ap, dp = batched(cost_p, auth_p, demand_p, alive_p, CppcGsParams())
    np.testing.assert_array_equal(a, ap)
    np.testing.assert_array_equal(d.feasible, dp.feasible)
    np.testing.assert_array_equal(d.deficit, dp.deficit[:, :M])
    assert np.all(dp.deficit[:, M:] == 0) and np.all(dp.load[:, M:] == 0)
    np.testing.assert_allclose(d.cost, dp.cost, rtol=1e-6)


def test_target_destroyed_reallocates_within_one_compiled_scan():
    """Targets die mid-episode inside the env's compiled step, so `alive` is traced data: the
    destroy sequence runs as one lax.scan and each step matches the oracle for its live targets."""
    rng = np.random.default_rng(4)
    cost, auth, demand, alive = (x[0] for x in sample(rng, 1))
    # destroy targets one after another: 0 first (every type may serve it), then 1, which strands
    # the type-1 agents (authorised for {0, 1}) while the others are reallocated to target 2
    lives = np.array([alive, [0, 1, 1], [0, 0, 1], [0, 0, 0]], bool)

    @jax.jit
    def episode(lives):
        return jax.lax.scan(lambda c, live: (c, cppc_gs(cost, auth, demand, live)), None, lives)[1]

    assigns, diags = jax.tree.map(np.asarray, episode(lives))
    for t, (live, stranded) in enumerate(zip(lives, [0, 0, N // 3, N])):
        check_valid(assigns[t][None], auth[None], live[None])
        assert not np.any(assigns[t][:, None] == np.flatnonzero(~live))
        assert int(diags.stranded[t].sum()) == stranded
        _, feas, best = optimal_assignment(cost, auth, demand, live)
        assert bool(diags.feasible[t]) == feas and bool(diags.all_met[t]) == feas
        np.testing.assert_allclose(diags.cost[t], best, rtol=1e-5)
    assert len({tuple(a) for a in assigns}) == len(lives)  # every death moved someone


def test_single_call_matches_vmapped(solved):
    inst, assign, diag, _ = solved
    for b in range(3):
        a, d = cppc_gs(*(x[b] for x in inst))
        np.testing.assert_array_equal(a, assign[b])
        np.testing.assert_allclose(d.cost, diag.cost[b], rtol=1e-6)


# ---------------------------------------------------------------- hand-computed tiny cases


def test_tiny_demand_forces_expensive_agent():
    # target 0 needs 2 agents: agent 0 (cost 0) and the cheaper of agents 1, 2 (5 < 6) go there
    cost = np.array([[0, 1], [5, 1], [6, 1]], np.float32)
    assign, diag = cppc_gs(cost, np.ones((3, 2), bool), np.array([2, 0]), np.ones(2, bool))
    np.testing.assert_array_equal(assign, [0, 0, 1])
    assert float(diag.cost) == 6.0 and bool(diag.feasible) and bool(diag.all_met)


def test_tiny_pair_swap():
    # every agent prefers target 0, which target 1 (demand 1) must take one from: agent 0 is the
    # one it costs least to move (2 − 1 < 10 − 1 < 20 − 5)
    cost = np.array([[1, 2], [1, 10], [5, 20]], np.float32)
    assign, diag = cppc_gs(cost, np.ones((3, 2), bool), np.array([1, 1]), np.ones(2, bool))
    np.testing.assert_array_equal(assign, [1, 0, 0])
    assert float(diag.cost) == 8.0


@jax.jit
def _swap_from(cost, auth, demand, start):
    """Greedy swapping alone, from a given assignment."""
    c = _normalised_cost(jnp.asarray(cost, jnp.float32), auth)
    return _greedy_swap(c, auth, jnp.asarray(demand, jnp.int32), start, CppcGsParams())


def test_tiny_three_cycle_only_improvement():
    # from [1, 2, 0] (cost 3) no pair swap or move improves; only the 3-rotation to [0, 1, 2] does
    cost = np.array([[0, 1, 9], [9, 0, 1], [1, 9, 0]], np.float32)
    st = _swap_from(cost, np.ones((3, 3), bool), np.ones(3), np.array([1, 2, 0]))
    np.testing.assert_array_equal(st.assign, [0, 1, 2])
    assert int(st.swaps) == 1 and int(st.moved) == 3 and bool(st.done)


def test_tiny_repair_chain():
    # target 2 is short; only agent 1 may serve it, so the chain 0 → 1 → 2 must move two agents
    auth = np.array([[1, 1, 0], [0, 1, 1], [1, 0, 0]], bool)
    cost = np.ones((3, 3), np.float32)
    st = _swap_from(cost, auth, np.ones(3), np.array([0, 1, 0]))
    np.testing.assert_array_equal(st.assign, [1, 2, 0])
    assert int(st.swaps) == 1 and int(st.moved) == 2
    assign, diag = cppc_gs(cost, auth, np.array([1, 1, 1]), np.ones(3, bool))
    np.testing.assert_array_equal(assign, [1, 2, 0])


def test_tiny_infeasible_and_stranded():
    # only two agents may serve target 0 (demand 3); agent 3 is authorised for the dead target 2
    auth = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1]], bool)
    cost = np.arange(12, dtype=np.float32).reshape(4, 3)
    alive = np.array([True, True, False])
    assign, diag = cppc_gs(cost, auth, np.array([3, 1, 5]), alive)
    np.testing.assert_array_equal(assign, [0, 0, 1, -1])
    assert not bool(diag.feasible) and not bool(diag.all_met)
    np.testing.assert_array_equal(diag.deficit, [1, 0, 0])
    assert int(diag.min_deficit) == 1
    np.testing.assert_array_equal(diag.stranded, [False, False, False, True])
    ref, feas, best = optimal_assignment(cost, auth, np.array([3, 1, 5]), alive)
    np.testing.assert_array_equal(ref, [0, 0, 1, -1])
    assert not feas and best == float(diag.cost) == 0 + 3 + 7


def test_non_finite_cost_forbids_the_pair():
    # agent 0 would be the cheapest at target 1, but its cost there is inf; agent 2 has none usable
    cost = np.array([[np.inf, 0], [1, 1], [np.nan, np.inf]], np.float32)
    assign, diag = cppc_gs(cost, np.ones((3, 2), bool), np.array([0, 2]), np.ones(2, bool))
    np.testing.assert_array_equal(assign, [1, 1, -1])
    assert float(diag.cost) == 1.0 and bool(diag.feasible)
    ref, feas, best = optimal_assignment(cost, np.ones((3, 2), bool), [0, 2], np.ones(2, bool))
    np.testing.assert_array_equal(ref, [1, 1, -1])
    assert feas and best == 1.0


def test_all_targets_dead():
    cost = np.ones((4, 3), np.float32)
    assign, diag = cppc_gs(cost, np.ones((4, 3), bool), np.array([1, 1, 1]), np.zeros(3, bool))
    assert np.all(np.asarray(assign) == -1) and bool(np.all(diag.stranded))
    assert bool(diag.feasible) and float(diag.cost) == 0.0


# ---------------------------------------------------------------- the posterior correction


def test_posterior_prices_are_duals_of_the_lower_bounds():
    """Prices stay ≥ 0, rise on targets that are short at zero price, and the corrected rounding
    meets demands that the cheapest-target rounding misses."""
    cost, auth, demand, alive = (x[0] for x in sample(np.random.default_rng(6), 1))
    valid = jnp.asarray(auth)
    c = _normalised_cost(jnp.asarray(cost), valid)
    p = _posterior_prices(c, valid, jnp.asarray(demand), jnp.asarray(alive), CppcGsParams())
    assert np.all(np.asarray(p) >= 0)

    def rounded_deficit(prices):
        pick = jnp.argmax(jnp.where(valid, prices - c, -jnp.inf), axis=1)
        return np.maximum(demand - np.bincount(np.asarray(pick), minlength=M), 0)

    cheap = rounded_deficit(jnp.zeros(M))
    assert cheap.sum() > 0  # this instance needs the correction
    assert np.all(np.asarray(p)[cheap > 0] > 0)
    assert rounded_deficit(p).sum() < cheap.sum()


def test_posterior_correction_shortens_swapping():
    """The warm start is what the posterior phase is for: far fewer exchanges than from the
    cheapest-target rounding (max_iter 0), with the same optimum."""
    inst = sample(np.random.default_rng(8), BATCH, "types", "box")
    a1, d1 = batched(*inst, CppcGsParams())
    a0, d0 = batched(*inst, CppcGsParams(max_iter=0))
    assert d1.swaps.mean() < 0.5 * d0.swaps.mean()
    np.testing.assert_allclose(d1.cost, d0.cost, rtol=1e-5)


def test_float64_under_x64():
    cost = np.array([[1, 2], [1, 10]], np.float64)
    with jax.enable_x64(True):
        assign, diag = cppc_gs(cost, np.ones((2, 2), bool), np.array([1, 1]), np.ones(2, bool))
        assert diag.cost.dtype == jnp.float64
    np.testing.assert_array_equal(assign, [1, 0])


# ---------------------------------------------------------------- one exchange of the swap phase


def test_each_exchange_is_a_simple_cycle_that_improves_as_predicted():
    """From random valid assignments, the chosen exchange visits each node at most once, and
    applying it changes (total deficit, normalised cost) by exactly its predicted, improving
    amount; no exchange is found only at the optimum."""
    rng = np.random.default_rng(9)
    cost, auth, demand, alive = sample(rng, BATCH, "types", "box")
    valid = jnp.asarray(auth)
    c = jax.vmap(_normalised_cost)(jnp.asarray(cost), valid)
    start = np.argmax(rng.random(auth.shape) * auth, axis=-1).astype(np.int32)  # random valid

    def objective(c, assign):
        load = (assign[:, None] == jnp.arange(M)).sum(0)
        picked = jnp.take_along_axis(c, assign[:, None], 1)[:, 0]
        return jnp.maximum(jnp.asarray(demand[0]) - load, 0).sum(), picked.sum()

    @jax.jit
    @jax.vmap
    def one_step(c, valid, assign):
        cyc = _best_cycle(c, valid, jnp.asarray(demand[0]), assign, CppcGsParams().tol)
        new, _ = _apply_cycle(assign, cyc)
        return cyc, objective(c, assign), objective(c, new)

    cyc, (d0, c0), (d1, c1) = one_step(c, valid, jnp.asarray(start))
    assert np.all(cyc.found)  # a random start is never optimal here
    to = np.asarray(cyc.to)
    for row in to:
        nodes = row[row >= 0]
        assert len(set(nodes.tolist())) == len(nodes) >= 2
    np.testing.assert_array_equal(d1 - d0, cyc.d_deficit)
    np.testing.assert_allclose(c1 - c0, cyc.d_cost, atol=1e-5)
    assert np.all((cyc.d_deficit < 0) | ((cyc.d_deficit == 0) & (cyc.d_cost < 0)))


def test_oracle_matches_brute_force():
    """The oracle itself: lexicographic (least deficit, then least cost) over all 3^6 assignments
    of small random instances, dead targets and stranded agents included."""
    rng = np.random.default_rng(10)
    for _ in range(40):
        n = 6
        cost = rng.uniform(0, 10, (n, M))
        auth = rng.random((n, M)) < 0.6
        demand = rng.integers(0, 4, M)
        alive = rng.random(M) < 0.8
        valid = auth & alive
        choices = [np.flatnonzero(v) if v.any() else [-1] for v in valid]
        best = None
        for a in itertools.product(*choices):
            a = np.array(a)
            load = (a[:, None] == np.arange(M)).sum(0)
            deficit = np.where(alive, np.maximum(demand - load, 0), 0).sum()
            total = cost[a >= 0, a[a >= 0]].sum()
            if best is None or (deficit, total) < best[:2]:
                best = (deficit, total)
        assign, feasible, total = optimal_assignment(cost, auth, demand, alive)
        assert feasible == (best[0] == 0)
        np.testing.assert_allclose(total, best[1], rtol=1e-12)
        assert np.all((assign >= 0) == valid.any(1))
