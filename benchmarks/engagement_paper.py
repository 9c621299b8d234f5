"""Paper-scale engagement (Table 2 → Table 3), timed: what 5 runs × 18 000 episodes of P-DGN cost.

    make bench-engagement-paper    # writes docs/benchmarks/engagement_paper.md (10-20 min)
    .venv/bin/python benchmarks/engagement_paper.py [--episodes E] [--out PATH]

The engagement `paper` preset (60 UAVs, S = 512 transitions, the §4.1.3 networks) has never been
trained here; this measures its pieces on this machine's CPU and projects the run from them:
1. one seed of algo pdgn, the paper config unchanged: compile time of `Trainer.train_chunk`, the
   seconds of a warm-up (collect-only) episode and of a learning episode (collection, replay add,
   `epoch` updates), each from chunks of E episodes after the compile, and of one evaluation
   (`eval_episodes` greedy episodes); peak RSS, and the replay bytes per seed as the trainer
   reports them;
2. the same for 5 seeds in one program (seed_axis map, as `pdgn train --seeds 5`), with the
   replay cut to FIVE_SEED_BUFFER transitions per seed (5 paper buffers would not fit beside the
   rest; the cost of add and sample does not depend on the capacity);
3. FLOPs from XLA's cost analysis of one `agent.update` on S transitions and of one collection
   episode (reset, then max_steps × (act + env.step): XLA counts a loop body once, so the
   rollout's scan is counted step by step), and the whole run's FLOPs;
4. Table 3's wall time: 1 run, 5 runs one after another, 5 seeds in one program on these cores,
   and a GPU bound: the run's FLOPs at an assumed sustained rate (not a measurement).

The learning episodes are timed by setting the shared episode counter past the warm-up (the
compiled program is the paper's; a learning episode costs the same whatever the warm-up length):
the replay then holds the warm-up episodes timed before it (2 chunks), more than S transitions.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import resource
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from bench_flops import analytic_flops, cost_flops
from bench_timing import compile_timed, header, run_once
from gendoc import command_line, write_generated

from pdgn_jax.config import TrainConfig, resolve
from pdgn_jax.learner.trainer import RunnerState, Trainer

SEEDS = 5  # Table 3: 5 runs
FIVE_SEED_BUFFER = 2_000  # transitions per seed in the 5-seed timing (paper: 100 000)
PEAK_FLOPS = 50e12  # H100, f32 without tensor cores (~51 TFLOP/s PCIe, ~67 SXM): an assumption
SUSTAINED = (0.10, 0.30)  # assumed fractions of that peak sustained by the whole run
GIB = 2**30


# SCHEDULE ARITHMETIC
@dataclasses.dataclass(frozen=True)
class Timings:
    """Wall seconds of one program (all its seeds together)."""

    compile_s: float  # lowering + compiling train_chunk
    warmup_s: float  # one warm-up episode (collect, add)
    learn_s: float  # one learning episode (collect, add, `epoch` updates)
    eval_s: float  # one evaluation (`eval_episodes` greedy episodes)


def evaluations(config: TrainConfig) -> int:
    """Evaluations in a run: after every eval_every-th episode and after the last one
    (Trainer.episode's is_eval)."""
    return config.episodes // config.eval_every + (config.episodes % config.eval_every != 0)


def eval_episodes(config: TrainConfig) -> int:
    """Greedy episodes in a run: the last evaluation runs `final_evaluations` of them."""
    return (evaluations(config) - 1) * config.eval_episodes + config.final_evaluations


def learning_episodes(config: TrainConfig) -> int:
    return max(config.episodes - config.warmup_episodes, 0)


def run_seconds(config: TrainConfig, t: Timings) -> float:
    """Wall seconds of one program running the whole schedule: one compile, the warm-up and
    learning episodes, the evaluations (scaled per greedy episode for a longer final one)."""
    warmup = config.episodes - learning_episodes(config)
    return (
        t.compile_s
        + warmup * t.warmup_s
        + learning_episodes(config) * t.learn_s
        + eval_episodes(config) / config.eval_episodes * t.eval_s
    )


def projections(config: TrainConfig, one: Timings, many: Timings, seeds: int = SEEDS) -> dict:
    """Seconds of Table 3's runs: 1 run, `seeds` separate runs one after another (each its own
    program, compile included), `seeds` seeds in one program (`many`'s timings are per episode
    of all seeds)."""
    single = run_seconds(config, one)
    return {"one run": single, "separate": seeds * single, "one program": run_seconds(config, many)}


def run_flops(config: TrainConfig, update: float, collect: float, greedy: float) -> float:
    """FLOPs of one seed's run: `epoch` updates per learning episode, one collection episode
    per episode, the evaluations' greedy episodes."""
    return (
        learning_episodes(config) * config.epoch * update
        + config.episodes * collect
        + eval_episodes(config) * greedy
    )


def gpu_seconds(flops: float, fraction: float, peak: float = PEAK_FLOPS) -> float:
    return flops / (fraction * peak)


# FLOPS (XLA's count; shapes only, nothing runs)
def update_flops(trainer: Trainer, options: dict | None = None) -> float:
    """One `agent.update` on a batch of batch_size transitions; `options` are XLA compiler
    options (a lower backend optimisation level compiles faster and counts the same)."""
    key = jax.random.PRNGKey(0)
    agent_state = jax.eval_shape(trainer.agent.init, key)
    b = trainer.config.batch_size
    batch = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct((b, *x.shape), x.dtype), trainer.example_transition()
    )
    lowered = jax.jit(trainer.agent.update).lower(agent_state, batch, key)
    return cost_flops(lowered.compile(options))


def collection_flops(trainer: Trainer, greedy: bool, options: dict | None = None) -> dict:
    """One episode as the rollout runs it: reset and graph once, then max_steps × (act, step).
    Each part is its own program (XLA counts a scan's body once, so the rollout's scan would
    count one step). The env's CPPC-GS loops sit inside its step: they too count once a step."""
    env, agent = trainer.env, trainer.agent
    key = jax.random.PRNGKey(0)
    agent_state = jax.eval_shape(agent.init, key)
    epsilon = jax.ShapeDtypeStruct((), jnp.float32)

    def start(key):
        obs, state = env.reset(key)
        return obs, state, env.graph(state)

    def act(agent_state, obs, state, graph, key, epsilon):
        return agent.act(agent_state, obs, *graph, state, key, epsilon, greedy)[0]

    obs, state, graph = jax.eval_shape(start, key)
    action = jax.eval_shape(act, agent_state, obs, state, graph, key, epsilon)
    out = {
        "reset": cost_flops(jax.jit(start).lower(key).compile(options)),
        "act": cost_flops(
            jax.jit(act).lower(agent_state, obs, state, graph, key, epsilon).compile(options)
        ),
        "env": cost_flops(jax.jit(env.step).lower(key, state, action).compile(options)),
    }
    out["episode"] = out["reset"] + env.max_steps * (out["act"] + out["env"])
    return out


# TIMING
def max_rss() -> int:
    """Peak resident memory of this process so far, bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def timed_chunk(compiled, state: RunnerState, episode: int, updates: int):
    """One call of a compiled chunk from `episode` -> (state, wall s, cpu s); refuses a chunk
    that is not what it is timed as (`updates` per episode, no evaluation inside)."""
    state = state.replace(episode=jnp.asarray(episode, jnp.int32))
    wall, cpu, (state, metrics) = run_once(compiled, state)
    steps = np.asarray(metrics["gradient_steps"])
    if np.any(steps != updates):
        raise SystemExit(f"engagement_paper: episodes {episode}+ ran {steps.ravel()} updates")
    if not np.all(np.isnan(np.asarray(metrics["test_reward"]))):
        raise SystemExit(f"engagement_paper: an evaluation fell inside episodes {episode}+")
    return state, wall, cpu


def time_program(trainer: Trainer, seeds: int, episodes: int, warm: int, learn: int) -> dict:
    """Compile `train_chunk` for `seeds` seeds and `episodes` episodes; time `warm` warm-up
    chunks from episode 0 (they fill the replay), then `learn` learning chunks from
    warmup_episodes, and one evaluation of every seed (vmapped, as inside the chunk; best of
    3 calls)."""
    c = trainer.config
    state = jax.block_until_ready(trainer.init(list(range(seeds))))
    rss_init = max_rss()
    compiled, compile_s = compile_timed(Trainer.train_chunk, trainer, state, episodes)
    walls, cpus = {"warm": [], "learn": []}, {"warm": 0.0, "learn": 0.0}
    for part, start, updates, calls in (
        ("warm", 0, 0, warm),
        ("learn", c.warmup_episodes, c.epoch, learn),
    ):
        for i in range(calls):
            state, wall, cpu = timed_chunk(compiled, state, start + i * episodes, updates)
            walls[part].append(wall / episodes)
            cpus[part] += cpu / episodes
    evaluate = jax.jit(jax.vmap(lambda a, k: trainer.evaluate(a, k)))
    keys = jax.random.split(jax.random.PRNGKey(1), seeds)
    compiled_eval, eval_compile_s = compile_timed(evaluate, state.seeds.agent, keys)
    evals = [run_once(compiled_eval, state.seeds.agent, keys)[0] for _ in range(3)]
    filled = int(np.asarray(state.seeds.buffer.size).min())
    return {
        "timings": Timings(
            compile_s, float(np.median(walls["warm"])), float(np.median(walls["learn"])), min(evals)
        ),
        **walls,
        "cores": {part: cpus[part] / sum(walls[part]) for part in walls},
        "eval_compile_s": eval_compile_s,
        "rss_init": rss_init,
        "rss": max_rss(),
        "filled": filled,
        "buffer_size": c.buffer_size,
    }


# REPORT
def days(seconds: float) -> str:
    return f"{seconds / 86400:,.1f} d" if seconds >= 86400 else f"{seconds / 3600:,.1f} h"


def listed(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def program_rows(m: dict, episodes: int, per: str) -> list[str]:
    t = m["timings"]
    return [
        "| part | wall s | from |",
        "| --- | --- | --- |",
        f"| compile train_chunk | {t.compile_s:.1f} | lower + compile, {episodes}-episode chunks |",
        f"| warm-up episode (collect, add) | {t.warmup_s:.2f} | median of chunks: "
        f"{listed(m['warm'])} s {per}; {m['cores']['warm']:.2f} cores |",
        f"| learning episode (collect, add, updates) | {t.learn_s:.2f} | median of chunks: "
        f"{listed(m['learn'])} s {per}; {m['cores']['learn']:.2f} cores |",
        f"| one evaluation | {t.eval_s:.2f} | best of 3 calls (compile {m['eval_compile_s']:.1f} "
        "s apart) |",
    ]


def report(
    machine: list[str],
    config: TrainConfig,
    trainer: Trainer,
    one: dict,
    many: dict,
    flops: dict,
    e: int,
    rss: int,
) -> str:
    env, c = trainer.env, config
    n_eval, updates = evaluations(c), learning_episodes(c) * c.epoch
    per_update = (one["timings"].learn_s - one["timings"].warmup_s) / c.epoch
    total = run_flops(c, flops["update"], flops["collect"]["episode"], flops["greedy"]["episode"])
    proj = projections(c, one["timings"], many["timings"])
    replay = trainer.buffer_bytes_per_seed()
    ratio = many["timings"].learn_s / (SEEDS * one["timings"].learn_s)
    lo, hi = SUSTAINED
    gpu = {
        k: (gpu_seconds(total * n, hi), gpu_seconds(total * n, lo))
        for k, n in (("one run", 1), ("separate", SEEDS), ("one program", SEEDS))
    }
    step = flops["collect"]["act"] + flops["collect"]["env"]
    out = machine + [
        f"- load average at end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}",
        f"- config: engagement `paper` preset (Table 2), algo pdgn: N = {env.num_agents} UAVs, "
        f"obs {env.obs_dim}, {env.max_steps} steps per episode, S = {c.batch_size} transitions "
        f"({c.batch_size * env.num_agents:,} agent rows per update), epoch = {c.epoch}, "
        f"{c.episodes:,} episodes of which {c.warmup_episodes} warm-up, an evaluation of "
        f"{c.eval_episodes} greedy episodes every {c.eval_every} ({n_eval} in a run), replay "
        f"{c.buffer_size:,} transitions per seed",
        "",
        "Wall times are this machine's under the load shown; cores = CPU time / wall time of "
        "this process. Other processes' load lowers it (alone, one seed's update keeps ~1.9 of "
        "the 2 cores busy: docs/benchmarks/bench_train.md, on spread) and lengthens the wall "
        "times, and the CPU projection with them, by as much.",
        "",
        "### 1. One seed, the paper config unchanged",
        "",
        *program_rows(one, e, "per episode"),
        "",
        f"- learning episodes timed from episode {c.warmup_episodes} (the shared counter set past "
        f"the warm-up; the replay held {one['filled']:,} transitions, S = {c.batch_size}); one "
        f"update ≈ (learning − warm-up episode) / epoch = {per_update:.2f} s, "
        f"{flops['update'] / per_update / 1e9:.0f} GFLOP/s",
        f"- replay per seed (`Trainer.buffer_bytes_per_seed()`): {replay / GIB:.2f} GiB; peak "
        f"RSS (ru_maxrss) after `init`: {one['rss_init'] / GIB:.2f} GiB, after the timed "
        f"chunks: {one['rss'] / GIB:.2f} GiB ({one['rss'] / replay:.2f}× the replay)",
        "",
        f"### 2. {SEEDS} seeds in one program (seed_axis {c.seed_axis}, replay cut to "
        f"{many['buffer_size']:,} transitions per seed)",
        "",
        *program_rows(many, 1, f"for all {SEEDS} seeds"),
        "",
        f"- a learning episode of {SEEDS} seeds costs {ratio:.2f}× {SEEDS} one-seed episodes; "
        f"{SEEDS} paper replays would take {SEEDS * replay / GIB:.1f} GiB "
        f"(this machine: {os.sysconf('SC_PHYS_PAGES') * os.sysconf('SC_PAGE_SIZE') / GIB:.0f} "
        f"GiB); peak RSS of the whole script (at its end): {rss / GIB:.2f} GiB",
        "",
        "### 3. FLOPs (XLA cost analysis of each program)",
        "",
        "| program | GFLOP |",
        "| --- | --- |",
        f"| one update, S = {c.batch_size} | {flops['update'] / 1e9:,.1f} (analytic count of "
        f"the matmuls and attention: {flops['analytic'] / 1e9:,.1f}) |",
        f"| one collection step: act + env step | {step / 1e9:.3f} "
        f"({flops['collect']['act'] / 1e6:,.1f} M + {flops['collect']['env'] / 1e6:,.2f} M) |",
        f"| one collection episode: reset + {env.max_steps} steps | "
        f"{flops['collect']['episode'] / 1e9:,.1f} |",
        f"| one greedy (evaluation) episode | {flops['greedy']['episode'] / 1e9:,.1f} |",
        f"| one seed's run: {updates:,} updates + {c.episodes:,} collection + "
        f"{eval_episodes(c):,} greedy episodes | {total / 1e9:,.0f} = {total / 1e15:.1f} P "
        f"({learning_episodes(c) * c.epoch * flops['update'] / total:.1%} in the updates) |",
        "",
        "### 4. Table 3's wall time (5 runs × 18 000 episodes), projected",
        "",
        f"| | CPU, this machine (sections 1, 2) | GPU bound: the FLOPs at {hi:.0%} … {lo:.0%} "
        f"of {PEAK_FLOPS / 1e12:.0f} TFLOP/s |",
        "| --- | --- | --- |",
        f"| 1 run | {days(proj['one run'])} | {days(gpu['one run'][0])} – "
        f"{days(gpu['one run'][1])} |",
        f"| {SEEDS} runs one after another | {days(proj['separate'])} | "
        f"{days(gpu['separate'][0])} – {days(gpu['separate'][1])} |",
        f"| {SEEDS} seeds in one program | {days(proj['one program'])} | "
        f"{days(gpu['one program'][0])} – {days(gpu['one program'][1])} |",
        "",
        f"- CPU: compile + {c.episodes - learning_episodes(c)} × warm-up episode + "
        f"{learning_episodes(c):,} × learning episode + {n_eval} × evaluation, with the "
        f"medians above; {SEEDS} separate runs pay {SEEDS} compiles; one {SEEDS}-seed program "
        f"takes {proj['one program'] / proj['separate']:.2f}× the time of the {SEEDS} runs",
        f"- GPU: arithmetic on an assumption, not a measurement: the run's FLOPs (section 3) at "
        f"a sustained {lo:.0%}–{hi:.0%} of an H100's ~{PEAK_FLOPS / 1e12:.0f} TFLOP/s f32 peak "
        f"without tensor cores. A bound for a FLOP-bound run; this one need not be: each run "
        f"is also {c.episodes * env.max_steps:,} env steps in sequence, each a chain of small "
        f"kernels whose launch latency the FLOPs do not see (the paper's machine, an RTX 4090 "
        f"beside an i9-14900KF, §4.1.4; it gives no training time)",
    ]
    return "\n".join(out)


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2, help="episodes per timed chunk")
    parser.add_argument("--out", type=Path, help="also write the report (markdown) here")
    args = parser.parse_args(argv)
    machine = header()
    print("\n".join(machine), flush=True)
    config = resolve("engagement", "pdgn", "paper")
    trainer = Trainer(config)
    print("1 seed: compile, warm-up and learning chunks …", flush=True)
    one = time_program(trainer, 1, args.episodes, warm=2, learn=2)
    print(one["timings"], flush=True)
    gc.collect()
    print(f"{SEEDS} seeds …", flush=True)
    small = dataclasses.replace(config, buffer_size=FIVE_SEED_BUFFER)
    many = time_program(Trainer(small, trainer.env), SEEDS, 1, warm=2, learn=1)
    print(many["timings"], flush=True)
    print("FLOPs …", flush=True)
    flops = {
        "update": update_flops(trainer),
        "analytic": analytic_flops(config, trainer.env),
        "collect": collection_flops(trainer, greedy=False),
        "greedy": collection_flops(trainer, greedy=True),
    }
    text = report(machine, config, trainer, one, many, flops, args.episodes, max_rss())
    print("\n" + text)
    if args.out:
        title = "Paper-scale engagement: time, FLOPs, memory (`make bench-engagement-paper`)"
        write_generated(args.out, "engagement_paper", text, command_line(__file__, argv), title)
    return text


if __name__ == "__main__":
    main()
