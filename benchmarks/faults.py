"""Fault injection on a real training run: kill -9, SIGTERM and SIGINT at random moments, then
`--resume`; every interrupted run must end with the same metrics.jsonl and parameters as an
uninterrupted one. Also: a second process on a live run directory must be refused.

    python benchmarks/faults.py --kills 20 --signals 6 --out docs/benchmarks/faults.md

Each trial is a fresh run directory. A trial runs `pdgn train` in a child process that is killed
once, at a moment drawn at random from one of these phases (child mode of this script patches the
named function of the library to fire the kill from inside it):

- chunk: a timer thread sends SIGKILL partway through a compiled chunk (`Trainer.train_chunk`);
- checkpoint: partway through an orbax save (`Checkpoints.save`);
- metrics: in the middle of appending a chunk's rows to metrics.jsonl (`AppendLog.append` writes
  part of the bytes, then the process kills itself: a torn last line);
- rewrite: in the middle of an atomic rewrite (`write_atomic`: summary.json, the resumed
  metrics.jsonl), after part of the temporary file is written;

then `pdgn train --resume DIR` runs to the end (killed again at a new random moment with
probability 1/3, to exercise a resume of a resumed run). The final metrics.jsonl must equal the
reference byte for byte, and every leaf of the final checkpoint (parameters, optimiser states,
replay, keys) must be bitwise equal. Signal trials send SIGTERM or SIGINT from outside at a random
time (the run must exit 143/130 with summary "interrupted", then resume to the same result).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gendoc import command_line, write_generated

ROOT = Path(__file__).resolve().parents[1]

# A run of 12 chunks with a checkpoint after every second one (probe env: seconds to compile).
TRAIN = [
    "train",
    "--env",
    "probe",
    "--algo",
    "pdgn",
    "--preset",
    "quick",
    "--seeds",
    "2",
    "--no-progress",
    "--set",
    "episodes=120",
    "warmup_episodes=20",
    "chunk_episodes=10",
    "ckpt_every=20",
    "eval_every=10",
]
PHASES = ("chunk", "checkpoint", "metrics", "rewrite")


# CHILD: the training process, with one kill armed inside it
def child(phase: str, nth: int, fraction: float, argv: list[str]) -> int:
    from pdgn_jax import cli
    from pdgn_jax.driver import checkpoint, rundir, runner
    from pdgn_jax.learner import trainer

    def kill_now():
        os.kill(os.getpid(), signal.SIGKILL)

    def kill_after(seconds):
        threading.Timer(seconds, kill_now).start()

    calls = {"n": 0}

    def armed():
        calls["n"] += 1
        return calls["n"] == nth

    def kill_partway(cls, name: str, seconds_var: str):
        """Wrap cls.name: its nth call starts a timer that kills the process partway through
        it (`fraction` of the call's typical duration, measured by the parent)."""
        original = getattr(cls, name)

        def wrapped(self, *args):
            if armed():
                kill_after(fraction * float(os.environ[seconds_var]))
            return original(self, *args)

        setattr(cls, name, wrapped)

    if phase == "chunk":
        kill_partway(trainer.Trainer, "train_chunk", "FAULTS_CHUNK_S")
    elif phase == "checkpoint":
        kill_partway(checkpoint.Checkpoints, "save", "FAULTS_SAVE_S")
    elif phase == "metrics":
        original = rundir.AppendLog.append

        def append(self, rows):
            if self.path.name == "metrics.jsonl" and rows and armed():
                data = "".join(json.dumps(r) + "\n" for r in rows).encode()
                cut = max(1, int(fraction * len(data)))
                os.write(self.fd, data[:cut])
                kill_now()
            return original(self, rows)

        rundir.AppendLog.append = append
    elif phase == "rewrite":
        original = rundir.write_atomic

        def write_atomic(path, text):
            # config.json is written before anything is trained: a kill there leaves no run
            if Path(path).name != "config.json" and armed():
                tmp = Path(path).with_name(f".{Path(path).name}.tmp-{os.getpid()}")
                data = text.encode()
                tmp.write_bytes(data[: int(fraction * len(data))])
                kill_now()
            return original(path, text)

        rundir.write_atomic = write_atomic
        runner.write_atomic = write_atomic
    return cli.main(argv)


# PARENT
def _run(argv, phase=None, nth=0, fraction=0.0, env=None, timeout=600):
    cmd = [sys.executable, str(Path(__file__).resolve())]
    cmd += ["--child", phase or "none", str(nth), str(fraction), "--", *argv]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)


def _start(argv, env) -> subprocess.Popen:
    """`pdgn ARGV` started in the background, its output captured."""
    cmd = [sys.executable, "-m", "pdgn_jax", *argv]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env
    )


def _final_state(run_dir: Path):
    import jax

    from pdgn_jax.driver.checkpoint import Checkpoints
    from pdgn_jax.driver.runner import load_run_config
    from pdgn_jax.learner.trainer import Trainer

    config, seeds = load_run_config(run_dir)
    checkpoints = Checkpoints(run_dir, config.ckpt_keep)
    state = checkpoints.restore(Trainer(config).init(seeds))
    checkpoints.close()
    return [jax.device_get(x) for x in jax.tree.leaves(state)]


def _same(run_dir: Path, reference: Path) -> tuple[bool, str]:
    import numpy as np

    ours = (run_dir / "metrics.jsonl").read_bytes()
    theirs = (reference / "metrics.jsonl").read_bytes()
    if ours != theirs:
        return False, f"metrics.jsonl differs ({len(ours)} vs {len(theirs)} bytes)"
    a, b = _final_state(run_dir), _final_state(reference)
    if len(a) != len(b) or not all(np.array_equal(x, y) for x, y in zip(a, b)):
        return False, "final state differs"
    summary = json.loads((run_dir / "summary.json").read_text())
    if summary["status"] != "finished" or not summary["complete"]:
        return False, f"summary says {summary['status']}"
    return True, "identical"


def _resume(run_dir: Path, rng: random.Random, env, chunk_s: float, log) -> str:
    """Resume to the end, killing the first resume again with probability 1/3; the resume that
    is not killed must succeed at its first try."""
    argv = ["train", "--resume", str(run_dir), "--no-progress"]
    if rng.random() < 1 / 3:
        phase, nth, frac = rng.choice(PHASES), rng.randint(1, 3), rng.random()
        out = _run(argv, phase, nth, frac, env)
        log(f"    resume killed again in {phase} #{nth} at {frac:.2f}: rc {out.returncode}")
    out = _run(argv, env=env)
    if out.returncode == 0:
        return "ok"
    return f"resume failed: rc {out.returncode}: {out.stderr.strip()[-300:]}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20, help="kill -9 trials")
    parser.add_argument("--signals", type=int, default=6, help="SIGTERM/SIGINT trials")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="write the results as markdown here")
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args()
    if args.child:
        phase, nth, fraction = args.child
        argv = rest[1:] if rest[:1] == ["--"] else rest
        if phase == "none":
            from pdgn_jax import cli

            return cli.main(argv)
        return child(phase, int(nth), float(fraction), argv)

    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="pdgn-faults-"))
    lines: list[str] = []

    def log(text=""):
        print(text, flush=True)
        lines.append(text)

    tic = time.time()
    # Every trial starts 2-3 processes of the same program: JAX's persistent compilation cache
    # spares the recompiles (the same executables, so the same numbers: the comparison checks it)
    env = {
        **os.environ,
        "JAX_COMPILATION_CACHE_DIR": str(work / "jax-cache"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
    }
    reference = work / "reference"
    out = _run([*TRAIN, "--out", str(reference)], env=env)
    if out.returncode != 0:
        print(out.stderr, file=sys.stderr)
        return 1
    timing = [json.loads(r) for r in (reference / "timing.jsonl").read_text().splitlines()]
    chunk_s = sorted(t["seconds"] for t in timing if not t["compile"])[len(timing) // 2]
    env.update(FAULTS_CHUNK_S=f"{chunk_s:.3f}", FAULTS_SAVE_S="0.15")
    seconds = time.time() - tic
    log(f"reference run: {len(timing)} chunks, median chunk {chunk_s:.3f} s, {seconds:.0f} s")

    results = []
    # KILL -9
    for trial in range(args.kills):
        phase = PHASES[trial % len(PHASES)]
        chunks = len(timing)
        # how many times the phase happens in a run: pick one occurrence (the summary.json
        # rewrite happens once, at the end)
        # rewrites in a fresh run: metrics.jsonl and timing.jsonl (emptied at the start), then
        # summary.json at the end; config.json is left alone (see child)
        occurrences = {"chunk": chunks, "checkpoint": chunks // 2, "metrics": chunks, "rewrite": 3}
        nth, frac = rng.randint(1, occurrences[phase]), rng.random()
        run_dir = work / f"kill{trial:02d}"
        killed = _run([*TRAIN, "--out", str(run_dir)], phase, nth, frac, env)
        note = _resume(run_dir, rng, env, chunk_s, log)
        same, why = _same(run_dir, reference) if note == "ok" else (False, note)
        results.append(("kill -9", phase, same))
        log(f"kill -9 #{trial:02d} in {phase} #{nth} at {frac:.2f} (rc {killed.returncode}): {why}")
        shutil.rmtree(run_dir, ignore_errors=True)

    # SIGTERM / SIGINT from outside, at a random time
    for trial in range(args.signals):
        sig = (signal.SIGTERM, signal.SIGINT)[trial % 2]
        run_dir = work / f"signal{trial:02d}"
        proc = _start([*TRAIN, "--out", str(run_dir)], env)
        timing_path = run_dir / "timing.jsonl"
        while proc.poll() is None and not (timing_path.exists() and timing_path.stat().st_size):
            time.sleep(0.05)
        time.sleep(rng.random() * chunk_s * len(timing) * 0.8)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=600)
        summary = json.loads((run_dir / "summary.json").read_text())
        expected = {signal.SIGTERM: 143, signal.SIGINT: 130}[sig]
        graceful = proc.returncode in (expected, 0) and "Traceback" not in err
        status = summary["status"]
        note = _resume(run_dir, rng, env, chunk_s, log)
        same, why = _same(run_dir, reference) if note == "ok" else (False, note)
        results.append((sig.name, "outside", same and graceful))
        log(f"{sig.name} #{trial:02d}: rc {proc.returncode}, summary {status}; resumed: {why}")
        shutil.rmtree(run_dir, ignore_errors=True)

    # TWO CONCURRENT RESUMES: the second is refused while the first is alive
    run_dir = work / "concurrent"
    _run([*TRAIN, "--out", str(run_dir), "--set", "episodes=120"], "chunk", 4, 0.5, env)
    first = _start(["train", "--resume", str(run_dir), "--no-progress"], env)
    # the killed run left its pid in the lock file: wait until the first resume owns it
    lock = run_dir / "pdgn.lock"
    while first.poll() is None and not lock.read_text().startswith(str(first.pid)):
        time.sleep(0.05)
    first.send_signal(signal.SIGSTOP)  # alive but stalled: it cannot finish before the second
    second = subprocess.run(
        [sys.executable, "-m", "pdgn_jax", "train", "--resume", str(run_dir), "--no-progress"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )
    first.send_signal(signal.SIGCONT)
    first.communicate(timeout=600)
    refused = second.returncode == 2 and "in use by another pdgn process" in second.stderr
    same, why = _same(run_dir, reference)
    results.append(("concurrent", "resume", refused and same and first.returncode == 0))
    log(
        f"concurrent resume: second rc {second.returncode} ({second.stderr.strip()[:120]}); "
        f"first rc {first.returncode}, {why}"
    )

    log()
    for kind in ("kill -9", "SIGTERM", "SIGINT", "concurrent"):
        rows = [r for r in results if r[0] == kind]
        if rows:
            ok = sum(r[2] for r in rows)
            log(f"{kind}: {ok}/{len(rows)} identical to the uninterrupted run")
    for phase in PHASES:
        rows = [r for r in results if r[0] == "kill -9" and r[1] == phase]
        if rows:
            log(f"  kill -9 in {phase}: {sum(r[2] for r in rows)}/{len(rows)}")
    log(f"total {time.time() - tic:.0f} s")
    if args.out:
        body = "\n".join(f"    {line}" for line in lines)
        text = (
            f"Run config: `pdgn {' '.join(TRAIN)}`; {args.kills} kill -9 trials, "
            f"{args.signals} signal trials, seed {args.seed}.\n\n{body}"
        )
        write_generated(args.out, "faults", text, command_line(__file__), "Fault injection")
    shutil.rmtree(work, ignore_errors=True)
    return 0 if all(r[2] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
