"""Engagement env throughput: stepping inside `lax.scan` under `vmap` (SPEC §5.2).

    .venv/bin/python benchmarks/bench_engagement.py [--quick] \
        [--out docs/benchmarks/bench_engagement.md]

Measures, with the timing rules of bench_env.py (best of several calls of a compiled program,
compile time reported separately, random in-range actions drawn inside the scan; the reset is
not part of the timed program):
1. env-steps/s of the paper config (N = 60, M = 3, 4 obstacles) for B ∈ {1, 64, 256};
2. the cost per env-step for N ∈ {60, 250, 1000} at fixed B, and what part of it is CPPC-GS
   (under vmap the reallocation `lax.cond` has a batched predicate, so it becomes a select and
   CPPC-GS runs every step in every env; at B = 1 it is a real branch and runs only on a kill).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from gendoc import command_line, write_generated

BATCHES = (1, 64, 256)
SCALING_N = (60, 250, 1000)
SCALING_BATCH = 8


@dataclasses.dataclass(frozen=True)
class Timing:
    compile_s: float  # lowering + XLA compilation of the whole scanned program
    seconds: float  # best wall time of one call of the compiled program
    env_steps: int  # batch × scan length

    @property
    def steps_per_s(self) -> float:
        return self.env_steps / self.seconds


def time_compiled(fn: Callable, arg, min_seconds: float = 1.0, min_calls: int = 3):
    """(compile seconds, best wall seconds per call) of jit(fn)(arg); the best of several calls
    is the least noisy estimate on a shared machine."""
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(arg).compile()
    compile_s = time.perf_counter() - start
    jax.block_until_ready(compiled(arg))  # warm-up: first-call allocations
    times: list[float] = []
    while len(times) < min_calls or sum(times) < min_seconds:
        start = time.perf_counter()
        jax.block_until_ready(compiled(arg))
        times.append(time.perf_counter() - start)
    return compile_s, min(times)


def sampler(env) -> Callable:
    """key -> a random HybridAction from one uniform draw f32[N, 1 + K]: kinds uniform, params
    uniform in range (one threefry call per env-step, as in bench_env.py)."""
    from envs_jax import HybridAction

    n, k = env.num_agents, env.num_kinds
    low, high = jnp.asarray(env.param_low), jnp.asarray(env.param_high)

    def sample(key):
        u = jax.random.uniform(key, (n, 1 + k))
        kind = jnp.minimum((u[:, 0] * k).astype(jnp.int32), k - 1)
        return HybridAction(kind=kind, param=low + (high - low) * u[:, 1:])

    return sample


def measure_scan(env, batch: int, steps: int, min_seconds: float) -> Timing:
    """`steps` steps of `batch` vmapped envs inside one lax.scan; the reset is outside the timed
    program (its states are the argument), so short scans are not dominated by it."""
    sample = sampler(env)
    _, states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))

    def run(state):
        def body(carry, key):
            state, total = carry
            k_act, k_step = jax.random.split(key)
            action = jax.vmap(sample)(jax.random.split(k_act, batch))
            keys = jax.random.split(k_step, batch)
            _, state, reward, _, _ = jax.vmap(env.step)(keys, state, action)
            return (state, total + jnp.sum(reward)), None

        keys = jax.random.split(jax.random.PRNGKey(1), steps)
        return jax.lax.scan(body, (state, jnp.zeros(())), keys)[0]

    compile_s, seconds = time_compiled(run, states, min_seconds)
    return Timing(compile_s, seconds, batch * steps)


def header(load: str) -> str:
    cpu = platform.processor() or "?"
    if Path("/proc/cpuinfo").exists():
        names = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if "model name" in ln]
        cpu = names[0] if names else cpu
    lines = {
        "machine": f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}",
        "python / jax": f"{platform.python_version()} / {jax.__version__} on "
        f"{jax.devices()[0].platform}",
        "x64": str(jax.config.jax_enable_x64),
        "load average at start (1, 5, 15 min)": load,
    }
    return "\n".join(f"- {k}: {v}" for k, v in lines.items())


def markdown_table(columns: list[str], rows: list[list]) -> str:
    def fmt(x):
        if isinstance(x, float):
            return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"
        return str(x)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def make_env(num_agents: int = 60):
    import envs_jax

    return envs_jax.make("engagement", num_agents=num_agents)


def scan_length(batch: int, num_agents: int, work: float = 1e8) -> int:
    """Steps per call: about `work` agent-pair interactions per call (the step is O(N²))."""
    return int(np.clip(round(work / (batch * num_agents**2)), 32, 400))


def measure_env(num_agents: int, batch: int, min_seconds: float):
    return measure_scan(make_env(num_agents), batch, scan_length(batch, num_agents), min_seconds)


def measure_allocation(num_agents: int, batch: int, min_seconds: float) -> float:
    """Seconds per vmapped CPPC-GS call on `batch` reset states (what a select pays per step)."""
    env = make_env(num_agents)
    _, states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), batch))
    _, seconds = time_compiled(jax.vmap(lambda s: env._allocate(s)[0]), states, min_seconds)
    return seconds


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, a smoke run")
    parser.add_argument("--out", type=Path, help="also write the report (markdown) here")
    args = parser.parse_args(argv)
    batches = (1, 8) if args.quick else BATCHES
    scaling_n = (60, 120) if args.quick else SCALING_N
    min_seconds = 0.2 if args.quick else 1.0
    out: list[str] = []

    def emit(text=""):
        print(text, flush=True)
        out.append(text)

    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    emit("## Machine\n")
    emit(header(" ".join(load) or "?"))

    # 1. BATCH SIZES
    emit("\n## Engagement (N = 60, M = 3, paper config): env-steps/s under lax.scan + vmap\n")
    rows = []
    for b in batches:
        t = measure_env(60, b, min_seconds)
        ms = 1e3 * t.seconds / (t.env_steps / b)  # wall ms per (batched) scan step
        rows.append([b, t.env_steps // b, t.steps_per_s, t.steps_per_s * 60, ms, t.compile_s])
    emit(
        markdown_table(
            ["B", "scan steps", "env-steps/s", "agent-steps/s", "ms / scan step", "compile s"],
            rows,
        )
    )

    # 2. NUMBER OF AGENTS
    emit(f"\n## Scaling in N (B = {SCALING_BATCH}, M = 3, random actions)\n")
    rows, base = [], None
    for n in scaling_n:
        t = measure_env(n, SCALING_BATCH, min_seconds)
        per_env_step = t.seconds / t.env_steps
        alloc = measure_allocation(n, SCALING_BATCH, min_seconds) / SCALING_BATCH
        base = base or (n, per_env_step)
        rows.append(
            [
                n,
                t.steps_per_s,
                1e6 * per_env_step,
                f"{per_env_step / base[1]:.1f}×",
                f"{n / base[0]:.1f}× / {(n / base[0]) ** 2:.0f}×",
                1e6 * alloc,
                f"{100 * alloc / per_env_step:.0f}%",
                t.compile_s,
            ]
        )
    emit(
        markdown_table(
            [
                "N",
                "env-steps/s",
                "µs / env-step",
                "cost growth",
                "N / N² growth",
                "CPPC-GS µs",
                "CPPC-GS share",
                "compile s",
            ],
            rows,
        )
    )
    emit(
        "\nWhat a step costs: one N×N distance matrix with a top-7 per row (the graph C of the "
        "post-step state; the pre-step graph for the coordinated-hit reward is kept in the state), "
        "the fire rays against every other UAV (N×N, computed for every agent because shapes are "
        "fixed), and O(N·M) or O(N·K) for the rest (targets, obstacles, observation rows, rewards, "
        "the CPPC-GS sweeps). So the cost per env-step grows like N² once N is large (O(N) per "
        "agent-step); at small N the N-linear parts and CPPC-GS dominate, so the measured growth "
        "lies between N and N². CPPC-GS runs every step under vmap (the reallocation cond has a "
        "batched predicate and becomes a select); at B = 1 it is a real branch and runs only "
        "when a target dies. Batching amortises the per-step overheads of the small N = 60 "
        "arrays but saturates by B = 64 on 2 cores. The wall times are the best of several "
        "calls on a shared machine: under the load average above, repeated runs differ by up "
        "to 2×."
    )
    report = "\n".join(out)
    if args.out:
        command = command_line(__file__, argv)
        write_generated(args.out, "bench_engagement", report, command, "Engagement env throughput")
    return report


if __name__ == "__main__":
    main()
