"""CPPC-GS against the exact optimum, and its runtime (docs/allocation.md).

    .venv/bin/python benchmarks/check_allocation.py [--batch 500] [--seed 0] [--repeats 20]

For each instance family: the relative cost gap to `optimal_assignment` (same lexicographic
objective: least total deficit, then least cost), the fraction feasible, met and correctly flagged,
the number of exchanges, and what the posterior correction buys (exchanges from the cheapest-target
rounding, max_iter = 0). Then the runtime per instance, vmapped over the batch and one at a time
(jitted, after compilation).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

from envs_jax.allocation import CppcGsParams, cppc_gs, optimal_assignment

N = 60
DEMAND = (10, 15, 20)
# the engagement env's agent types (SPEC §5.2): 0 → all targets, 1 → {0, 1}, 2 → {0, 2}
TYPE_MASKS = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 1]], bool)


def sample(rng, batch, masks, spawn, pad=0, destroy=False):
    """Instances on the 50 m map, cost = agent–target distance (m). pad: extra dead targets;
    destroy: kill one random real target per instance (the env's reallocation case)."""
    m = len(DEMAND)
    if spawn == "box":  # the env's spawn: all agents in one 10 × 10 m box
        agents = rng.uniform(0, 40, (batch, 1, 2)) + rng.uniform(0, 10, (batch, N, 2))
    else:
        agents = rng.uniform(0, 50, (batch, N, 2))
    targets = rng.uniform(0, 50, (batch, m + pad, 2))
    cost = np.linalg.norm(agents[:, :, None] - targets[:, None], axis=-1).astype(np.float32)
    if masks == "types":
        auth = np.zeros((batch, N, m + pad), bool)
        auth[:, :, :m] = TYPE_MASKS[np.repeat([0, 1, 2], N // 3)]
    else:  # fully random with a per-instance density: many infeasible, some agents stranded
        auth = rng.random((batch, N, m + pad)) < rng.uniform(0.15, 0.9, (batch, 1, 1))
    demand = np.zeros((batch, m + pad), np.int32)
    demand[:, :m] = DEMAND
    alive = np.zeros((batch, m + pad), bool)
    alive[:, :m] = True
    if destroy:
        alive[np.arange(batch), rng.integers(0, m, batch)] = False
    return cost, auth, demand, alive


def timed(fn, *args, repeats):
    """Median wall seconds of fn(*args) after a compiling call."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def check(name, inst, batched, repeats):
    assign, diag = jax.tree.map(np.asarray, batched(*inst, CppcGsParams()))
    _, diag0 = jax.tree.map(np.asarray, batched(*inst, CppcGsParams(max_iter=0)))
    ref = [optimal_assignment(*x) for x in zip(*inst)]
    feasible = np.array([r[1] for r in ref])
    best = np.array([r[2] for r in ref])
    gap = (diag.cost - best) / np.maximum(best, 1e-9)
    cost, auth, demand, alive = inst
    valid = auth & alive[:, None, :]
    picked = np.take_along_axis(valid, np.maximum(assign, 0)[..., None], -1)[..., 0]
    ok = np.all(np.where(assign >= 0, picked, ~valid.any(-1)), axis=1)
    met = diag.all_met[feasible].mean() if feasible.any() else float("nan")
    print(
        f"{name:<26} {gap.mean():+9.1e} {gap.max():+9.1e} {feasible.mean():5.2f} {met:5.2f}"
        f" {(diag.feasible == feasible).mean():5.2f} {ok.mean():5.2f}"
        f" {diag.converged.mean():5.2f} {diag.swaps.mean():5.1f} {diag.swaps.max():4d}"
        f" {diag0.swaps.mean():5.1f} {diag0.swaps.max():4d}"
    )
    t_batch = timed(batched, *inst, CppcGsParams(), repeats=repeats)
    return t_batch / len(inst[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--sweep", action="store_true", help="also sweep beta0 and step_scale")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"jax {jax.__version__} on {jax.devices()[0].device_kind} ({os.cpu_count()} cores, load"
        f" average {load}); N={N}, demand={DEMAND}"
    )
    print(f"{args.batch} instances per family; gap = (ours - optimum) / optimum")
    batched = jax.jit(jax.vmap(cppc_gs, in_axes=(0, 0, 0, 0, None)))
    families = [
        ("types, uniform", dict(masks="types", spawn="uniform")),
        ("types, box spawn", dict(masks="types", spawn="box")),
        ("random masks, uniform", dict(masks="random", spawn="uniform")),
        ("random masks, box spawn", dict(masks="random", spawn="box")),
        ("types, box, pad 8, 1 dead", dict(masks="types", spawn="box", pad=5, destroy=True)),
    ]
    print(
        f"{'family':<26} {'gap mean':>9} {'gap max':>9} {'feas':>5} {'met*':>5} {'flag':>5}"
        f" {'valid':>5} {'conv':>5} {'swaps':>5} {'max':>4} {'swap0':>5} {'max':>4}"
    )
    per = {}
    for name, kw in families:
        per[name] = check(name, sample(rng, args.batch, **kw), batched, args.repeats)

    print(
        "met*: all demands met, among feasible instances; flag: diagnostics.feasible equals the"
        " oracle's;\nvalid: every agent on an alive authorised target (or -1 when it has none);"
        " conv: no improving\nexchange left; swaps: exchanges applied; swap0: the same from the"
        " cheapest-target rounding (max_iter=0)"
    )
    print("runtime per instance (median of repeats, after compilation):")
    for name, sec in per.items():
        print(f"  vmapped x{args.batch:<5} {name:<26} {sec * 1e6:8.1f} us")
    inst = sample(rng, 20, "types", "box")
    single = jax.jit(cppc_gs)
    t0 = time.perf_counter()
    jax.block_until_ready(single(*(x[0] for x in inst)))
    compile_s = time.perf_counter() - t0
    secs = [timed(single, *(x[b] for x in inst), repeats=args.repeats) for b in range(20)]
    print(
        f"  single call (jit), 20 instances, types, box spawn: median {np.median(secs) * 1e6:.1f}"
        f" us, max {np.max(secs) * 1e6:.1f} us; compile {compile_s:.2f} s"
    )
    if args.sweep:
        sweep(rng, args.batch, batched)


def sweep(rng, batch, batched):
    """Exchanges needed after the posterior phase, by beta0 and step_scale (κ): mean/max."""
    print("posterior-phase sweep, types masks: swaps mean/max; worst gap to the optimum of the row")
    print(f"{'spawn':<8} {'beta0':>6}" + "".join(f" {'k=' + str(k):>9}" for k in (1, 2, 4)))
    for spawn in ("uniform", "box"):
        inst = sample(rng, batch, "types", spawn)
        best = np.array([optimal_assignment(*x)[2] for x in zip(*inst)])
        for beta0 in (0.1, 1.0, 10.0):
            row, worst = [], 0.0
            for kappa in (1.0, 2.0, 4.0):
                _, d = batched(*inst, CppcGsParams(beta0=beta0, step_scale=kappa))
                row.append(f"{float(d.swaps.mean()):5.1f}/{int(d.swaps.max()):<3d}")
                worst = max(worst, float(np.max((np.asarray(d.cost) - best) / best)))
            cells = "".join(f" {r:>9}" for r in row)
            print(f"{spawn:<8} {beta0:6.1f}{cells}  gap max {worst:+.1e}")


if __name__ == "__main__":
    main()
