"""Timing of compiled programs for the benchmarks: wall and CPU time of one call, compile time
apart, medians over interleaved rounds; the machine header every report opens with."""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np


# TIMING
@dataclasses.dataclass
class Timing:
    walls: list[float]
    cpus: list[float]
    compile_s: float = float("nan")

    @property
    def wall(self) -> float:
        return float(np.median(self.walls))

    @property
    def best(self) -> float:
        return float(min(self.walls))

    @property
    def cores(self) -> float:
        return float(np.median(self.cpus) / np.median(self.walls))


def run_once(fn: Callable, *args) -> tuple[float, float, object]:
    t0, c0 = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, time.process_time() - c0, out


def compile_timed(jitted, *args, options=None):
    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile(compiler_options=options)
    return compiled, time.perf_counter() - t0


# REPORT
def header() -> list[str]:
    cpu = platform.processor() or "?"
    if Path("/proc/cpuinfo").exists():
        names = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if "model name" in ln]
        cpu = names[0] if names else cpu
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    import jaxlib

    return [
        f"- machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}",
        f"- load average at start (1, 5, 15 min): {load}",
        f"- python {platform.python_version()}, jax / jaxlib {jax.__version__} / "
        f"{jaxlib.__version__}"
        f" on {jax.devices()[0].platform}, x64 {jax.config.jax_enable_x64}",
        f"- XLA_FLAGS (after `import pdgn_jax`): `{os.environ.get('XLA_FLAGS', '')}`",
    ]


def fmt_time(t: Timing, per: int = 1) -> str:
    return f"{1e3 * t.wall / per:,.0f} ms (best {1e3 * t.best / per:,.0f})"
