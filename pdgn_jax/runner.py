"""The Python driver of a training run: compiled chunks in, files out (docs/run-format.md).

Between compiled chunks it writes metrics, shows progress, saves checkpoints and watches for
Ctrl-C (which waits for the chunk in flight, saves and exits cleanly) and for NaN losses (which
stop the run and keep the last good checkpoint). Nothing here runs inside the training program.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Sequence
from pathlib import Path

import jax
import numpy as np

from pdgn_jax.checkpoint import Checkpoints
from pdgn_jax.config import TrainConfig
from pdgn_jax.errors import TrainingFailed, UserError
from pdgn_jax.trainer import METRIC_KEYS, Trainer


def applicable_losses(config: TrainConfig) -> tuple[str, ...]:
    """The losses an algorithm has; the others are written as null."""
    if not config.learns:
        return ()
    if config.algo == "dqn":
        return ("critic_loss",)
    # P-DQN has no attention; P-DGN-R has attention but no TRR term (λ = 0): no TRR loss either
    if config.relation_kernels == 0 or config.trr_weight == 0.0:
        return ("critic_loss", "actor_loss")
    return ("critic_loss", "actor_loss", "trr_loss")


class _Interrupt:
    """Ctrl-C sets a flag checked between chunks; a second Ctrl-C aborts at once."""

    def __init__(self):
        self.requested = False

    def __enter__(self):
        self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "\npdgn: Ctrl-C: finishing the current chunk, then saving a checkpoint "
            "(Ctrl-C again to abort without saving)",
            flush=True,
        )

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self.previous)
        return False


def _rows(
    metrics: dict, first_episode: int, seeds: Sequence[int], losses: tuple[str, ...], warmup: int
) -> list[dict]:
    """Chunk metrics f[E, S] -> one dict per episode per seed; NaN and inapplicable -> None."""
    arrays = {k: np.asarray(v) for k, v in metrics.items()}
    rows = []
    for e in range(arrays["train_reward"].shape[0]):
        episode = first_episode + e
        for s, seed in enumerate(seeds):
            row = {"episode": episode, "seed": int(seed)}
            for key in METRIC_KEYS:
                value = float(arrays[key][e, s])
                inapplicable = key.endswith("_loss") and (key not in losses or episode < warmup)
                # float32 carries 7 significant digits; more would be noise in the file
                row[key] = None if inapplicable or math.isnan(value) else float(f"{value:.7g}")
            rows.append(row)
    return rows


def _first_failure(metrics: dict, first_episode: int, seeds, losses, warmup: int):
    """(episode, seed, key) of the first non-finite loss or reward, or None."""
    # a fixed controller (no losses) has no training episodes: nothing to watch
    for key in ("train_reward", *losses) if losses else ():
        values = np.asarray(metrics[key])
        rows = np.arange(values.shape[0]) + first_episode
        live = rows >= warmup if key.endswith("_loss") else np.ones_like(rows, bool)
        bad = ~np.isfinite(values) & live[:, None]
        if bad.any():
            e, s = np.argwhere(bad)[0]
            return int(rows[e]), int(seeds[s]), key
    return None


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return [json.loads(line) for line in f if line.strip()]


def summarise(run_dir: Path, config: TrainConfig, seeds, status: str, message: str = "") -> dict:
    """summary.json from what metrics.jsonl holds."""
    rows = read_rows(run_dir / "metrics.jsonl")
    done = 1 + max((r["episode"] for r in rows), default=-1)
    finals, final_episode = [], None
    for seed in seeds:
        evals = [r for r in rows if r["seed"] == seed and r["test_reward"] is not None]
        finals.append(evals[-1]["test_reward"] if evals else None)
        if evals:
            final_episode = evals[-1]["episode"]
    summary = {
        "env": config.env,
        "algo": config.algo,
        "preset": config.preset,
        "seeds": list(seeds),
        "episodes_total": config.episodes,
        "episodes_done": done,
        "complete": done >= config.episodes and status == "finished",
        "status": status,
        "final_eval_episode": final_episode,
        "final_test_reward": finals,
    }
    if message:
        summary["message"] = message
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _progress(config: TrainConfig, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=config.episodes,
        initial=initial,
        unit="ep",
        desc=f"{config.env}/{config.algo}",
        disable=not enabled,
        dynamic_ncols=True,
    )


def prepare_run_dir(run_dir: Path, config: TrainConfig, seeds: Sequence[int]) -> None:
    """A new run directory with its config.json; never overwrites an existing run."""
    if (run_dir / "config.json").exists():
        raise UserError(
            f"{run_dir} already holds a run; continue it with --resume {run_dir} or choose "
            "another --out"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    payload = {**config.to_json(), "seeds": list(seeds)}
    (run_dir / "config.json").write_text(json.dumps(payload, indent=2) + "\n")


def load_run_config(run_dir: Path) -> tuple[TrainConfig, list[int]]:
    if not run_dir.is_dir():
        raise UserError(f"run directory {run_dir} does not exist")
    path = run_dir / "config.json"
    try:
        payload = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{run_dir} is not a run directory (no config.json)") from None
    except json.JSONDecodeError as e:
        raise UserError(f"{path} is not valid JSON ({e.msg} at line {e.lineno})") from None
    seeds = payload.pop("seeds", None)
    if not isinstance(seeds, list) or not seeds:
        raise UserError(f"{path} has no list of seeds")
    return TrainConfig.from_json(payload), [int(s) for s in seeds]


def run_training(
    config: TrainConfig,
    seeds: Sequence[int],
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    log=print,
    max_chunks: int | None = None,
) -> dict:
    """Train `config` for every seed (vmapped) into `run_dir`; returns the summary.

    `max_chunks` stops after that many compiled chunks as Ctrl-C would (checkpoint, status
    "interrupted"), e.g. for time-sliced jobs; `--resume` continues such a run."""
    run_dir = Path(run_dir)
    trainer = Trainer(config)
    seeds = list(seeds)
    mib = trainer.buffer_bytes_per_seed() / 2**20
    log(
        f"pdgn: {config.env}/{config.algo} ({config.preset}), seeds {seeds}, "
        f"{config.episodes} episodes; replay {mib:.0f} MiB per seed -> {run_dir}"
    )
    state = trainer.init(seeds)
    checkpoints = Checkpoints(run_dir, config.ckpt_keep)
    metrics_path = run_dir / "metrics.jsonl"
    if resume and checkpoints.latest() is not None:
        state = checkpoints.restore(state)
        log(f"pdgn: resumed from the checkpoint at episode {int(state.episode)}")
    start = int(state.episode)
    # Rows past the checkpoint are recomputed identically; drop them so none is duplicated.
    kept = [r for r in read_rows(metrics_path) if r["episode"] < start]
    metrics_path.write_text("".join(json.dumps(r) + "\n" for r in kept))

    losses = applicable_losses(config)
    episode, status, message = start, "finished", ""
    bar = _progress(config, start, progress)
    with (
        _Interrupt() as interrupt,
        metrics_path.open("a") as metrics_file,
        (run_dir / "timing.jsonl").open("a") as timing_file,
    ):
        first_chunk, chunks = True, 0
        while episode < config.episodes:
            n = min(config.chunk_episodes, config.episodes - episode)
            tic = time.perf_counter()
            state, metrics = trainer.train_chunk(state, n)
            metrics = jax.device_get(metrics)
            seconds = time.perf_counter() - tic
            failure = _first_failure(metrics, episode, seeds, losses, config.warmup_episodes)
            rows = _rows(metrics, episode, seeds, losses, config.warmup_episodes)
            if failure:
                bad_episode, bad_seed, key = failure
                rows = [r for r in rows if r["episode"] < bad_episode]
            metrics_file.writelines(json.dumps(r) + "\n" for r in rows)
            metrics_file.flush()
            if failure:
                last = checkpoints.latest()
                status = "failed"
                message = (
                    f"non-finite {key} at episode {bad_episode} (seed {bad_seed}); the run stopped"
                    f" and keeps its last good checkpoint "
                    + (f"(episode {last})" if last is not None else "(none was saved yet)")
                )
                break
            timing = {
                "episode": episode + n - 1,
                "seconds": seconds,
                "episodes_per_s": n / seconds,
                "compile": first_chunk,
            }
            timing_file.write(json.dumps(timing) + "\n")
            timing_file.flush()
            first_chunk = False
            previous, episode = episode, episode + n
            chunks += 1
            if max_chunks is not None and chunks >= max_chunks and episode < config.episodes:
                interrupt.requested = True
            bar.update(n)
            bar.set_postfix_str(_postfix(metrics, n / seconds), refresh=False)
            crossed = episode // config.ckpt_every > previous // config.ckpt_every
            if crossed or episode >= config.episodes or interrupt.requested:
                checkpoints.save(episode, state)
            if interrupt.requested:
                status = "interrupted"
                message = f"interrupted at episode {episode}; resume with --resume {run_dir}"
                break
    bar.close()
    checkpoints.close()
    summary = summarise(run_dir, config, seeds, status, message)
    if status == "failed":
        raise TrainingFailed(message)
    if status == "interrupted":
        log(f"pdgn: {message}")
    return summary


def _postfix(metrics: dict, episodes_per_s: float) -> str:
    last_train = np.asarray(metrics["train_reward"])[-1]
    train = f"{float(np.mean(last_train)):.2f}" if np.all(np.isfinite(last_train)) else "-"
    tests = np.asarray(metrics["test_reward"])
    finite = [row for row in tests if np.all(np.isfinite(row))]
    test = f"{float(np.mean(finite[-1])):.2f}" if finite else "-"
    eps = float(np.asarray(metrics["epsilon"])[-1, 0])
    return f"{episodes_per_s:.2f} ep/s, train {train}, test {test}, ε {eps:.3f}"
