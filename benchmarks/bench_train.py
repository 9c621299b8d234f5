"""Trainer throughput of P-DGN on spread (paper config), its GFLOP/s against a matmul roofline,
against PyTorch, 5 vmapped seeds against 5 sequential runs, and a sweep (P points × 5 seeds in one
program) against its P 5-seed runs one after the other.

    make bench-train                      # writes docs/benchmarks/bench_train.md
    .venv/bin/python benchmarks/bench_train.py [--quick] [--rounds R] [--out PATH] [--no-torch]

Measured in one run, so that ratios share the (noisy, shared) machine's state; every timing is
repeated in interleaved rounds and reported as the median (and the best) of the rounds, with the
CPU time of this process (all threads) beside the wall time: CPU time/wall time says how many
cores the program kept busy, and other processes' load moves it less than the wall time.
1. update step (`ParamAgent.update`, S = 512 transitions × N = 5 agents, `epoch` steps scanned
   in one program like `Trainer.learn`) for 1 seed and 5 vmapped seeds; training
   (`Trainer.train_chunk`: collection + `epoch` updates per episode) for 1 seed, 5 vmapped seeds
   and 5 sequential 1-seed runs; compile times apart; every chunk takes its traced settings as
   per-lane arguments (hparams.py), as `pdgn train` does;
2. GFLOP/s of the update: FLOPs from XLA's cost analysis, cross-checked with an analytic count of
   the networks' matmuls, against (a) a 2048³ f32 matmul and (b) the update's own matmul shapes
   (forward, input-gradient and weight-gradient forms, weighted by use) timed alone;
3. the same update in PyTorch eager (`benchmarks/torch_update.py`, subprocess per round, same
   threads), when torch is installed (`make install-torch`), after checking that both compute the
   same step: one deterministic update (policy mean) from the same parameters and batch;
4. the update compiled with this jaxlib's default YNNPACK fusions (what `pdgn_jax` turns off, see
   pdgn_jax/__init__.py) beside the project's setting;
5. `pdgn sweep`'s case: P = 4 points that differ only in lr_critic (a traced setting) × 5 seeds as
   the 20 lanes of one `train_chunk`, against the P 5-seed runs, one after the other, of one
   compiled 5-lane program (same shapes; each point's values are its arguments);
6. 4 seeds over 1 → 2 → 4 forced host devices (`benchmarks/bench_scaling.py`, a process each).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import bench_scaling  # benchmarks/, beside this script: section 6 (devices)
import jax
import jax.numpy as jnp
import numpy as np
from bench_flops import SEEDS, analytic_flops, cost_flops, roofline
from bench_timing import Timing, compile_timed, fmt_time, header, run_once
from bench_torch import pick, torch_available, torch_check, torch_round
from gendoc import write_generated
from jax import lax

import pdgn_jax  # noqa: F401  (first: sets XLA_FLAGS before JAX starts its CPU backend)
from pdgn_jax.config import TrainConfig, resolve
from pdgn_jax.learner.hparams import structure
from pdgn_jax.learner.replay import add, sample
from pdgn_jax.learner.trainer import RunnerState, Trainer

ROOT = Path(__file__).resolve().parent.parent
YNN_DEFAULT = {  # this jaxlib's default YNNPACK fusions (dots, reductions), for the side-by-side
    "xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_INDIVIDUAL_DOT,"
    "LIBRARY_FUSION_TYPE_REDUCE"
}
# the sweep's points: one traced setting, so all P points train as lanes of one program
SWEEP = ("lr_critic", (1e-2, 3e-3, 1e-3, 3e-4))
TARGETS = {"roofline": 0.60, "torch": 2.0, "seeds": 1.0, "sweep": 0.9}


# SETUP
def filled_state(
    trainer: Trainer, seeds: list[int], configs: list[TrainConfig] | None = None, episodes: int = 8
) -> RunnerState:
    """Seeds past warm-up with full buffers: `episodes` ε = 1 episodes collected per seed, tiled
    over the whole ring buffer (realistic memory footprint and sampling); each lane's traced
    settings from its config in `configs` (`Trainer.init`)."""
    state = trainer.init(seeds, configs)

    def one(seed):
        keys = jax.random.split(seed.key, episodes)
        traj, _, _ = jax.vmap(lambda k: trainer.rollout(seed.agent, k, 1.0, False))(keys)
        flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), traj)
        cap = seed.buffer.capacity
        index = jnp.arange(cap) % flat.reward.shape[0]
        data = jax.tree.map(lambda x: x[index], flat)
        return seed.replace(buffer=add(seed.buffer, data, jnp.ones(cap, bool)))

    seeds_state = jax.jit(jax.vmap(one))(state.seeds)
    return state.replace(seeds=seeds_state, episode=jnp.asarray(trainer.config.warmup_episodes))


def lanes(state: RunnerState, start: int, stop: int) -> RunnerState:
    """Lanes start..stop-1 of `state` (a copy: train_chunk donates what it is given)."""
    return state.replace(
        seeds=jax.tree.map(lambda x: x[start:stop], state.seeds),
        hparams=jax.tree.map(lambda x: x[start:stop], state.hparams),
    )


# UPDATE
def update_programs(trainer: Trainer, state: RunnerState, options=None):
    """(1 seed, 5 vmapped seeds) programs of `epoch` updates each on one sampled batch."""
    agent, c = trainer.agent, trainer.config

    def steps(agent_state, batch, key):
        return lax.scan(
            lambda s, k: agent.update(s, batch, k), agent_state, jax.random.split(key, c.epoch)
        )

    mapped_steps = jax.custom_batching.sequential_vmap(steps)  # seed_axis = "map"

    def updates(agent_state, buffer, key, steps=steps):
        k_sample, k_steps = jax.random.split(key)
        return steps(agent_state, sample(buffer, k_sample, c.batch_size), k_steps)

    keys = jax.random.split(jax.random.PRNGKey(7), SEEDS)
    seeds = state.seeds
    args1 = (pick(seeds.agent, 0), pick(seeds.buffer, 0), keys[0])
    args5 = (seeds.agent, seeds.buffer, keys)
    one, c1 = compile_timed(jax.jit(updates), *args1, options=options)
    many, c5 = compile_timed(jax.jit(jax.vmap(updates)), *args5, options=options)

    def mapped(agent_state, buffer, key):  # the buffer stays out of the per-seed loop
        return updates(agent_state, buffer, key, steps=mapped_steps)

    seq, _ = compile_timed(jax.jit(jax.vmap(mapped)), *args5, options=options)
    # FLOPs of one gradient step (cost analysis counts a loop body once: use the step alone)
    batch = sample(pick(seeds.buffer, 0), keys[0], c.batch_size)
    step1 = jax.jit(agent.update).lower(args1[0], batch, keys[1]).compile()
    batches = jax.vmap(lambda b, k: sample(b, k, c.batch_size))(seeds.buffer, keys)
    step5 = jax.jit(jax.vmap(agent.update)).lower(seeds.agent, batches, keys).compile()
    return {
        "one": (one, args1, c1),
        "many": (many, args5, c5),
        "map": (seq, args5, c5),
        "flops1": cost_flops(step1),
        "flops5": cost_flops(step5),
    }


# TRAINING
def chunk_programs(trainer: Trainer, state: RunnerState, episodes: int):
    """Compiled `Trainer.train_chunk` for 5 seeds (seed_axis "map" and "vmap") and for 1 seed
    (used 5 times in sequence)."""
    singles = [lanes(state, i, i + 1) for i in range(SEEDS)]
    out = {}
    for axis in ("map", "vmap"):
        variant = Trainer(dataclasses.replace(trainer.config, seed_axis=axis), trainer.env)
        copy = jax.tree.map(jnp.copy, state)  # train_chunk donates its state: keep the caller's
        compiled, seconds = compile_timed(Trainer.train_chunk, variant, copy, episodes)
        out[axis] = (compiled, copy, seconds)
    one, c1 = compile_timed(Trainer.train_chunk, trainer, singles[0], episodes)
    out["one"] = (one, singles, c1)
    return out


def sweep_programs(trainer: Trainer, episodes: int):
    """The sweep's one program: P points × SEEDS seeds as lanes (`sweep._lanes`' order: every
    seed of the first point, then of the second, …), and the states of the P separate SEEDS-seed
    runs, each the same lanes as its part of the sweep. The separate runs need no program of
    their own: their states have the 5-seed chunk's shapes and differ only in the lane values
    they pass, so they call `chunk_programs`' compiled "map" chunk (seed_axis map: the paper
    config's, so the sweep's too)."""
    name, values = SWEEP
    points = [dataclasses.replace(trainer.config, **{name: v}) for v in values]
    if any(structure(p) != structure(trainer.config) for p in points):
        raise SystemExit(
            f"bench_train: {name} is not traced; the sweep would be {len(values)} programs"
        )
    seeds = list(range(SEEDS)) * len(points)
    state = filled_state(trainer, seeds, [p for p in points for _ in range(SEEDS)])
    separate = [lanes(state, j * SEEDS, (j + 1) * SEEDS) for j in range(len(points))]
    sweep, seconds = compile_timed(Trainer.train_chunk, trainer, state, episodes)
    return sweep, state, seconds, separate


def run_chunk(compiled, state: RunnerState, episode):
    """One call; returns the new state (the old one is donated) and (wall, cpu)."""
    state = state.replace(episode=jnp.asarray(episode, jnp.int32))  # no eval inside the chunk
    wall, cpu, (state, _) = run_once(compiled, state)
    return state, wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds, smaller roofline")
    parser.add_argument("--rounds", type=int, default=None, help="interleaved rounds (default 3)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per chunk call")
    parser.add_argument("--out", type=Path, default=None, help="markdown file to (re)write")
    parser.add_argument("--no-torch", action="store_true", help="skip the PyTorch side-by-side")
    args = parser.parse_args()
    rounds = args.rounds or (2 if args.quick else 3)
    episodes = args.episodes or (1 if args.quick else 2)
    lines = header()
    print("\n".join(lines), flush=True)

    config = resolve("spread", "pdgn", "paper")
    trainer = Trainer(config)
    env = trainer.env
    state = filled_state(trainer, list(range(SEEDS)))
    c = config

    print("compiling …", flush=True)
    upd = update_programs(trainer, state)
    upd_ynn = update_programs(trainer, state, YNN_DEFAULT)
    print(f"update programs compiled ({upd['one'][2]:.0f} s, {upd['many'][2]:.0f} s)", flush=True)
    chunks = chunk_programs(trainer, state, episodes)
    print(f"train_chunk compiled ({chunks['one'][2]:.0f} s, {chunks['map'][2]:.0f} s)", flush=True)
    sweep, sweep_state, sweep_compile, separate = sweep_programs(trainer, episodes)
    P = len(SWEEP[1])
    print(f"sweep compiled ({sweep_compile:.0f} s)", flush=True)
    do_torch = not args.no_torch and torch_available()

    check = None
    if do_torch:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            check = torch_check(trainer, state, Path(tmp))
        print(f"torch check: {check}", flush=True)
    t = {
        k: Timing([], [])
        for k in ("u1", "u5", "um", "y1", "y5", "cm", "cv", "seq", "c1", "sw", "sep")
    }
    torch_runs = []
    states = {"cm": chunks["map"][1], "cv": chunks["vmap"][1]}
    singles = list(chunks["one"][1])
    for r in range(rounds):
        for key, (fn, fargs, _) in (
            ("u1", upd["one"]),
            ("u5", upd["many"]),
            ("um", upd["map"]),
            ("y1", upd_ynn["one"]),
            ("y5", upd_ynn["many"]),
        ):
            wall, cpu, _ = run_once(fn, *fargs)
            t[key].walls.append(wall), t[key].cpus.append(cpu)
        for key, axis in (("cm", "map"), ("cv", "vmap")):
            states[key], wall, cpu = run_chunk(chunks[axis][0], states[key], c.warmup_episodes)
            if r > 0:  # the first call of each program pays for first-touch of its buffers
                t[key].walls.append(wall), t[key].cpus.append(cpu)
        seq_wall = seq_cpu = 0.0
        for i in range(SEEDS):
            singles[i], wall, cpu = run_chunk(chunks["one"][0], singles[i], c.warmup_episodes)
            seq_wall, seq_cpu = seq_wall + wall, seq_cpu + cpu
            if i == 0 and r > 0:
                t["c1"].walls.append(wall), t["c1"].cpus.append(cpu)
        if r > 0:
            t["seq"].walls.append(seq_wall), t["seq"].cpus.append(seq_cpu)
        sweep_state, wall, cpu = run_chunk(sweep, sweep_state, c.warmup_episodes)
        if r > 0:
            t["sw"].walls.append(wall), t["sw"].cpus.append(cpu)
        sep_wall = sep_cpu = 0.0
        for j in range(P):
            separate[j], wall, cpu = run_chunk(chunks["map"][0], separate[j], c.warmup_episodes)
            sep_wall, sep_cpu = sep_wall + wall, sep_cpu + cpu
        if r > 0:
            t["sep"].walls.append(sep_wall), t["sep"].cpus.append(sep_cpu)
        if do_torch:
            run = torch_round(steps=5 if args.quick else 10)
            if run:
                torch_runs.append(run)
        print(f"round {r + 1}/{rounds} done, load {os.getloadavg()[0]:.1f}", flush=True)
    if rounds == 1:  # keep something for the chunk timings
        for k in ("cm", "cv", "c1", "seq", "sw", "sep"):
            t[k] = Timing([float("nan")], [float("nan")])
    roof = roofline(config, env, rounds, args.quick)

    # derived numbers
    E = c.epoch
    rows = c.batch_size * env.num_agents
    flops_an = analytic_flops(config, env)
    per_up1, per_up5 = t["u1"].wall / E, t["u5"].wall / E
    gf1, gf5 = upd["flops1"] / per_up1 / 1e9, upd["flops5"] / per_up5 / 1e9
    steps_ep = env.max_steps
    ep1 = episodes / t["c1"].wall
    ep5 = SEEDS * episodes / t["cm"].wall
    ep5v = SEEDS * episodes / t["cv"].wall
    epseq = SEEDS * episodes / t["seq"].wall
    ep_sw, ep_sep = P * SEEDS * episodes / t["sw"].wall, P * SEEDS * episodes / t["sep"].wall
    ratio_sweep = t["sep"].wall / t["sw"].wall
    # same work: after the same calls from the same lanes, the sweep's agents are the runs'
    same = all(
        bool(jnp.array_equal(a[j * SEEDS : (j + 1) * SEEDS], b))
        for j, run in enumerate(separate)
        for a, b in zip(jax.tree.leaves(sweep_state.seeds.agent), jax.tree.leaves(run.seeds.agent))
    )
    out = lines + [
        f"- load average at end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}",
        f"- config: spread `paper` preset, algo pdgn: S = {c.batch_size} transitions × N = "
        f"{env.num_agents} agents ({rows} rows), epoch = {E} updates per {steps_ep}-step episode; "
        f"{rounds} interleaved rounds, medians (best in brackets); cores = CPU time / wall time",
        "",
        "### 1. Throughput (training past warm-up; compile apart)",
        "",
        "| program | time per call | cores | updates/s | env-steps/s | compile |",
        "| --- | --- | --- | --- | --- | --- |",
        f"| update ×{E}, 1 seed | {fmt_time(t['u1'])} | {t['u1'].cores:.2f} | "
        f"{E / t['u1'].wall:.2f} "
        f"| – | {upd['one'][2]:.1f} s |",
        f"| update ×{E}, {SEEDS} seeds vmapped | {fmt_time(t['u5'])} | {t['u5'].cores:.2f} | "
        f"{SEEDS * E / t['u5'].wall:.2f} | – | {upd['many'][2]:.1f} s |",
        f"| update ×{E}, {SEEDS} seeds mapped (seed_axis map) | {fmt_time(t['um'])} | "
        f"{t['um'].cores:.2f} | {SEEDS * E / t['um'].wall:.2f} | – | |",
        f"| train_chunk {episodes} ep, 1 seed | {fmt_time(t['c1'])} | {t['c1'].cores:.2f} | "
        f"{ep1 * E:.2f} | {ep1 * steps_ep:.1f} | {chunks['one'][2]:.1f} s |",
        f"| train_chunk {episodes} ep, {SEEDS} seeds, seed_axis map (default) | "
        f"{fmt_time(t['cm'])} | {t['cm'].cores:.2f} | {ep5 * E:.2f} | {ep5 * steps_ep:.1f} | "
        f"{chunks['map'][2]:.1f} s |",
        f"| train_chunk {episodes} ep, {SEEDS} seeds, seed_axis vmap | {fmt_time(t['cv'])} | "
        f"{t['cv'].cores:.2f} | {ep5v * E:.2f} | {ep5v * steps_ep:.1f} | "
        f"{chunks['vmap'][2]:.1f} s |",
        f"| train_chunk {episodes} ep, 1 seed × {SEEDS} in sequence | {fmt_time(t['seq'])} | "
        f"{t['seq'].cores:.2f} | {epseq * E:.2f} | {epseq * steps_ep:.1f} | (same as 1 seed) |",
        f"| train_chunk {episodes} ep, sweep: {P} points × {SEEDS} seeds in one program | "
        f"{fmt_time(t['sw'])} | {t['sw'].cores:.2f} | {ep_sw * E:.2f} | {ep_sw * steps_ep:.1f} | "
        f"{sweep_compile:.1f} s |",
        f"| train_chunk {episodes} ep, {SEEDS} seeds × {P} points in sequence | "
        f"{fmt_time(t['sep'])} | {t['sep'].cores:.2f} | {ep_sep * E:.2f} | "
        f"{ep_sep * steps_ep:.1f} | (the {SEEDS}-seed map program) |",
        "",
        "### 2. GFLOP/s of the update step against a matmul roofline",
        "",
        f"- FLOPs per update, 1 seed: XLA cost analysis {upd['flops1'] / 1e9:.2f} G, analytic "
        f"(dense matmuls + attention) {flops_an / 1e9:.2f} G "
        f"(ratio {upd['flops1'] / flops_an:.3f});"
        f" {SEEDS} seeds: {upd['flops5'] / 1e9:.2f} G ({upd['flops5'] / upd['flops1']:.2f}× one)",
        f"- roofline: {roof['big_n']}³ f32 matmul {roof['big']:.0f} GFLOP/s; the update's matmul "
        f"shapes timed alone, FLOP-weighted: {roof['mix_1']:.0f} GFLOP/s (1 seed), "
        f"{roof['mix_5']:.0f} GFLOP/s (batched over {SEEDS} seeds)",
        "",
        "| update step | GFLOP/s | of big matmul | of its shapes' mix |",
        "| --- | --- | --- | --- |",
        f"| 1 seed | {gf1:.0f} | {gf1 / roof['big']:.0%} | {gf1 / roof['mix_1']:.0%} |",
        f"| {SEEDS} seeds vmapped | {gf5:.0f} | {gf5 / roof['big']:.0%} | "
        f"{gf5 / roof['mix_5']:.0%} |",
        f"| 1 seed, jaxlib default YNNPACK fusions | "
        f"{upd['flops1'] / (t['y1'].wall / E) / 1e9:.0f} "
        f"| {upd['flops1'] / (t['y1'].wall / E) / 1e9 / roof['big']:.0%} | – |",
        f"| {SEEDS} seeds, jaxlib default YNNPACK fusions | "
        f"{upd['flops5'] / (t['y5'].wall / E) / 1e9:.0f} | "
        f"{upd['flops5'] / (t['y5'].wall / E) / 1e9 / roof['big']:.0%} | – |",
        "",
        "<details><summary>matmul shapes of one update (M = rows)</summary>",
        "",
        f"| form | in → out | uses | GFLOP/s 1 seed | GFLOP/s {SEEDS} seeds batched |",
        "| --- | --- | --- | --- | --- |",
    ]
    for form, a, b, n, r1, r5 in roof["shapes"]:
        out.append(f"| {form} | {a} → {b} | {n} | {r1:.0f} | {r5:.0f} |")
    out += ["", "</details>", "", "### 3. Against PyTorch (same update, CPU, eager)", ""]
    ratio_torch = None
    if check:
        out.append(
            "- same step? one deterministic update (policy mean) from the same parameters and "
            f"batch: losses agree to {check['losses']:.1e}, updated kernels to "
            f"{check['kernels']:.1e} (max relative difference)"
        )
    if torch_runs:
        tw = float(np.median([r["wall_median_s"] for r in torch_runs]))
        tc = float(np.median([r["cpu_median_s"] for r in torch_runs]))
        ratio_torch = tw / per_up1
        out += [
            f"- torch {torch_runs[0]['torch']}, {torch_runs[0]['threads']} threads: "
            f"{1e3 * tw:.0f} ms per update (cores {tc / tw:.2f}), FlopCounter "
            f"{torch_runs[0]['flops'] / 1e9:.2f} GFLOP → {torch_runs[0]['flops'] / tw / 1e9:.0f} "
            f"GFLOP/s",
            f"- JAX 1 seed: {1e3 * per_up1:.0f} ms per update → JAX is {ratio_torch:.2f}× "
            f"PyTorch's speed ({1e3 * t['y1'].wall / E:.0f} ms with the default YNNPACK fusions: "
            f"{tw / (t['y1'].wall / E):.2f}×)",
        ]
    else:
        out.append(
            "- skipped: torch is not installed (`make install-torch`)"
            if not args.no_torch
            else "- skipped (--no-torch)"
        )
    ratio_seeds = t["seq"].wall / t["cm"].wall
    ratio_vmap = t["seq"].wall / t["cv"].wall
    out += [
        "",
        f"### 4. {SEEDS} vmapped seeds against {SEEDS} sequential runs (same work)",
        "",
        f"- train_chunk: {SEEDS} sequential 1-seed calls {fmt_time(t['seq'])}; one {SEEDS}-seed "
        f"call (seeds vmapped; their updates mapped, the default) {fmt_time(t['cm'])}: "
        f"{ratio_seeds:.2f}× the throughput of sequential; all vmapped (seed_axis vmap) "
        f"{fmt_time(t['cv'])}: {ratio_vmap:.2f}×",
        f"- update step alone: {SEEDS} × 1 seed {1e3 * SEEDS * t['u1'].wall:,.0f} ms; "
        f"vmapped {1e3 * t['u5'].wall:,.0f} ms ({SEEDS * t['u1'].wall / t['u5'].wall:.2f}×); "
        f"mapped {1e3 * t['um'].wall:,.0f} ms ({SEEDS * t['u1'].wall / t['um'].wall:.2f}×)",
        "",
        "### 5. A sweep in one program against its points' runs (same work)",
        "",
        f"- {P} points ({SWEEP[0]} ∈ {{{', '.join(f'{v:g}' for v in SWEEP[1])}}}, a traced "
        f"setting) × {SEEDS} seeds: one {P * SEEDS}-lane train_chunk call {fmt_time(t['sw'])}; "
        f"the {P} points' {SEEDS}-seed calls one after the other {fmt_time(t['sep'])}, summed: "
        f"the sweep has {ratio_sweep:.2f}× their throughput. The {P} separate runs call the "
        f"one compiled {SEEDS}-seed program of the seed_axis map row (equal shapes; each "
        f"point's lane values are its arguments), so neither side pays a compile per point; "
        f"both start from the same filled lanes, and after the rounds the sweep's agents are "
        f"{'bitwise' if same else 'NOT'} the separate runs'",
        "",
        "### Targets",
        "",
        "| target | reached | |",
        "| --- | --- | --- |",
        f"| update ≥ {TARGETS['roofline']:.0%} of the roofline | {gf1 / roof['big']:.0%} of the "
        f"big matmul, {gf1 / roof['mix_1']:.0%} of its shapes' mix | "
        f"{'met' if gf1 / roof['mix_1'] >= TARGETS['roofline'] else 'not met'} |",
        f"| ≥ {TARGETS['torch']:.0f}× the PyTorch loop | "
        + (
            f"{ratio_torch:.2f}× | {'met' if ratio_torch >= TARGETS['torch'] else 'not met'} |"
            if ratio_torch
            else "– | skipped |"
        ),
        f"| {SEEDS} seeds in one program ≥ {TARGETS['seeds']:.1f}× {SEEDS} sequential | "
        f"{ratio_seeds:.2f}× (seed_axis map), {ratio_vmap:.2f}× (vmap) | "
        f"{'met' if max(ratio_seeds, ratio_vmap) >= TARGETS['seeds'] else 'not met'} |",
        f"| a sweep of {P} points in one program ≥ {TARGETS['sweep']:.1f}× their summed "
        f"throughput | {ratio_sweep:.2f}× | "
        f"{'met' if ratio_sweep >= TARGETS['sweep'] else 'not met'} |",
    ]
    out += bench_scaling.section(args.quick)
    text = "\n".join(out)
    print("\n" + text)
    if args.out:
        write_doc(args.out, text)


def write_doc(path: Path, text: str) -> None:
    cmd = "make bench-train  # .venv/bin/python benchmarks/bench_train.py --out " + str(path)
    write_generated(path, "bench_train", text, cmd, "Trainer benchmark (`make bench-train`)")


if __name__ == "__main__":
    main()
