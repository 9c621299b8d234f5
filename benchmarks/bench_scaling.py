"""Lanes over devices (pdgn_jax/driver/devices.py): the same 4 seeds of spread's paper config on 1,
2 and 4 forced host devices, steady-state episodes per second after the compile.

Each device count runs in a fresh process (XLA reads the forced device count when it starts).
On a 2-core machine the forced devices share the same 2 cores, so this measures the layout's
overhead (threads, per-device dispatch, the metrics' gather), not a speed-up; on a machine with
several GPUs the same row measures the scaling. `make bench-train` includes it as its section 6.

    python benchmarks/bench_scaling.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEVICES, SEEDS = (1, 2, 4), 4

# one process: build the layout, compile (first chunk), then time `chunks` learning chunks
PROBE = """
import json, sys, time
import jax
from pdgn_jax.config import resolve
from pdgn_jax.driver.devices import Layout
from pdgn_jax.learner.trainer import Trainer
devices, seeds, episodes, chunks, preset = (int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]),
                                             int(sys.argv[4]), sys.argv[5])
config = resolve("spread", "pdgn", preset, {"warmup_episodes": 1, "warmup_transitions": 25})
trainer = Trainer(config)
layout = Layout.for_run(seeds, devices)
tic = time.perf_counter()
state = layout.init(trainer, list(range(seeds)))
state, metrics = layout.train_chunk(trainer, state, episodes)
layout.gather(metrics)
compile_s = time.perf_counter() - tic
times = []
for _ in range(chunks):
    tic = time.perf_counter()
    state, metrics = layout.train_chunk(trainer, state, episodes)
    layout.gather(metrics)
    times.append(time.perf_counter() - tic)
layout.close()
times.sort()
print(json.dumps({"devices": devices, "per_device": layout.per_device, "compile_s": compile_s,
                  "chunk_s": times[len(times) // 2], "episodes": episodes}))
"""


def measure(devices: int, episodes: int, chunks: int, preset: str) -> dict:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": flags.strip()}
    args = [str(devices), str(SEEDS), str(episodes), str(chunks), preset]
    done = subprocess.run(
        [sys.executable, "-c", PROBE, *args], env=env, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"bench_scaling: {devices} devices failed: {done.stderr[-800:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def section(quick: bool) -> list[str]:
    """Section 6 of docs/benchmarks/bench_train.md: one row per device count."""
    preset = "smoke" if quick else "paper"
    episodes, chunks = (2, 2) if quick else (2, 5)
    rows = [measure(d, episodes, chunks, preset) for d in DEVICES]
    base = rows[0]["episodes"] / rows[0]["chunk_s"]
    cores = os.cpu_count()
    out = [
        "",
        f"### 6. Scaling: {SEEDS} seeds over 1 → 2 → 4 forced host devices",
        "",
        f"spread {preset}, {SEEDS} seeds, per-device programs (devices.py), median of {chunks} "
        f"chunks of {episodes} learning episodes after the compile. The forced devices share "
        f"this machine's {cores} cores: this row measures the layout's overhead, not a speed-up.",
        "",
        "| devices | seeds per device | episodes/s (all seeds) | vs 1 device "
        "| first chunk (compile) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        rate = r["episodes"] / r["chunk_s"]
        out.append(
            f"| {r['devices']} | {r['per_device']} | {rate:.2f} | {rate / base:.2f}× | "
            f"{r['compile_s']:.1f} s |"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="spread smoke, 2 chunks")
    print("\n".join(section(parser.parse_args().quick)))


if __name__ == "__main__":
    main()
