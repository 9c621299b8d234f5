"""The trainer on this machine's accelerator, measured in minutes: what benchmarks/device_check.sh
runs, one step per process (docs/gpu.md).

    python benchmarks/device_check.py devices --out DIR [--quick]
    python benchmarks/device_check.py case SEEDS[:AXIS] --out DIR [--quick]
    python benchmarks/device_check.py report --out DIR CASE ...

`devices` prints and writes DIR/devices.json: versions, JAX's backend and devices, x64, and the
seed axis "auto" picks. It refuses a full check (exit 3) when the backend is the CPU: JAX falls
back to it when the CUDA plugin is missing or fails to load, and the paper config on a CPU would
only run into the step timeouts.

`case` trains P-DGN on spread's paper config with SEEDS seeds as the lanes of one program, under
seed axis AXIS (map or vmap; default the config's "auto"), from the end of warm-up on, so every
chunk of `chunk_episodes` (20) episodes has its gradient steps (epoch 5, batch 512 per episode)
and one evaluation, as in a real run. It lowers and compiles one chunk (both timed), runs it
once (the first call allocates) and then REPEATS timed chunks, and writes DIR/case-S[-AXIS].json:
the median chunk time, episodes/s of all seeds together, the device's peak memory
(`memory_stats()["peak_bytes_in_use"]`, where the backend keeps it) and the state's size. Each
case is its own process, so each peak is that case's.

`report` gathers the cases (a missing one is reported from the .rc the shell script wrote:
timed out, failed or skipped) into DIR/results.md and DIR/results.json.

--quick: spread's smoke preset (tiny networks, 3-episode chunks), two timed chunks, compiled
by XLA at -O0: the same steps in seconds on a CPU (tests/test_device_check.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPEATS = {False: 3, True: 2}  # timed chunks after the first call, full and --quick
NOT_A_GPU = 3  # the exit code of `devices` that stops a full check on a CPU
QUICK_XLA_FLAG = "--xla_backend_optimization_level=0"


def devices(out: Path, quick: bool) -> int:
    import jax
    import jaxlib

    import pdgn_jax  # noqa: F401  (sets its XLA:CPU flag before the backend starts)
    from pdgn_jax.config import TrainConfig
    from pdgn_jax.driver.devices import placement, x64_warning

    backend = jax.default_backend()
    info = {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "backend": backend,
        "devices": [f"{d} ({d.device_kind})" for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
        "auto_seed_axis": placement(TrainConfig())["seed_axis"],
        "quick": quick,
    }
    (out / "devices.json").write_text(json.dumps(info, indent=2) + "\n")
    for key, value in info.items():
        print(f"{key}: {value}")
    warning = x64_warning()
    if warning:
        print(warning)
    if backend == "cpu" and not quick:
        print(
            "device_check: JAX sees no accelerator (backend cpu): run `make install-cuda` and "
            "check nvidia-smi; --quick runs the tiny check on a CPU",
            file=sys.stderr,
        )
        return NOT_A_GPU
    return 0


def parse_case(case: str) -> tuple[int, str]:
    seeds, _, axis = case.partition(":")
    if not seeds.isdigit() or int(seeds) < 1 or axis not in ("", "auto", "map", "vmap"):
        raise SystemExit(f"device_check: bad case {case!r}; expected SEEDS[:auto|map|vmap]")
    return int(seeds), axis or "auto"


def run_case(case: str, out: Path, quick: bool) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import pdgn_jax  # noqa: F401
    from pdgn_jax.config import resolve
    from pdgn_jax.driver.devices import placement
    from pdgn_jax.learner.trainer import Trainer

    seeds, axis = parse_case(case)
    config = resolve("spread", "pdgn", "smoke" if quick else "paper", {"seed_axis": axis})
    trainer = Trainer(config)
    episodes = config.chunk_episodes
    state = trainer.init(list(range(seeds)))
    # past warm-up: each chunk updates (and evaluates once) as the rest of a run does
    state = state.replace(episode=jnp.asarray(config.warmup_episodes, jnp.int32))
    state_bytes = sum(x.nbytes for x in jax.tree.leaves(state))
    # a line per phase, so that the log of a case cut short by its timeout shows how far it got
    print(f"{case}: {seeds} seeds, {state_bytes / 2**20:,.0f} MiB of state; lowering", flush=True)
    t0 = time.perf_counter()
    lowered = Trainer.train_chunk.lower(trainer, state, episodes)
    t1 = time.perf_counter()
    print(f"{case}: lowered in {t1 - t0:.1f} s; compiling", flush=True)
    compiled = lowered.compile()
    t2 = time.perf_counter()
    print(f"{case}: compiled in {t2 - t1:.1f} s; first chunk", flush=True)
    state, metrics = jax.block_until_ready(compiled(state))
    first = time.perf_counter() - t2
    seconds = []
    for _ in range(REPEATS[quick]):
        tic = time.perf_counter()
        state, metrics = jax.block_until_ready(compiled(state))
        seconds.append(time.perf_counter() - tic)
    chunk = statistics.median(seconds)
    stats = jax.local_devices()[0].memory_stats() or {}
    result = {
        "case": case,
        "status": "ok",
        "seeds": seeds,
        "preset": config.preset,
        "seed_axis_setting": axis,
        **placement(config),
        "chunk_episodes": episodes,
        "lower_s": t1 - t0,
        "compile_s": t2 - t1,
        "first_chunk_s": first,
        "chunk_s": seconds,
        "episodes_per_s": seeds * episodes / chunk,
        "episodes_per_s_per_seed": episodes / chunk,
        "peak_bytes": stats.get("peak_bytes_in_use"),
        "bytes_limit": stats.get("bytes_limit"),
        "state_bytes": state_bytes,
        "losses_finite": bool(np.isfinite(np.asarray(metrics["critic_loss"])).all()),
    }
    (out / f"{case_name(case)}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"{case}: {result['episodes_per_s']:.2f} episodes/s ({seeds} seeds, seed_axis "
        f"{result['seed_axis']}), chunk {chunk:.3f} s, compile {result['compile_s']:.1f} s, "
        f"peak {mib(result['peak_bytes'])}"
    )
    return 0


def case_name(case: str) -> str:
    """The files of a case: "5:map" -> case-5-map.json (.log and .rc from the shell script)."""
    return "case-" + case.replace(":", "-")


def mib(n) -> str:
    return "n/a" if n is None else f"{n / 2**20:,.0f} MiB"


def case_result(out: Path, case: str) -> dict:
    """The case's JSON, or what its exit code (its .rc, from the shell script) says."""
    path = out / f"{case_name(case)}.json"
    if path.exists():
        return json.loads(path.read_text())
    rc_path = out / f"{case_name(case)}.rc"
    rc = rc_path.read_text().strip() if rc_path.exists() else ""
    known = {"124": "timed out", "137": "killed (out of memory?)", "skipped": "skipped (budget)"}
    status = known.get(rc, f"failed (exit {rc or '?'})")
    return {"case": case, "status": status}


def report(out: Path, cases: list[str]) -> int:
    info_path = out / "devices.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    results = [case_result(out, c) for c in cases]
    (out / "results.json").write_text(
        json.dumps({"devices": info, "cases": results}, indent=2) + "\n"
    )
    lines = [
        "# device_check",
        "",
        f"- devices: {', '.join(info.get('devices', ['?']))} (backend {info.get('backend', '?')})",
        f"- jax {info.get('jax', '?')}, jaxlib {info.get('jaxlib', '?')}, python "
        f"{info.get('python', '?')}, x64 {info.get('x64', '?')}",
        f"- spread {'smoke (--quick)' if info.get('quick') else 'paper'} config, P-DGN; "
        "episodes/s of all seeds together, median of the timed chunks",
        "",
        "| seeds | seed_axis | episodes/s | per seed | chunk s | first chunk s | lower s "
        "| compile s | peak memory | state | losses finite |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if r["status"] != "ok":
            lines.append(f"| {r['case']} | {r['status']} | | | | | | | | | |")
            continue
        axis = r["seed_axis"] + (" (auto)" if r["seed_axis_setting"] == "auto" else "")
        lines.append(
            f"| {r['seeds']} | {axis} | {r['episodes_per_s']:.2f} | "
            f"{r['episodes_per_s_per_seed']:.2f} | {statistics.median(r['chunk_s']):.3f} | "
            f"{r['first_chunk_s']:.2f} | {r['lower_s']:.1f} | {r['compile_s']:.1f} | "
            f"{mib(r['peak_bytes'])} | {mib(r['state_bytes'])} | {r['losses_finite']} |"
        )
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(r["status"] == "ok" for r in results) else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("step", choices=("devices", "case", "report"))
    parser.add_argument("cases", nargs="*", help="case: one SEEDS[:AXIS]; report: all of them")
    parser.add_argument("--out", type=Path, required=True, help="results directory")
    parser.add_argument("--quick", action="store_true", help="smoke preset: seconds on a CPU")
    args = parser.parse_intermixed_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.quick:  # tests the steps, not the speed: XLA's quickest compile (a third of -O2's)
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {QUICK_XLA_FLAG}".strip()
    if args.step == "devices":
        return devices(args.out, args.quick)
    if args.step == "case":
        if len(args.cases) != 1:
            parser.error("case takes one SEEDS[:AXIS]")
        return run_case(args.cases[0], args.out, args.quick)
    return report(args.out, args.cases)


if __name__ == "__main__":
    sys.exit(main())
