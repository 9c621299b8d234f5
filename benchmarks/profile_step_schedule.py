"""Where one env step of the "step" schedule spends its time
(docs/benchmarks/step_schedule_profile.md).

    .venv/bin/python benchmarks/profile_step_schedule.py update [--env platform]
        one gradient step alone (scan of 100 on a filled replay): 1 seed, 10 seeds vmapped and
        mapped, XLA's Eigen dots (the project's setting) and YNNPACK's; wall and CPU time
    XLA_FLAGS=--xla_cpu_enable_xprof_traceme=true .venv/bin/python \\
        benchmarks/profile_step_schedule.py ops [--env platform] [--seeds 10] [--chunk]
        the thunks that cost most (XLA's profiler): of the update alone, or (--chunk) of a
        50-episode training chunk past the replay threshold; the HLO goes to /tmp

Bester's MP-DQN, `quick` preset. Measured on a shared machine: read ratios within one run.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import tempfile
import time

import jax
import numpy as np

from pdgn_jax.config import resolve
from pdgn_jax.learner.replay import sample
from pdgn_jax.learner.trainer import Trainer

YNN = {
    "xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_INDIVIDUAL_DOT,"
    "LIBRARY_FUSION_TYPE_REDUCE"
}
STEPS = 100


def filled(env: str, seeds: int, episodes: int, axis: str = "map"):
    config = resolve(env, "bester-mpdqn", "quick", {"seed_axis": axis})
    trainer = Trainer(config)
    state, _ = trainer.train_chunk(trainer.init(list(range(seeds))), episodes)
    return trainer, jax.block_until_ready(state)


def updates_program(trainer):
    """STEPS gradient steps of one seed on batches from its replay, scanned."""
    agent, batch_size = trainer.agent, trainer.config.batch_size

    def run(agent_state, buffer, key):
        def one(a, k):
            k_sample, k_update = jax.random.split(k)
            return agent.update(a, sample(buffer, k_sample, batch_size), k_update)

        return jax.lax.scan(one, agent_state, jax.random.split(key, STEPS))

    return run


def update(args):
    trainer, state = filled(args.env, 10, 400)
    run = updates_program(trainer)
    one = jax.tree.map(lambda x: x[0], (state.seeds.agent, state.seeds.buffer))
    key = jax.random.PRNGKey(1)
    many = (state.seeds.agent, state.seeds.buffer, jax.random.split(key, 10))
    forms = {
        "1 seed": (run, (*one, key)),
        "10 seeds vmapped": (jax.vmap(run), many),
        "10 seeds mapped": (jax.vmap(jax.custom_batching.sequential_vmap(run)), many),
    }
    programs = {}
    for dots, options in (("Eigen", None), ("YNNPACK", YNN)):
        for name, (fn, fargs) in forms.items():
            compiled = jax.jit(fn).lower(*fargs).compile(compiler_options=options)
            programs[(name, dots)] = (compiled, fargs)
    times = collections.defaultdict(list)
    for _ in range(5):  # interleaved rounds
        for k, (compiled, fargs) in programs.items():
            jax.block_until_ready(compiled(*fargs))
            t, c = time.perf_counter(), time.process_time()
            jax.block_until_ready(compiled(*fargs))
            times[k].append((time.perf_counter() - t, time.process_time() - c))
    print("| program | dots | wall ms per step | CPU ms per step | CPU ms per seed-step |")
    print("| --- | --- | --- | --- | --- |")
    for (name, dots), v in times.items():
        wall, cpu = (np.median([x[i] for x in v]) / STEPS * 1e3 for i in (0, 1))
        seeds = 1 if name == "1 seed" else 10
        print(f"| {name} | {dots} | {wall:.3f} | {cpu:.3f} | {cpu / seeds:.3f} |")


def ops(args):
    if args.chunk:
        trainer, state = filled(args.env, args.seeds, 400, args.seed_axis)
        jax.block_until_ready(trainer.train_chunk(state, 50))
        trainer, state = filled(args.env, args.seeds, 400, args.seed_axis)

        def call():
            return trainer.train_chunk(state, 50)

        def count(out):
            return float(np.asarray(out[1]["gradient_steps"]).sum())

        hlo = Trainer.train_chunk.lower(trainer, state, 50).compile().as_text()
    else:
        trainer, state = filled(args.env, 10, 400)
        run = updates_program(trainer)
        fargs = (state.seeds.agent, state.seeds.buffer, jax.random.split(jax.random.PRNGKey(1), 10))
        run = jax.vmap(run)  # one seed too (a vmap of 1), as § 2 of the write-up measured it
        fargs = jax.tree.map(lambda x: x[: args.seeds], fargs)
        compiled = jax.jit(run).lower(*fargs).compile()
        jax.block_until_ready(compiled(*fargs))
        hlo = compiled.as_text()

        def call():
            return compiled(*fargs)

        def count(out):
            return STEPS * args.seeds

    out_dir = tempfile.mkdtemp(prefix="step_profile_")
    with jax.profiler.trace(out_dir, create_perfetto_trace=True):
        t, c = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(call())
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    steps = count(out)
    trace = glob.glob(f"{out_dir}/**/*.trace.json.gz", recursive=True)[0]
    spans, calls = collections.Counter(), collections.Counter()
    for e in json.load(gzip.open(trace))["traceEvents"]:
        if e.get("ph") == "X" and not e["name"].startswith(("$", "ThunkExecutor", "Pjit")):
            spans[e["name"]] += e["dur"]
            calls[e["name"]] += 1
    with open(f"{out_dir}/hlo.txt", "w") as f:
        f.write(hlo)
    print(f"wall {wall:.3f} s, CPU {cpu:.3f} s, {steps:.0f} seed gradient steps")
    print(f"HLO: {out_dir}/hlo.txt")
    print("| thunk | calls | µs per seed gradient step |")
    print("| --- | --- | --- |")
    for name, us in spans.most_common(args.top):
        print(f"| {name} | {calls[name]} | {us / steps:.1f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("update", "ops"))
    parser.add_argument("--env", default="platform")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seed-axis", default="map")
    parser.add_argument("--chunk", action="store_true")
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()
    {"update": update, "ops": ops}[args.what](args)


if __name__ == "__main__":
    main()
