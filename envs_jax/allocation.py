"""CPPC-GS task allocation: confidence-proxy-driven posterior correction and greedy swapping.

Paper §4.1, Algorithm 2, Appendix A Table A1 (max_iter 30, α 200, δ 1e-8); the algorithm itself is
unpublished and SPEC §7 fixes the definition implemented here (choices: docs/allocation.md).

The problem: agents i < N, targets j < M (padded; `alive` toggles them, so a change in the number of
targets needs no recompilation). Minimise Σ_i cost[i, assign_i] with every agent on an alive,
authorised target and every alive target j holding at least demand_j agents. When the demands
cannot all be met, the total deficit Σ_j max(0, demand_j − load_j) is minimised first, then cost.

1. POSTERIOR CORRECTION. confidence_ij = softmax_j over valid targets of β·(p_j − ĉ_ij), ĉ the cost
   normalised to [0, 1]; for max_iter sweeps β is annealed geometrically from beta0 to α and the
   price of every alive target is corrected by (log(N_d + δ) − log(load + δ))/β, load the expected
   (soft) load, projected to p ≥ 0 (a lower bound constraint has a non-negative dual). Dividing by β
   makes the step a multiplicative correction of the confidences, conf_ij·N_d/load_j, before the
   softmax renormalises them (`step_scale` κ multiplies it; 1 is the literal reading).
2. ROUNDING. Each agent takes its most confident target, argmax_j (p_j − ĉ_ij).
3. GREEDY SWAPPING. This is a transportation problem with a convex (deficit) penalty per target, so
   an assignment is optimal iff the residual graph has no negative cycle. Agents collapse onto a
   graph of M + 1 nodes: the targets plus a node T for "one agent fewer / more". Edge j → k is the
   best move of one agent from j to k (cost change); T → j removes one agent from j, j → T adds one
   (their weight is the change in deficit). A simple cycle among targets is a pair swap (length 2)
   or a rotation; a cycle through T is a chain: a move from a surplus target or a repair chain into
   a target short of agents. Weights are (deficit change, cost change) compared lexicographically,
   so repairs come first and no big-M constant is needed. Each step applies the most improving
   simple cycle among the best closed walks of every length ≤ M + 1 (min-plus matrix powers with
   predecessors); the fewest-edge negative closed walk is always simple, so one is found whenever
   any improving exchange exists, and the loop stops only at the optimum (or after max_swaps).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from scipy.optimize import linear_sum_assignment

_BIG_D = 1 << 20  # deficit weight of a missing edge; larger than any simple cycle's sum
_HALL_MAX_TARGETS = 12  # Hall's condition enumerates 2^M target subsets
_MAX_TARGETS = 30  # the swap phase marks visited nodes (M + 1 of them) in an int32 bitmask


@struct.dataclass
class CppcGsParams:
    """CPPC-GS parameters (paper Table A1 names). Numeric ones are pytree leaves (vmappable)."""

    alpha: float = 200.0  # α: final inverse temperature of the confidence softmax (Table A1)
    delta: float = 1e-8  # δ: bias in log(N_d + δ) − log(load + δ) (Table A1)
    beta0: float = 1.0  # first sweep's inverse temperature (ours; annealed geometrically to α)
    step_scale: float = 1.0  # κ: price step κ·log-ratio/β (ours)
    tol: float = 1e-5  # an exchange must improve the normalised cost by more than this (ours)
    max_iter: int = struct.field(pytree_node=False, default=30)  # posterior sweeps (Table A1)
    max_swaps: int = struct.field(pytree_node=False, default=256)  # greedy exchanges bound (ours)


class CppcGsDiagnostics(NamedTuple):
    """What the allocation achieved. Shapes for one instance; vmap adds a leading axis.

    feasible:    bool[]   every alive target's demand can be met (Hall's condition, exact)
    all_met:     bool[]   every alive target's demand is met by `assign`
    demand_met:  bool[M]  load ≥ demand (True for dead targets)
    deficit:     i32[M]   max(0, demand − load) on alive targets, 0 on dead ones (paper Fig. 7)
    min_deficit: i32[]    the least total deficit any assignment can reach (0 iff feasible)
    load:        i32[M]   agents assigned to each target
    stranded:    bool[N]  agents with no alive authorised target; they get assign = −1
    cost:        f[]      Σ cost[i, assign_i] over assigned agents (input units)
    rounded_cost: f[]     the same after rounding, before swapping
    sweeps:      i32[]    posterior-correction sweeps run (max_iter)
    swaps:       i32[]    exchanges (cycles) applied by greedy swapping
    moved:       i32[]    agent reassignments those exchanges made
    converged:   bool[]   swapping stopped because no improving exchange was left
    """

    feasible: jax.Array
    all_met: jax.Array
    demand_met: jax.Array
    deficit: jax.Array
    min_deficit: jax.Array
    load: jax.Array
    stranded: jax.Array
    cost: jax.Array
    rounded_cost: jax.Array
    sweeps: jax.Array
    swaps: jax.Array
    moved: jax.Array
    converged: jax.Array


def _normalised_cost(cost: jax.Array, valid: jax.Array) -> jax.Array:
    """cost f[N, M] affinely mapped to [0, 1] over the valid entries (0 elsewhere). A positive
    affine map of all costs leaves the optimal assignment unchanged (every agent counts once)."""
    inf = jnp.asarray(jnp.inf, cost.dtype)
    lo = jnp.min(jnp.where(valid, cost, inf))
    hi = jnp.max(jnp.where(valid, cost, -inf))
    lo = jnp.where(jnp.isfinite(lo), lo, 0.0)
    span = jnp.where(hi > lo, hi - lo, 1.0)
    return jnp.where(valid, (cost - lo) / span, 0.0)


def _posterior_prices(c, valid, demand, alive, params: CppcGsParams) -> jax.Array:
    """Prices f[M] after max_iter posterior-correction sweeps; c: normalised cost f[N, M]."""
    n_iter = params.max_iter
    dt = c.dtype
    # work on [M, N]: the softmax then reduces over the leading axis, 2–3× faster on CPU than a
    # reduction over a minor axis of size M
    c, valid = c.T, valid.T
    log_d = jnp.log(demand.astype(dt) + params.delta)

    def sweep(t, p):
        frac = t / max(n_iter - 1, 1)
        beta = params.beta0 * (params.alpha / params.beta0) ** frac
        logits = jnp.where(valid, beta * (p[:, None] - c), -1e30)
        conf = jax.nn.softmax(logits, axis=0) * valid  # stranded agents' columns become zero
        load = conf.sum(axis=1)
        step = params.step_scale * (log_d - jnp.log(load + params.delta)) / beta
        return jnp.where(alive, jnp.maximum(p + step, 0.0), 0.0)

    return jax.lax.fori_loop(0, n_iter, sweep, jnp.zeros(c.shape[0], dt))


def _hall_defect(valid: jax.Array, need: jax.Array) -> jax.Array:
    """max(0, max over target subsets S of Σ_S need − #agents with a valid target in S): the least
    total deficit (König–Ore defect form of Hall's theorem). valid: bool[N, M], need: i32[M]."""
    m = valid.shape[1]
    subsets = np.arange(1, 2**m, dtype=np.int32)  # bit j set = target j in S
    bits = (subsets[:, None] >> np.arange(m)) & 1  # [2^M − 1, M]
    code = jnp.sum(valid.astype(jnp.int32) << jnp.arange(m, dtype=jnp.int32), axis=1)  # [N]
    touches = (code[:, None] & subsets[None, :]) != 0  # [N, 2^M − 1]
    gap = jnp.asarray(bits) @ need - touches.sum(axis=0)
    return jnp.maximum(gap.max(), 0).astype(jnp.int32)


class _SwapState(NamedTuple):
    assign: jax.Array  # i32[N]
    swaps: jax.Array  # i32[]
    moved: jax.Array  # i32[]
    done: jax.Array  # bool[]: no improving exchange left


class _Cycle(NamedTuple):
    found: jax.Array
    frm: jax.Array
    to: jax.Array
    d_deficit: jax.Array
    d_cost: jax.Array
    agent: jax.Array


def _best_cycle(c, valid, need, assign, tol):
    """The most improving exchange of the current assignment.

    c: f[N, M] normalised cost, valid: bool[N, M], need: i32[M] (−1 on dead targets), assign: i32[N]
    -> _Cycle: its edges as node pairs frm, to i32[L] (nodes 0 = T, 1 + j = target j; −1 past its
    end; L = M + 1, the longest simple cycle), its predicted change in total deficit (i32[]) and
    normalised cost (f[]), and agent[j, k] i32[M, M], the best agent at target j to move to k.
    """
    m = c.shape[1]
    s = m + 1
    L = m + 1
    dt = c.dtype
    inf = jnp.asarray(jnp.inf, dt)
    at = assign[:, None] == jnp.arange(m)[None, :]  # bool[N, M]
    load = at.sum(axis=0)
    cur = jnp.sum(jnp.where(at, c, 0.0), axis=1)
    gain = jnp.where(valid & ~at, c - cur[:, None], inf)  # f[N, M]: move agent i to k
    table = jnp.where(at[:, :, None], gain[:, None, :], inf)  # f[N, j, k]
    exch = table.min(axis=0)
    agent = table.argmin(axis=0).astype(jnp.int32)

    # edge weights (deficit change, cost change); missing edges get (_BIG_D, inf)
    wc = jnp.full((s, s), inf).at[1:, 1:].set(exch).at[0, 1:].set(0.0).at[1:, 0].set(0.0)
    ok = jnp.zeros((s, s), bool).at[1:, 1:].set(jnp.isfinite(exch))
    alive = need >= 0  # dead targets carry need −1
    ok = ok.at[0, 1:].set(alive & (load >= 1)).at[1:, 0].set(alive)
    wd = jnp.zeros((s, s), jnp.int32)
    wd = wd.at[0, 1:].set((load <= need).astype(jnp.int32))  # losing a needed agent
    wd = wd.at[1:, 0].set(-(load < need).astype(jnp.int32))  # filling a short target
    wd = jnp.where(ok, wd, _BIG_D)
    wc = jnp.where(ok, wc, inf)

    def power(carry, _):
        dd, dc = carry  # best walks of length k from s to v: [S, S]
        sd = jnp.minimum(dd[:, :, None] + wd[None, :, :], _BIG_D)  # [s, u, v]
        sc = dc[:, :, None] + wc[None, :, :]
        best_d = sd.min(axis=1)
        sc = jnp.where(sd == best_d[:, None, :], sc, inf)
        pred = sc.argmin(axis=1).astype(jnp.int32)
        nxt = (best_d, sc.min(axis=1))
        return nxt, (nxt, pred)

    first_pred = jnp.broadcast_to(jnp.arange(s, dtype=jnp.int32)[:, None], (s, s))
    _, ((dds, dcs), preds) = jax.lax.scan(power, (wd, wc), None, length=L - 1)
    dds = jnp.concatenate([wd[None], dds])  # [L, S, S]: index k − 1 for walks of k edges
    dcs = jnp.concatenate([wc[None], dcs])
    preds = jnp.concatenate([first_pred[None], preds])

    # walk back each closed walk (length k, start s) to its edges and test it is a simple cycle
    lengths = jnp.arange(1, L + 1, dtype=jnp.int32)[:, None] * jnp.ones((1, s), jnp.int32)
    starts = jnp.ones((L, 1), jnp.int32) * jnp.arange(s, dtype=jnp.int32)[None, :]  # [L, S]

    def back(t, carry):  # one step back along every walk at once; a node seen twice => not simple
        node, seen, simple = carry
        on = lengths - 1 - t >= 0
        bit = jnp.left_shift(1, node)
        simple = simple & ~(on & ((seen & bit) != 0))
        seen = jnp.where(on, seen | bit, seen)
        prev = preds[jnp.maximum(lengths - 1 - t, 0), starts, node]
        return jnp.where(on, prev, node), seen, simple

    init = (starts, jnp.zeros((L, s), jnp.int32), jnp.ones((L, s), bool))
    _, _, simple = jax.lax.fori_loop(0, L, back, init)
    cyc_d = jnp.diagonal(dds, axis1=1, axis2=2)  # [L, S]
    cyc_c = jnp.diagonal(dcs, axis1=1, axis2=2)
    improving = (cyc_d < 0) | ((cyc_d == 0) & (cyc_c < -tol))
    cand = (simple & improving).reshape(-1)
    key_d = jnp.where(cand, cyc_d.reshape(-1), _BIG_D)
    key_c = jnp.where(cand & (key_d == key_d.min()), cyc_c.reshape(-1), inf)
    pick = jnp.argmin(key_c)
    found = cand.any()
    k, start = pick // s + 1, pick % s

    def edges(t, carry):  # the picked walk's edges, last first
        node, frm, to = carry
        on = t < k
        prev = preds[jnp.maximum(k - 1 - t, 0), start, node]
        frm = frm.at[t].set(jnp.where(on, prev, -1))
        to = to.at[t].set(jnp.where(on, node, -1))
        return jnp.where(on, prev, node), frm, to

    neg1 = -jnp.ones(L, jnp.int32)
    _, frm, to = jax.lax.fori_loop(0, L, edges, (start.astype(jnp.int32), neg1, neg1))
    return _Cycle(found, frm, to, key_d[pick], key_c[pick], agent)


def _apply_cycle(assign: jax.Array, cyc: _Cycle) -> tuple[jax.Array, jax.Array]:
    """Move the cycle's agents: -> (assign i32[N], number moved i32[])."""
    move = cyc.found & (cyc.frm >= 1) & (cyc.to >= 1)  # target → target edges move one agent
    # agent[j, k] is over targets, nodes are 1 + j; a simple cycle leaves each target at most
    # once, so the moved agents are distinct
    who = cyc.agent[jnp.clip(cyc.frm - 1, 0), jnp.clip(cyc.to - 1, 0)]
    who = jnp.where(move, who, assign.shape[0])
    assign = assign.at[who].set((cyc.to - 1).astype(jnp.int32), mode="drop")
    return assign, move.sum().astype(jnp.int32)


def _greedy_swap(c, valid, need, assign, params: CppcGsParams) -> _SwapState:
    """Cancel improving cycles until none is left or max_swaps were applied."""

    def cond(st: _SwapState):
        return ~st.done & (st.swaps < params.max_swaps)

    def body(st: _SwapState):
        cyc = _best_cycle(c, valid, need, st.assign, params.tol)
        assign, moved = _apply_cycle(st.assign, cyc)
        return _SwapState(
            assign=assign,
            swaps=st.swaps + cyc.found.astype(jnp.int32),
            moved=st.moved + moved,
            done=~cyc.found,
        )

    zero = jnp.zeros((), jnp.int32)
    return jax.lax.while_loop(cond, body, _SwapState(assign, zero, zero, jnp.zeros((), bool)))


DEFAULT_PARAMS = CppcGsParams()


@jax.jit
def cppc_gs(
    cost: jax.Array,
    authorized: jax.Array,
    demand: jax.Array,
    alive: jax.Array,
    params: CppcGsParams = DEFAULT_PARAMS,
) -> tuple[jax.Array, CppcGsDiagnostics]:
    """Allocate agents to targets (SPEC §7). Pure, jittable, vmappable; fixed shapes.

    cost: f[N, M] (a non-finite entry forbids the pair), authorized: bool[N, M], demand: i32[M],
    alive: bool[M] -> (assign i32[N], CppcGsDiagnostics); assign is −1 for a stranded agent, one
    with no alive authorised target.
    """
    cost = jnp.asarray(cost)
    if cost.shape[1] > _MAX_TARGETS:
        raise ValueError(f"cppc_gs supports at most {_MAX_TARGETS} targets, got {cost.shape[1]}")
    if not jnp.issubdtype(cost.dtype, jnp.floating):
        cost = cost.astype(jnp.float32)
    n, m = cost.shape
    alive = jnp.asarray(alive, bool)
    # a non-finite cost marks the pair unusable, like a missing authorisation
    valid = jnp.asarray(authorized, bool) & alive[None, :] & jnp.isfinite(cost)
    stranded = ~valid.any(axis=1)
    demand = jnp.maximum(jnp.asarray(demand, jnp.int32), 0)
    need = jnp.where(alive, demand, -1)  # −1 marks a dead target for the swap graph
    c = _normalised_cost(cost, valid)

    # POSTERIOR CORRECTION + ROUNDING
    prices = _posterior_prices(c, valid, demand, alive, params)
    score = jnp.where(valid, prices[None, :] - c, -jnp.inf)
    assign0 = jnp.where(stranded, -1, jnp.argmax(score, axis=1)).astype(jnp.int32)

    # GREEDY SWAPPING
    st = _greedy_swap(c, valid, need, assign0, params)

    # DIAGNOSTICS
    def total(a):
        picked = jnp.take_along_axis(cost, jnp.maximum(a, 0)[:, None], axis=1)[:, 0]
        return jnp.sum(jnp.where(a >= 0, picked, 0.0))

    load = (st.assign[:, None] == jnp.arange(m)[None, :]).sum(axis=0).astype(jnp.int32)
    deficit = jnp.where(alive, jnp.maximum(demand - load, 0), 0).astype(jnp.int32)
    if m <= _HALL_MAX_TARGETS:
        min_deficit = _hall_defect(valid & ~stranded[:, None], jnp.where(alive, demand, 0))
    else:  # too many subsets to enumerate: trust the (lexicographically optimal) swap result
        min_deficit = deficit.sum()
    diag = CppcGsDiagnostics(
        feasible=min_deficit == 0,
        all_met=jnp.all(deficit == 0),
        demand_met=deficit == 0,
        deficit=deficit,
        min_deficit=min_deficit,
        load=load,
        stranded=stranded,
        cost=total(st.assign),
        rounded_cost=total(assign0),
        sweeps=jnp.asarray(params.max_iter, jnp.int32),
        swaps=st.swaps,
        moved=st.moved,
        converged=st.done,
    )
    return st.assign, diag


def optimal_assignment(cost, authorized, demand, alive) -> tuple[np.ndarray, bool, float]:
    """The exact optimum (reference oracle; numpy/scipy, not jitted).

    Each alive target j becomes demand_j "demand" slots, whose cost carries a bonus larger than any
    difference in total cost (so they are filled first, as many as possible), plus free slots for
    the surplus agents; `linear_sum_assignment` then solves the lexicographic problem exactly.
    cost: f[N, M], authorized: bool[N, M], demand: i[M], alive: bool[M]
    -> (assign int[N] (−1 for stranded agents), feasible (all demands met), total_cost)
    """
    cost = np.asarray(cost, np.float64)
    n, m = cost.shape
    alive = np.asarray(alive, bool)
    valid = np.asarray(authorized, bool) & alive[None, :] & np.isfinite(cost)
    demand = np.maximum(np.asarray(demand, np.int64), 0)
    rows = np.flatnonzero(valid.any(axis=1))
    assign = -np.ones(n, np.int64)
    if rows.size == 0:
        return assign, bool(not np.any(demand[alive] > 0)), 0.0
    sub = cost[rows]
    span = np.ptp(sub[valid[rows]]) if valid[rows].any() else 0.0
    bonus = 2.0 * rows.size * (span + 1.0)
    cols, col_cost, col_demand = [], [], []
    for j in np.flatnonzero(alive):
        d = min(int(demand[j]), rows.size)
        col = np.where(valid[rows, j], sub[:, j], np.inf)
        for k in range(rows.size):  # demand slots first, then free slots
            cols.append(j)
            col_cost.append(col - bonus if k < d else col)
            col_demand.append(k < d)
    big = np.stack(col_cost, axis=1)
    r, ci = linear_sum_assignment(big)
    cols = np.asarray(cols)
    assign[rows[r]] = cols[ci]
    filled = int(np.asarray(col_demand)[ci].sum())
    feasible = filled == int(demand[alive].sum())
    picked = assign >= 0
    return assign, bool(feasible), float(cost[picked, assign[picked]].sum())
