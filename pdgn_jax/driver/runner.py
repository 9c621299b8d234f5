"""The Python driver of a training run: compiled chunks in, files out (docs/run-format.md).

Between compiled chunks it writes metrics, shows progress, saves checkpoints and watches for
Ctrl-C (which waits for the chunk in flight, saves and exits cleanly) and for NaN losses (which
stop the run and keep the last good checkpoint). Nothing here runs inside the training program.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdgn_jax.config import TrainConfig
from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.driver.chunk_metrics import (
    LANE_FAILURES,
    applicable_losses,
    bar_text,
    chunk_rows,
    first_failure,
    read_lane_failures,
)
from pdgn_jax.driver.devices import Layout, placement, x64_warning
from pdgn_jax.driver.distributed import barrier, primary
from pdgn_jax.driver.progress import Eta, format_eta, progress_bar
from pdgn_jax.driver.rundir import (
    AppendLog,
    disk_error,
    hold,
    load_run_config,
    prepare_run_dir,
    read_jsonl,
    read_rows,
    restart_without_checkpoint,
    summarise,
    write_atomic,
)
from pdgn_jax.errors import Aborted, TrainingFailed, UserError
from pdgn_jax.learner.trainer import METRIC_KEYS, Trainer

# the run directory's files are rundir's; these names are imported from here by commands
__all__ = ["load_run_config", "prepare_run_dir", "read_rows", "run_training", "summarise"]


class _Signals:
    """SIGINT (Ctrl-C) and SIGTERM (a scheduler's notice) set a flag checked between chunks; a
    second one aborts at once (Aborted). Any after that, or any once the chunks are done, are
    ignored while the run closes its files and writes its summary."""

    NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}

    def __init__(self):
        self.received = None  # the name of the first signal
        self.aborting = False

    @property
    def requested(self) -> bool:
        return self.received is not None

    def ignore(self) -> None:
        """From now on a signal changes nothing: what is left is writing the summary."""
        self.aborting = True

    def __enter__(self):
        self.previous = {s: signal.signal(s, self._handle) for s in self.NAMES}
        return self

    def _handle(self, signum, frame):
        if self.aborting:
            return
        if self.requested:
            self.aborting = True
            raise Aborted(128 + signum)
        self.received = self.NAMES[signum]
        # os.write, not print: a signal that lands inside a print would make print reenter
        # sys.stdout's BufferedWriter, which raises RuntimeError
        os.write(
            2,
            f"\npdgn: {self.received}: finishing the current chunk, then saving a checkpoint "
            "(send it again to abort without saving)\n".encode(),
        )

    def __exit__(self, *exc):
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        return False


@dataclass
class _Run:
    """What the chunk loop of one run works with (named, not a long positional list)."""

    trainer: Trainer
    config: TrainConfig
    seeds: list[int]
    run_dir: Path
    signals: _Signals
    max_chunks: int | None
    layout: Layout  # the lanes over devices and processes (devices.py)
    checkpoints: Checkpoints | None = None
    metrics_log: AppendLog | None = None
    timing_log: AppendLog | None = None
    bar: object = None
    # a sweep program (sweep.py): one config per lane; `seeds` are then the lanes' ids and
    # `lane_seeds` their seeds. A lane that turns non-finite stops nothing: its neighbours are
    # other settings, independent of it; its first failure goes to lane_failures.json.
    lane_configs: list[TrainConfig] | None = None
    lane_seeds: list[int] | None = None
    lane_failures: dict[int, dict] | None = None  # lane_failures.json as read at the start
    # {"backend", "seed_axis"} this process runs with (devices.py), in every timing.jsonl row
    placement: dict = field(default_factory=dict)
    # `--log` (loggers.py): the kinds asked for, and the loggers open (process 0 only)
    log_to: tuple[str, ...] = ()
    loggers: list = field(default_factory=list)

    def append_rows(self, rows: list[dict]) -> None:
        """Rows to metrics.jsonl (the record), then to every logger."""
        self.metrics_log.append(rows)
        for logger in self.loggers:
            logger.write(rows)

    def init_state(self):
        if self.lane_configs is None:
            return self.layout.init(self.trainer, self.seeds)
        return self.layout.init(self.trainer, self.lane_seeds, self.lane_configs)

    def last_checkpoint(self) -> int | None:
        return None if self.checkpoints is None else self.checkpoints.latest()

    def kept(self) -> str:
        if self.checkpoints is None:  # the failure came before they were opened
            return "(untouched)"
        last = self.checkpoints.latest()
        return f"(episode {last})" if last is not None else "(none was saved yet)"


def run_training(
    config: TrainConfig,
    seeds: Sequence[int],
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    log=print,
    max_chunks: int | None = None,
    lanes: tuple[list[int], list[TrainConfig]] | None = None,
    devices: str | int | None = None,
    log_to: Sequence[str] = (),
) -> dict:
    """Train `config` for every seed (vmapped) into `run_dir`; returns the summary.

    `lanes` = (seeds, configs), one per lane, trains a sweep program (sweep.py): `seeds` are
    then the lanes' ids (what metrics.jsonl calls "seed"), each lane keys its streams by its own
    seed and takes its traced settings from its config.

    `max_chunks` stops after that many compiled chunks as Ctrl-C would (checkpoint, status
    "interrupted"), e.g. for time-sliced jobs; `--resume` continues such a run. The run holds
    the directory's lock throughout (one process per run directory).

    `devices` (`--devices N|all`, default all) is how many of this process's devices the lanes
    are laid out over (devices.py); the results do not depend on it. `log_to` names the
    experiment loggers (`--log tensorboard wandb`, loggers.py) that get the rows too."""
    run_dir = Path(run_dir)
    layout = Layout.for_run(len(seeds), devices)
    if not primary():  # process 0 speaks and writes for a multi-process run
        log, progress = (lambda *_: None), False
    with hold(run_dir, log), _Signals() as signals, contextlib.closing(layout):
        run = _Run(Trainer(config), config, list(seeds), run_dir, signals, max_chunks, layout)
        run.log_to = tuple(log_to)
        return _run(run, resume, progress, log, lanes)


def _run(run: _Run, resume, progress, log, lanes) -> dict:
    config, seeds, run_dir, signals = run.config, run.seeds, run.run_dir, run.signals
    mib = run.trainer.buffer_bytes_per_seed() / 2**20
    who = f"seeds {seeds}" if lanes is None else f"{len(seeds)} lanes (points × seeds)"
    place = placement(config)
    auto = " (auto)" if config.seed_axis == "auto" else ""
    log(
        f"pdgn: {config.env}/{config.algo} ({config.preset}), {who}, "
        f"{config.episodes} episodes; replay {mib:.0f} MiB per seed; {place['backend']}, "
        f"seed_axis {place['seed_axis']}{auto}, {run.layout.describe()} -> {run_dir}"
    )
    warning = x64_warning()
    if warning:
        log(warning)
    run.placement = place
    if lanes is not None:
        run.lane_seeds, run.lane_configs = list(lanes[0]), list(lanes[1])
        run.lane_failures = read_lane_failures(run_dir)
    # Every way out ends in a summary.json or a one-line error: the files close after the
    # handlers below have written the summary, and a late signal cannot cut either short.
    with contextlib.ExitStack() as files:
        try:
            status, message, reason = _open_and_train(run, resume, progress, log, files)
            barrier("pdgn-chunks-done")  # process 0 has appended every row the summary reads
            signals.ignore()  # the chunks are done: a late signal must not lose the summary
            summary = summarise(
                run_dir,
                config,
                seeds,
                status,
                message,
                # a finished run keeps it too (a signal during its last chunk, which stops
                # nothing): an experiment reads it and starts no other run
                signals.received,
                reason,
            )
        except Aborted:
            last = run.last_checkpoint()
            message = (
                f"aborted by a second {signals.received}; resume with --resume {run_dir} from its "
                + (f"checkpoint at episode {last}" if last is not None else "start (no checkpoint)")
            )
            with contextlib.suppress(OSError, UserError):
                summarise(run_dir, config, seeds, "aborted", message, signals.received)
            raise
        except OSError as e:
            signals.ignore()
            message = disk_error(
                e,
                f"the run stopped and keeps its last good checkpoint {run.kept()}; "
                f"free space and resume with --resume {run_dir}",
            )
            with contextlib.suppress(OSError, UserError):
                summarise(run_dir, config, seeds, "failed", str(message), reason="write-error")
            raise message from None
    if status == "failed":
        raise TrainingFailed(message)
    if status == "interrupted":
        log(f"pdgn: {message}")
    return summary


def _closing(files: contextlib.ExitStack, close) -> None:
    """Close at the end whatever happened; a close that fails loses nothing already written
    (rows are written when appended, fsynced before each checkpoint) and must not hide why the
    run stopped."""

    def quietly():
        with contextlib.suppress(Exception):
            close()

    files.callback(quietly)


def _open_and_train(run: _Run, resume, progress, log, files) -> tuple[str, str, str | None]:
    """Restore (on resume), drop the rows past the checkpoint, train -> (status, message,
    reason). Raises OSError on a failed write, Aborted on a second signal."""
    config, run_dir = run.config, run.run_dir
    state = run.init_state()
    # every process saves its own shards (orbax); process 0 tidies cut-short writes
    run.checkpoints = Checkpoints(run_dir, config.ckpt_keep, log=log if primary() else None)
    _closing(files, run.checkpoints.close)
    metrics_path, timing_path = run_dir / "metrics.jsonl", run_dir / "timing.jsonl"
    rows, torn = read_jsonl(metrics_path)
    if resume and run.checkpoints.latest() is None:
        restart_without_checkpoint(run_dir, config, rows, log)
    elif resume:
        state = run.checkpoints.restore(state)
        log(f"pdgn: resumed from the checkpoint at episode {int(state.episode)}")
    start = int(state.episode)
    if torn:
        log(f"pdgn: dropped the torn last line of {metrics_path} (a write cut short by a kill)")
    # Rows past the checkpoint are recomputed identically; drop them so none is duplicated.
    # timing rows name a chunk's last episode: a chunk that ended before `start` is kept.
    timing = [r for r in read_jsonl(timing_path)[0] if r["episode"] < start]
    write_atomic(metrics_path, "".join(json.dumps(r) + "\n" for r in rows if r["episode"] < start))
    write_atomic(timing_path, "".join(json.dumps(r) + "\n" for r in timing))
    run.metrics_log = AppendLog(metrics_path)
    _closing(files, run.metrics_log.close)
    run.timing_log = AppendLog(timing_path)
    _closing(files, run.timing_log.close)
    run.bar = progress_bar(config.episodes, start, f"{config.env}/{config.algo}", progress)
    _closing(files, run.bar.close)
    if run.log_to and primary():
        from pdgn_jax.driver.loggers import open_loggers

        run.loggers = open_loggers(run.log_to, run_dir, run.seeds, config, start, METRIC_KEYS)
        for logger in run.loggers:
            _closing(files, logger.close)
    return _loop(run, state, start)


def _loop(run: _Run, state, start: int) -> tuple[str, str, str | None]:
    """The chunks from `start` on -> (status, message, reason: why it failed, else None)."""
    config, seeds, signals, checkpoints = run.config, run.seeds, run.signals, run.checkpoints
    losses = applicable_losses(config)
    eta = Eta(config.episodes, config.warmup_episodes)
    episode, first_chunk, chunks, stop = start, True, 0, False
    # a gradient step has been taken (a resumed run past its warm-up episodes has learned)
    learned = start > config.warmup_episodes or not config.learns
    while episode < config.episodes and not signals.requested:
        n = min(config.chunk_episodes, config.episodes - episode)
        tic = time.perf_counter()
        state, metrics = run.layout.train_chunk(run.trainer, state, n)
        metrics = run.layout.gather(metrics)
        seconds = time.perf_counter() - tic
        rows = chunk_rows(metrics, episode, seeds, losses, config.warmup_episodes)
        # a replay out of frames has handed out wrong o′ since (replay.py): stop, keep nothing
        if np.any(run.layout.gather_lanes(state.seeds.buffer.overflowed)):
            return (
                "failed",
                f"the replay ran out of observation frames in episodes {episode}-{episode + n - 1}"
                f" (runs of consecutive stored steps shorter than replay_min_run="
                f"{config.replay_min_run} holds); train again with a smaller replay_min_run",
                "replay-overflow",
            )
        if run.lane_configs is not None:
            _note_lane_failures(run, metrics, episode, losses)
            failure = None
        else:
            failure = first_failure(metrics, episode, seeds, losses, config)
        if failure:
            bad_episode, bad_seed, key = failure
            run.append_rows([r for r in rows if r["episode"] < bad_episode])
            return (
                "failed",
                f"non-finite {key} at episode {bad_episode} (seed {bad_seed}); the run stopped"
                f" and keeps its last good checkpoint {run.kept()}",
                "non-finite",
            )
        run.append_rows(rows)
        run.timing_log.append(
            [
                {
                    "episode": episode + n - 1,
                    "seconds": seconds,
                    "episodes_per_s": n / seconds,
                    "compile": first_chunk,
                    **run.placement,
                }
            ]
        )
        eta.add(episode, n, seconds, first_chunk)
        first_chunk = False
        previous, episode = episode, episode + n
        chunks += 1
        stop = run.max_chunks is not None and chunks >= run.max_chunks
        run.bar.update(n)
        postfix = bar_text(metrics, n / seconds, learned)
        learned = learned or bool(np.any(np.asarray(metrics.get("gradient_steps", 1)) > 0))
        run.bar.set_postfix_str(f"{format_eta(eta.remaining(episode))}, {postfix}", refresh=False)
        crossed = episode // config.ckpt_every > previous // config.ckpt_every
        if crossed or episode >= config.episodes or signals.requested or stop:
            # the rows a checkpoint covers reach the disk before it does
            run.metrics_log.sync()
            checkpoints.save(episode, state)
        if stop:
            break
    # a signal (or the chunk budget) during the last chunk stops nothing: the run is finished
    if episode < config.episodes:
        return (
            "interrupted",
            f"interrupted at episode {episode}; resume with --resume {run.run_dir}",
            None,
        )
    return "finished", "", None


def _note_lane_failures(run: _Run, metrics: dict, first_episode: int, losses) -> None:
    """Record each lane's first non-finite value (lane_failures.json, written atomically);
    rows already hold null there, and the lane trains on with the others."""
    known = run.lane_failures
    new = {}
    for s, lane in enumerate(run.seeds):
        if lane in known:
            continue
        one = {k: np.asarray(v)[:, s : s + 1] for k, v in metrics.items()}
        failure = first_failure(one, first_episode, [lane], losses, run.config)
        if failure:
            new[lane] = {"episode": failure[0], "key": failure[2]}
    if new:
        known.update(new)
        merged = {str(k): v for k, v in sorted(known.items())}
        write_atomic(run.run_dir / LANE_FAILURES, json.dumps(merged, indent=2) + "\n")
