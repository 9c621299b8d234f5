"""The "step" schedule's seeds sharing the machine: Bester's MP-DQN (`bester-mpdqn`, `quick`
preset) on Platform and Goal, 1 seed and 10 seeds in one program (seed_axis map and vmap), against
the original PyTorch code (cycraig/MP-DQN) on the same episodes, ours and theirs alternately
(A B A B) in one run. `make bench-train` includes it as its section 7; on its own:

    make bench-step-schedule   # .venv/bin/python benchmarks/bench_step_schedule.py \\
                               #     --out docs/benchmarks/bench_train.md
    .venv/bin/python benchmarks/bench_step_schedule.py --quick   # 500 episodes, one round

Ours: episodes 0 to EPISODES - 1 in chunks of the preset's 250 (with its evaluations every 250),
each program compiled ahead of time (the compile row), so every chunk is timed without it.
Theirs: /work/shared/tools/pamdp-original's drivers in their own venv (gym 0.26.2, numpy < 2,
torch 2.13.0 CPU; docs/benchmarks/step_schedule_profile.md), one seed, the same episodes, no
evaluation; skipped with a line when the venv or a checkout is absent (ORIG_PYTHON, MPDQN_REPO,
GYM_PLATFORM_REPO, GYM_GOAL_REPO, ORIG_DRIVERS override the paths).
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
from gendoc import write_generated

from pdgn_jax.config import resolve
from pdgn_jax.learner.trainer import Trainer

ENVS = ("platform", "goal")
SEEDS = 10
TARGETS = {"seeds": 4.0, "original": 50.0, "compile_s": 10.0}
ORIG = {
    "python": os.environ.get("ORIG_PYTHON", "/work/venv-orig/bin/python"),
    "drivers": os.environ.get("ORIG_DRIVERS", "/work/shared/tools/pamdp-original"),
    "MPDQN_REPO": os.environ.get("MPDQN_REPO", "/work/orig/MP-DQN"),
    "GYM_PLATFORM_REPO": os.environ.get("GYM_PLATFORM_REPO", "/work/orig/gym-platform"),
    "GYM_GOAL_REPO": os.environ.get("GYM_GOAL_REPO", "/work/orig/gym-goal"),
}
PROGRAMS = (
    ("1 seed", 1, "map"),
    ("10 seeds, map", SEEDS, "map"),
    ("10 seeds, vmap", SEEDS, "vmap"),
)


# OURS
class Ours:
    """One program (env, seeds, seed axis), compiled once; `run` trains episodes 0..E-1."""

    def __init__(self, env: str, seeds: int, axis: str, episodes: int):
        self.config = resolve(env, "bester-mpdqn", "quick", {"seed_axis": axis})
        self.trainer, self.seeds, self.episodes = Trainer(self.config), seeds, episodes
        self.chunk = min(self.config.chunk_episodes, episodes)
        state = self.trainer.init(list(range(seeds)))
        tic = time.perf_counter()
        self.compiled = Trainer.train_chunk.lower(self.trainer, state, self.chunk).compile()
        self.compile_s = time.perf_counter() - tic

    def run(self) -> dict:
        """-> {"times", "cpu": wall and CPU s per chunk, "updates": gradient steps, all seeds}."""
        state = self.trainer.init(list(range(self.seeds)))
        times, cpu, steps = [], [], 0.0
        for _ in range(self.episodes // self.chunk):
            tic, cpu0 = time.perf_counter(), time.process_time()
            state, metrics = self.compiled(state)
            metrics = jax.device_get(metrics)
            times.append(time.perf_counter() - tic)
            cpu.append(time.process_time() - cpu0)
            steps += float(np.sum(metrics["gradient_steps"]))
        return {"times": times, "cpu": cpu, "updates": steps}


# THEIRS
def original_missing(env: str) -> str | None:
    need = [ORIG["python"], ORIG["MPDQN_REPO"], ORIG[f"GYM_{env.upper()}_REPO"], _driver(env)]
    absent = [p for p in need if not Path(p).exists()]
    return ", ".join(absent) if absent else None


def _driver(env: str) -> str:
    return str(Path(ORIG["drivers"]) / f"drive_{env}_mpdqn.py")


def original(env: str, seed: int, episodes: int) -> dict:
    """Their agent on their env, one seed, `episodes` episodes -> {"s", "steps_per_s"}: their
    env steps, one gradient step each past the replay threshold."""
    env_vars = {**os.environ, **{k: v for k, v in ORIG.items() if k.endswith("_REPO")}}
    # one thread, as the drivers' README advises beside other jobs: with 2, PyTorch's tiny ops
    # spin-wait for a second core that other processes hold (measured: a 2000-episode run on
    # Platform took over 20 min at load 7)
    env_vars["OMP_NUM_THREADS"] = env_vars.get("OMP_NUM_THREADS", "1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(
        [ORIG["python"], _driver(env), str(seed), str(episodes), "0"],
        capture_output=True,
        text=True,
        env=env_vars,
        check=False,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    last = re.search(r"episodes in ([\d.]+) s", out.stdout)
    if out.returncode or not last:
        raise RuntimeError(f"original {env}: {out.stderr.strip().splitlines()[-1:]}")
    # Platform's driver ends with env-steps/s; both print "<elapsed>s <steps> steps" every 500
    rate = re.search(r"([\d.]+) env-steps/s", out.stdout)
    marks = re.findall(r" (\d+)s (\d+) steps", out.stdout)
    if rate:
        steps_per_s = float(rate.group(1))
    else:
        steps_per_s = int(marks[-1][1]) / max(int(marks[-1][0]), 1) if marks else np.nan
    # CPU time of the whole process (imports and setup too: a few % of a 2000-episode run)
    return {"s": float(last.group(1)), "cpu": cpu, "steps_per_s": steps_per_s}


# REPORT
def measure(env: str, episodes: int, rounds: int) -> dict:
    ours = {name: Ours(env, s, axis, episodes) for name, s, axis in PROGRAMS}
    missing = original_missing(env)
    if missing:
        print(f"bench_step_schedule: the original code skipped on {env}: absent {missing}")
    runs = {name: [] for name in ours}
    theirs = []
    for r in range(rounds):  # A B A B: ours, theirs, ours, theirs
        for name, program in ours.items():
            runs[name].append(program.run())
        if not missing:
            theirs.append(original(env, r, episodes))
    return {"ours": ours, "runs": runs, "theirs": theirs, "missing": missing}


def _rate(program: Ours, runs: list[dict], skip_first: bool, clock: str = "times") -> float:
    """Median over rounds of seed-episodes per second of `clock` ("times": wall, "cpu": this
    process's CPU), after the first chunk if skip_first."""
    rates = []
    for run in runs:
        times = run[clock][1:] if skip_first and len(run[clock]) > 1 else run[clock]
        rates.append(program.chunk * len(times) * program.seeds / sum(times))
    return float(np.median(rates))


def section(quick: bool, envs=ENVS, episodes=None, rounds=None, episode_schedule_too=True):
    episodes = episodes or (500 if quick else 2000)
    rounds = rounds or (1 if quick else 2)
    out = [
        "",
        "### 7. The step schedule: 10 seeds in one program, and the original code",
        "",
        f"bester-mpdqn, `quick` preset, episodes 0–{episodes - 1} in chunks of 250 (evaluations "
        f"every 250 included), {rounds} round(s) of ours and theirs alternately, medians. "
        "seed-episodes/s = episodes × seeds / wall s; 'after chunk 1' leaves out the first "
        "chunk (its replay fills before the gradient steps start, so it runs faster); 'vs 1 "
        "seed' compares those, on wall time and on this process's CPU time; cores = CPU / wall; "
        "steps/s: ours gradient steps, theirs env steps (one gradient step each past 500 "
        "transitions). The original: cycraig/MP-DQN's agent on their env, one seed per process "
        f"(PyTorch, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '1')}), episodes/s over "
        "the same episodes; its CPU time "
        "is the process's (getrusage). Targets are judged on wall time, as the issue states "
        "them; on a machine shared with other jobs the CPU-time columns say more.",
        "",
        f"- load average at start: {', '.join(f'{x:.1f}' for x in os.getloadavg())}",
    ]
    results = {env: measure(env, episodes, rounds) for env in envs}
    out += [f"- load average at end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}", ""]
    out += [
        "| env | program | seed-episodes/s | after chunk 1 | vs 1 seed | vs 1 seed, CPU time "
        "| cores | steps/s | vs the original | vs the original, CPU time | compile |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    verdict = []
    for env, res in results.items():
        ours, runs = res["ours"], res["runs"]
        base = _rate(ours["1 seed"], runs["1 seed"], True)
        base_cpu = _rate(ours["1 seed"], runs["1 seed"], True, "cpu")
        theirs = res["theirs"]
        orig = float(np.median([episodes / t["s"] for t in theirs])) if theirs else None
        orig_cpu = float(np.median([episodes / t["cpu"] for t in theirs])) if theirs else None
        for name, program in ours.items():
            every, late = _rate(program, runs[name], False), _rate(program, runs[name], True)
            every_cpu = _rate(program, runs[name], False, "cpu")
            late_cpu = _rate(program, runs[name], True, "cpu")
            seconds = np.median([sum(r["times"]) for r in runs[name]])
            cores = np.median([sum(r["cpu"]) / sum(r["times"]) for r in runs[name]])
            updates = np.median([r["updates"] for r in runs[name]]) / seconds
            vs = f"{every / orig:.1f}×" if orig else "–"
            vs_cpu = f"{every_cpu / orig_cpu:.1f}×" if orig else "–"
            out.append(
                f"| {env} | {name} | {every:.0f} | {late:.0f} | {late / base:.2f}× | "
                f"{late_cpu / base_cpu:.2f}× | {cores:.2f} | {updates:.0f} | {vs} | {vs_cpu} | "
                f"{program.compile_s:.1f} s |"
            )
        if orig:
            steps = np.median([t["steps_per_s"] for t in theirs])
            cores = np.median([t["cpu"] / t["s"] for t in theirs])
            out.append(
                f"| {env} | the original, 1 seed | {orig:.1f} | – | – | – | {cores:.2f} | "
                f"{steps:.0f} | 1.0× | 1.0× ({orig_cpu:.1f} per CPU-s) | – |"
            )
        else:
            out.append(f"| {env} | the original | skipped: absent {res['missing']} |" + " |" * 8)
        tens = [n for n in ours if ours[n].seeds == SEEDS]
        best = max(_rate(ours[n], runs[n], True) for n in tens)
        best_all = max(_rate(ours[n], runs[n], False) for n in tens)
        compile_s = max(p.compile_s for p in ours.values())
        verdict.append((env, best / base, best_all / orig if orig else None, compile_s))
    out += ["", "| target | env | reached | |", "| --- | --- | --- | --- |"]
    for env, seeds, orig, compile_s in verdict:
        met = lambda ok: "met" if ok else "not met"  # noqa: E731
        out.append(
            f"| 10 seeds ≥ {TARGETS['seeds']:.0f}× the seed-episodes/s of 1 seed | {env} | "
            f"{seeds:.2f}× | {met(seeds >= TARGETS['seeds'])} |"
        )
        out.append(
            f"| 10 seeds ≥ {TARGETS['original']:.0f}× the original's episodes/s | {env} | "
            + (f"{orig:.1f}× | {met(orig >= TARGETS['original'])} |" if orig else "– | skipped |")
        )
        out.append(
            f"| compile ≤ {TARGETS['compile_s']:.0f} s | {env} | {compile_s:.1f} s (slowest "
            f"program) | {met(compile_s <= TARGETS['compile_s'])} |"
        )
    return out + (episode_schedule(1 if quick else 3) if episode_schedule_too else [])


def episode_schedule(rounds: int) -> list[str]:
    """The episode schedule beside it: P-DGN, spread `paper`, 5 seeds in one program against
    one seed's program called 5 times (bench_train's section 4, its programs), interleaved."""
    import bench_train  # benchmarks/, beside this script

    trainer = Trainer(resolve("spread", "pdgn", "paper"))
    state = bench_train.filled_state(trainer, list(range(bench_train.SEEDS)))
    programs = bench_train.chunk_programs(trainer, state, 2)
    episode = int(state.episode)
    walls = {"map": [], "vmap": [], "one": []}
    for _ in range(rounds + 1):  # the first round warms up
        for axis in ("map", "vmap"):
            compiled, lanes_state, _ = programs[axis]
            copy = jax.tree.map(jax.numpy.copy, lanes_state)
            walls[axis].append(bench_train.run_chunk(compiled, copy, episode)[1])
        one, singles, _ = programs["one"]
        walls["one"].append(
            sum(
                bench_train.run_chunk(one, jax.tree.map(jax.numpy.copy, s), episode)[1]
                for s in singles
            )
        )
    seq = float(np.median(walls["one"][1:]))
    ratio = {a: seq / float(np.median(walls[a][1:])) for a in ("map", "vmap")}
    return [
        "",
        f"Episode schedule (P-DGN, spread `paper`, train_chunk of 2 learning episodes, "
        f"{rounds} rounds): 5 seeds in one program run at {ratio['map']:.2f}× (seed_axis map) "
        f"and {ratio['vmap']:.2f}× (vmap) the throughput of one seed's program called 5 times "
        "(bench_train § 4's measure).",
    ]


def write_doc(path: Path, text: str, command: str) -> None:
    write_generated(path, "bench_step_schedule", text, command, "The step schedule's benchmark")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="500 episodes, one round")
    parser.add_argument("--out", type=Path, help="write the section into this markdown file")
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--episodes", type=int, help="default 2000 (--quick 500)")
    parser.add_argument("--rounds", type=int, help="default 2 (--quick 1)")
    parser.add_argument("--no-episode-schedule", action="store_true", help="skip spread's row")
    args = parser.parse_args()
    text = "\n".join(
        section(args.quick, args.envs, args.episodes, args.rounds, not args.no_episode_schedule)
    )
    print(text)
    if args.out:
        command = "make bench-step-schedule  # .venv/bin/python " + " ".join(sys.argv)
        write_doc(args.out, text, command)


if __name__ == "__main__":
    main()
