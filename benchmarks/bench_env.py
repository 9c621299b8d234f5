"""Environment throughput: spread stepping inside `lax.scan` under `vmap`, against its peers.

    make bench-env                       # runs this script (and bench_engagement.py if present)
    .venv/bin/python benchmarks/bench_env.py [--quick] [--out docs/benchmarks/bench_env.md]

Measures, in one run so that the ratios share the (noisy, shared) machine's state:
1. env-steps/s of spread (N = 5, paper config) for B ∈ {1, 64, 1024, 4096} parallel envs, with the
   compile time reported separately; random actions are drawn inside the scan;
2. agent-steps/s for N ∈ {5, 60, 250, 1000} at fixed B, and how the cost per agent-step grows;
3. the peers, when installed: JaxMARL's `MPE_simple_spread_v3` (in its own venv, `make
   install-peers`; run as a subprocess that prints JSON) and mpe2's Python loop.
Every timing is the best of several calls of an already compiled program (the minimum is the
least noisy estimate on a shared machine), and the peers and ours are measured in alternating
rounds. Besides wall-clock rates it reports the ratio of CPU time (all threads of the process),
which other processes' load barely moves.

Hook for other envs: `bench_engagement.py` can `from bench_env import header, measure_scan,
markdown_table` and reuse the same timing rules; this module imports envs_jax only inside
functions, so the peers' venv (which lacks it) can import it too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from gendoc import write_generated

ROOT = Path(__file__).resolve().parent.parent
PEER_SCRIPT = ROOT / "benchmarks" / "peers" / "jaxmarl_spread.py"
DEFAULT_PEERS_PYTHON = ROOT / ".venv-peers" / "bin" / "python"
BATCHES = (1, 64, 1024, 4096)
SCALING_N = (5, 60, 250, 1000)
SCALING_BATCH = 32


@dataclasses.dataclass(frozen=True)
class Timing:
    compile_s: float  # lowering + XLA compilation of the whole scanned program
    seconds: float  # best wall time of one call of the compiled program
    cpu_seconds: float  # best CPU time (all threads) of one call
    env_steps: int  # batch × scan length: env-steps done by one call

    @property
    def steps_per_s(self) -> float:
        return self.env_steps / self.seconds

    @property
    def steps_per_cpu_s(self) -> float:
        return self.env_steps / self.cpu_seconds

    def best(self, other: Timing | None) -> Timing:
        """Combine two rounds of the same measurement: the best of each."""
        if other is None:
            return self
        return Timing(
            min(self.compile_s, other.compile_s),
            min(self.seconds, other.seconds),
            min(self.cpu_seconds, other.cpu_seconds),
            self.env_steps,
        )

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def scan_length(batch: int, num_agents: int = 5, work: float = 2e5) -> int:
    """Scan steps per call: batch · steps · N² ≈ 25·work (`work` env-steps per call at N = 5),
    so that a call of any size takes long enough to time (tens of ms) without taking minutes."""
    return int(np.clip(round(work * 25 / (batch * num_agents**2)), 4, 2000))


def scan_rollout(reset: Callable, step: Callable, sample_action: Callable, batch: int, steps: int):
    """key -> (obs, state, reward sum): `steps` steps of `batch` vmapped envs, actions drawn
    inside the scan. obs, state and the reward sum are carried so nothing is dead code."""

    def run(key):
        k_reset, k_run = jax.random.split(key)
        obs, state = jax.vmap(reset)(jax.random.split(k_reset, batch))

        def body(carry, key):
            obs, state, total = carry
            k_act, k_step = jax.random.split(key)
            action = jax.vmap(sample_action)(jax.random.split(k_act, batch))
            obs, state, reward, _, _ = jax.vmap(step)(
                jax.random.split(k_step, batch), state, action
            )
            total = total + sum(jnp.sum(r) for r in jax.tree.leaves(reward))
            return (obs, state, total), None

        carry = (obs, state, jnp.zeros((), jnp.float32))
        return jax.lax.scan(body, carry, jax.random.split(k_run, steps))[0]

    return run


def time_compiled(fn: Callable, arg, min_seconds: float = 1.0, min_calls: int = 3):
    """(compile s, best wall s per call, best CPU s per call) of jit(fn)(arg)."""
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(arg).compile()
    compile_s = time.perf_counter() - start
    jax.block_until_ready(compiled(arg))  # warm-up: first-call allocations
    walls: list[float] = []
    cpus: list[float] = []
    while len(walls) < min_calls or sum(walls) < min_seconds:
        cpu, wall = time.process_time(), time.perf_counter()
        jax.block_until_ready(compiled(arg))
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return compile_s, min(walls), min(cpus)


def measure_scan(reset, step, sample_action, batch: int, steps: int, min_seconds=1.0) -> Timing:
    run = scan_rollout(reset, step, sample_action, batch, steps)
    compile_s, wall, cpu = time_compiled(run, jax.random.PRNGKey(0), min_seconds)
    return Timing(compile_s, wall, cpu, batch * steps)


# OUR ENV ---------------------------------------------------------------------------------------


def one_draw_sampler(env) -> Callable:
    """key -> a uniformly random HybridAction from one uniform number per agent, u ~ U[0, 1):
    kind = ⌊u·K⌋ (uniform), and the fractional part of u·K, which is uniform and independent
    of the kind, scaled into the kind's range as its param (the env reads only param[kind]).
    The JaxMARL sampler draws the same: one number per agent, set on the component `kind`. On
    CPU each random number costs ~20 ns (threefry), more than a spread step spends per agent,
    so the action source must be minimal and the same for both sides."""
    from envs_jax import HybridAction

    n, k = env.num_agents, env.num_kinds
    low, high = jnp.asarray(env.param_low), jnp.asarray(env.param_high)

    def sample(key):
        u = jax.random.uniform(key, (n,)) * k
        kind = jnp.minimum(u.astype(jnp.int32), k - 1)
        param = low[kind] + (high[kind] - low[kind]) * (u - kind)
        return HybridAction(kind=kind, param=jnp.broadcast_to(param[:, None], (n, k)))

    return sample


def measure_spread(batch: int, auto_reset: bool, num_agents: int = 5, min_seconds=1.0) -> Timing:
    import envs_jax

    overrides = {} if num_agents == 5 else {"num_agents": num_agents, "num_landmarks": num_agents}
    env = envs_jax.make("spread", **overrides)
    sampler = one_draw_sampler(env)
    env = envs_jax.AutoReset(env) if auto_reset else env
    steps = scan_length(batch, num_agents)
    return measure_scan(env.reset, env.step, sampler, batch, steps, min_seconds)


# PEERS -----------------------------------------------------------------------------------------


def measure_jaxmarl(python: Path, batches, min_seconds: float) -> dict | None:
    """{"versions": str, "results": {B: Timing}} from the peers' venv; None when it is missing."""
    if not Path(python).exists():
        return None
    cmd = [str(python), str(PEER_SCRIPT), "--min-seconds", str(min_seconds), "--batches"]
    out = subprocess.run(cmd + [str(b) for b in batches], capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        print(f"# JaxMARL measurement failed:\n{out.stderr[-2000:]}", file=sys.stderr)
        return None
    data = json.loads(out.stdout.strip().splitlines()[-1])
    results = {int(b): Timing(**t) for b, t in data["results"].items()}
    return {"versions": data["versions"], "results": results}


def measure_mpe2(seconds: float, num_agents: int = 5) -> tuple[float, float] | None:
    """(env-steps per wall s, per CPU s) of mpe2's parallel_env in a plain Python loop: random
    in-range actions, reset on done; best of three windows."""
    try:
        from mpe2 import simple_spread_v3
    except ImportError:
        return None
    env = simple_spread_v3.parallel_env(N=num_agents, max_cycles=25, continuous_actions=True)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    best_wall = best_cpu = 0.0
    for _ in range(3):
        steps, wall, cpu = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - wall < seconds / 3:
            actions = {a: rng.random(5, dtype=np.float32) for a in env.agents}
            _, _, terminated, truncated, _ = env.step(actions)
            steps += 1
            if any(terminated.values()) or any(truncated.values()):
                env.reset()
        best_wall = max(best_wall, steps / (time.perf_counter() - wall))
        best_cpu = max(best_cpu, steps / max(time.process_time() - cpu, 1e-9))
    return best_wall, best_cpu


# REPORT ----------------------------------------------------------------------------------------


def _version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def header(extra: dict[str, str] | None = None) -> str:
    """A short machine/versions header as markdown bullet lines."""
    cpu = platform.processor() or "?"
    if Path("/proc/cpuinfo").exists():
        names = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if "model name" in ln]
        cpu = names[0] if names else cpu
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    lines = {
        "machine": f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}",
        "load average at start (1, 5, 15 min)": load,
        "python": platform.python_version(),
        "jax / jaxlib": f"{jax.__version__} / {_version('jaxlib')} on {jax.devices()[0].platform}",
        "x64": str(jax.config.jax_enable_x64),
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", "(unset)"),
        "mpe2": _version("mpe2"),
        **(extra or {}),
    }
    return "\n".join(f"- {k}: {v}" for k, v in lines.items())


def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"
    return "–" if x is None else str(x)


def markdown_table(columns: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def _ratio(a: float | None, b: float | None, digits: int = 2) -> str | None:
    return None if a is None or b is None else f"{a / b:,.{digits}f}×"


def batch_table(ours: dict, jaxmarl: dict | None, mpe2: tuple | None) -> str:
    rows = []
    for b, (raw, auto) in ours.items():
        peer = jaxmarl["results"].get(b) if jaxmarl else None
        rows.append(
            [
                b,
                raw.steps_per_s,
                auto.steps_per_s,
                auto.compile_s,
                peer.steps_per_s if peer else None,
                peer.compile_s if peer else None,
                _ratio(auto.steps_per_s, peer and peer.steps_per_s),
                _ratio(auto.steps_per_cpu_s, peer and peer.steps_per_cpu_s),
                _ratio(auto.steps_per_s, mpe2 and mpe2[0], 0),
                _ratio(auto.steps_per_cpu_s, mpe2 and mpe2[1], 0),
            ]
        )
    columns = ["B", "ours step/s", "ours AutoReset/s", "compile s", "JaxMARL step/s"]
    columns += ["JaxMARL compile s", "ours/JaxMARL wall", "ours/JaxMARL CPU"]
    columns += ["ours/mpe2 wall", "ours/mpe2 CPU"]
    return markdown_table(columns, rows)


def scaling_table(timings: dict[int, Timing]) -> str:
    rows, prev, first = [], None, None
    for n, t in timings.items():
        cost = 1e9 * t.cpu_seconds / (t.env_steps * n)  # CPU ns per agent-step
        first = first or (n, cost)
        exponent = None if prev is None else math.log(cost / prev[1]) / math.log(n / prev[0])
        rows.append(
            [
                n,
                t.steps_per_s,
                t.steps_per_s * n,
                cost,
                f"{cost / first[1]:.1f}×",
                f"{n / first[0]:.0f}×",
                None if exponent is None else f"{exponent:.2f}",
            ]
        )
        prev = (n, cost)
    columns = ["N", "env-steps/s", "agent-steps/s", "CPU ns / agent-step", "cost growth"]
    columns += ["N growth", "local exponent"]
    return markdown_table(columns, rows)


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, a smoke run")
    parser.add_argument("--rounds", type=int, default=2, help="alternating peer/ours rounds")
    parser.add_argument("--peers-python", type=Path, default=DEFAULT_PEERS_PYTHON)
    parser.add_argument("--out", type=Path, help="also write the report (markdown) here")
    args = parser.parse_args(argv)
    batches = (1, 64) if args.quick else BATCHES
    scaling_n = (5, 60) if args.quick else SCALING_N
    min_seconds = 0.2 if args.quick else 1.0
    rounds = 1 if args.quick else args.rounds
    out: list[str] = []

    def emit(text=""):
        print(text, flush=True)
        out.append(text)

    emit("## Machine\n")
    emit(header())

    # 1. BATCH SIZES: peers and ours in alternating rounds, best of each
    ours: dict[int, tuple[Timing, Timing]] = {}
    jaxmarl, mpe2 = None, None
    for _ in range(rounds):
        peer = measure_jaxmarl(args.peers_python, batches, min_seconds)
        if peer:
            merged = {
                b: t.best(jaxmarl and jaxmarl["results"].get(b)) for b, t in peer["results"].items()
            }
            jaxmarl = {"versions": peer["versions"], "results": merged}
        rate = measure_mpe2(1.0 if args.quick else 6.0)
        if rate:
            mpe2 = rate if mpe2 is None else (max(mpe2[0], rate[0]), max(mpe2[1], rate[1]))
        for b in batches:
            raw = measure_spread(b, auto_reset=False, min_seconds=min_seconds)
            auto = measure_spread(b, auto_reset=True, min_seconds=min_seconds)
            old = ours.get(b, (None, None))
            ours[b] = (raw.best(old[0]), auto.best(old[1]))

    emit(f"- jaxmarl: {jaxmarl['versions'] if jaxmarl else 'not installed (make install-peers)'}")
    emit("\n## Spread (N = 5, paper config): env-steps/s under lax.scan + vmap\n")
    emit(batch_table(ours, jaxmarl, mpe2))
    emit(
        f"\nmpe2 {_version('mpe2')} Python loop (parallel_env, N = 5, one env): "
        + (f"{mpe2[0]:,.0f} env-steps/s ({mpe2[1]:,.0f} per CPU s)" if mpe2 else "not installed")
    )
    emit(
        "\n'ours step' is the bare step; 'ours AutoReset' adds a reset and a select per step, as "
        "JaxMARL's step does (its auto-reset is built in), so the ratios compare those two. "
        "'CPU' ratios divide CPU time (all threads), which other processes' load barely moves."
    )

    # 2. NUMBER OF AGENTS
    emit(f"\n## Spread scaling in N (B = {SCALING_BATCH}, AutoReset, L = N landmarks)\n")
    scaling = {
        n: measure_spread(SCALING_BATCH, True, num_agents=n, min_seconds=min_seconds)
        for n in scaling_n
    }
    emit(scaling_table(scaling))
    emit(
        "\nThe physics (all-pairs softplus contact, as in MPE) and the graph (N×N distances plus a "
        "K-smallest selection per row) are O(N) per agent-step: the local exponent "
        "d log(cost) / d log(N) should approach 1 from below once per-step overheads stop "
        "dominating, and must not exceed it."
    )
    emit("\n## Targets\n")
    emit(target_lines(ours, jaxmarl, mpe2, scaling))
    report = "\n".join(out)
    if args.out:
        write_report(args.out, report, " ".join(["python benchmarks/bench_env.py", *sys.argv[1:]]))
    return report


def target_lines(ours, jaxmarl, mpe2, scaling: dict[int, Timing]) -> str:
    """The issue's targets, checked on this run's numbers."""
    lines = []

    def check(name, value, target, unit="×"):
        ok = "met" if value >= target else "MISSED"
        lines.append(f"- {name}: {value:,.2f}{unit} (target ≥ {target:g}{unit}): {ok}")

    if jaxmarl and 1024 in ours and 1024 in jaxmarl["results"]:
        auto, peer = ours[1024][1], jaxmarl["results"][1024]
        check("ours/JaxMARL at B = 1024, wall", auto.steps_per_s / peer.steps_per_s, 3)
        check("ours/JaxMARL at B = 1024, CPU", auto.steps_per_cpu_s / peer.steps_per_cpu_s, 3)
    if mpe2:
        best = max(ours.values(), key=lambda t: t[1].steps_per_s)[1]
        check("ours/mpe2 at the best B, wall", best.steps_per_s / mpe2[0], 300)
        check("ours/mpe2 at the best B, CPU", best.steps_per_cpu_s / mpe2[1], 300)
    ns = sorted(scaling)
    if len(ns) >= 2:
        n0, n1 = ns[-2], ns[-1]
        cost = {n: scaling[n].cpu_seconds / (scaling[n].env_steps * n) for n in (n0, n1)}
        exponent = math.log(cost[n1] / cost[n0]) / math.log(n1 / n0)
        ok = "met" if exponent <= 1.15 else "MISSED"  # 1 + timing noise
        lines.append(
            f"- cost per agent-step from N = {n0} to {n1} grows like N^{exponent:.2f} "
            f"(O(N) required, exponent ≤ 1 up to noise): {ok}"
        )
    return "\n".join(lines)


def write_report(path: Path, report: str, command: str) -> None:
    write_generated(path, "bench_env", report, command, "Environment throughput")


if __name__ == "__main__":
    main()
