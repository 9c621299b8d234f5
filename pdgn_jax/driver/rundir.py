"""A run directory's files (docs/run-format.md) and what keeps them valid under kills, full
disks and a second process ("Guarantees" there): atomic rewrites, appends that leave no partial
row, a reader that drops a torn last line, and the lock that admits one process per directory.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
from collections.abc import Sequence
from pathlib import Path

from pdgn_jax.config import TrainConfig
from pdgn_jax.driver.distributed import primary
from pdgn_jax.errors import UserError
from pdgn_jax.report.files import read_jsonl, read_rows  # noqa: F401  (the run directory's readers)

LOCK_NAME = "pdgn.lock"
TMP_MARK = ".tmp-"  # write_atomic's sibling of FILE: .FILE.tmp-<pid>


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _temporary(path: Path, pid: int) -> Path:
    return path.with_name(f".{path.name}{TMP_MARK}{pid}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _remove_stale_temporaries(directory: Path, log) -> None:
    """The siblings write_atomic left when a kill -9 cut it short. Called under the lock, so no
    other run writes here; only a dead process's are removed (a live one may be, e.g., a
    report writing into this directory without the lock)."""
    for tmp in sorted(directory.glob(f".*{TMP_MARK}*")):
        pid = tmp.name.rpartition(TMP_MARK)[2]
        if not pid.isdigit() or int(pid) == os.getpid() or _pid_alive(int(pid)):
            continue
        with contextlib.suppress(OSError):
            tmp.unlink()
            log(f"pdgn: removed {tmp}, a write cut short by a kill")


def write_atomic(path: Path, text: str) -> None:
    """Replace `path` by `text` so that a reader (or a kill) sees the old file or the new one,
    never a truncated one: write a sibling, fsync it, rename it over, fsync the directory.
    In a multi-process run only process 0 writes (distributed.py); the others do nothing."""
    if not primary():
        return
    path = Path(path)
    tmp = _temporary(path, os.getpid())
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            _write_all(fd, text.encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class AppendLog:
    """A JSON-lines file appended a chunk of rows at a time. A failed write (a full disk) is cut
    back to the last whole row, so the file never ends in a partial row it would then keep."""

    def __init__(self, path: Path):
        self.path = Path(path)
        # a multi-process run's other processes append nothing (only process 0 writes)
        self.fd = (
            os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644) if primary() else None
        )

    def append(self, rows: list[dict]) -> None:
        if not rows or self.fd is None:
            return
        end = os.fstat(self.fd).st_size
        try:
            _write_all(self.fd, "".join(json.dumps(r) + "\n" for r in rows).encode())
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, end)
            raise

    def sync(self) -> None:
        if self.fd is not None:
            os.fsync(self.fd)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)


def disk_error(e: OSError, what: str) -> UserError:
    """A failed write as one line: which file, why, and what was kept."""
    reason = "the disk is full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else e.strerror
    where = f" ({e.filename})" if e.filename else ""
    return UserError(f"cannot write{where}: {reason or e}; {what}")


# Locks this process holds, by run directory: train takes one before writing config.json and
# run_training takes it again; flock would refuse the second open file of the same process.
_held: dict[Path, list] = {}


@contextlib.contextmanager
def hold(run_dir: Path, log=print):
    """Hold `run_dir`'s lock (DIR/pdgn.lock, an flock the kernel releases when the owner dies,
    even by kill -9); a live owner -> UserError naming its pid. In a multi-process run process
    0 holds it for all (the others write nothing)."""
    if not primary():
        yield
        return
    # resolved: two spellings of one directory (a symlink, "..") are one lock
    key = Path(run_dir).resolve()
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    path = key / LOCK_NAME
    try:
        key.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise disk_error(e, f"cannot use {run_dir} as a run directory") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise UserError(
            f"{run_dir} is in use by another pdgn process (pid {owner}, per {path}); "
            "wait for it to finish or stop it first"
        ) from None
    # an owner that exits cleanly empties the file; a pid left in it died without doing so
    stale = os.pread(fd, 200, 0).decode(errors="replace").strip()
    if stale:
        log(
            f"pdgn: took over the lock of {run_dir} left by pid {stale}, which is no longer running"
        )
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
    _held[key] = [fd, 1]
    _remove_stale_temporaries(key, log)
    try:
        yield
    finally:
        del _held[key]
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)


def summarise(
    run_dir: Path,
    config: TrainConfig,
    seeds,
    status: str,
    message: str = "",
    signal_name=None,
    reason: str | None = None,
) -> dict:
    """summary.json (written atomically) from what metrics.jsonl holds. `reason` says why a
    failed run failed: "non-finite" (deterministic: it would fail again), "replay-overflow"
    (replay_min_run too large for its episodes) or "write-error" (free space and resume)."""
    rows = read_rows(run_dir / "metrics.jsonl")
    done = 1 + max((r["episode"] for r in rows), default=-1)
    finals, successes, final_episode = [], [], None
    for seed in seeds:
        evals = [r for r in rows if r["seed"] == seed and r["test_reward"] is not None]
        finals.append(evals[-1]["test_reward"] if evals else None)
        successes.append(evals[-1].get("test_success") if evals else None)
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
    if any(v is not None for v in successes):  # an env that reports success (Goal: P(goal))
        summary["final_test_success"] = successes
    if message:
        summary["message"] = message
    if reason:
        summary["reason"] = reason
    if signal_name:
        summary["signal"] = signal_name
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def prepare_run_dir(run_dir: Path, config: TrainConfig, seeds: Sequence[int]) -> None:
    """A new run directory with its config.json; never overwrites an existing run. Process 0's
    work in a multi-process run (a refusal there stops the others at their first collective)."""
    if not primary():
        return
    run_dir = Path(run_dir)
    with hold(run_dir):
        if (run_dir / "config.json").exists():
            raise UserError(
                f"{run_dir} already holds a run; continue it with --resume {run_dir} or choose "
                "another --out"
            )
        payload = {**config.to_json(), "seeds": list(seeds)}
        try:
            write_atomic(run_dir / "config.json", json.dumps(payload, indent=2) + "\n")
        except OSError as e:
            raise disk_error(e, "no run was started") from None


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


def first_checkpoint_episode(config: TrainConfig) -> int:
    """The episode of a run's first checkpoint: the end of the first chunk that reaches
    ckpt_every (or the end of the run). Rows at or past it mean a checkpoint was saved."""
    chunk = config.chunk_episodes
    return min(config.episodes, -(-config.ckpt_every // chunk) * chunk)


def restart_without_checkpoint(run_dir: Path, config: TrainConfig, rows: list[dict], log):
    """--resume found no checkpoint: start from episode 0 only if that loses nothing that a
    checkpoint would have kept (a kill before the first one); otherwise refuse."""
    reached = max((r["episode"] for r in rows), default=-1)
    first = first_checkpoint_episode(config)
    if reached >= first:
        raise UserError(
            f"{run_dir} has no checkpoint although its metrics reach episode {reached} (the first "
            f"checkpoint is saved at episode {first}): its checkpoints were removed; refusing to "
            "start over — delete the directory or choose another --out to train afresh"
        )
    log(
        f"pdgn: {run_dir} has no checkpoint yet (its first is at episode {first}); starting "
        f"from episode 0" + (f", recomputing its {reached + 1} episodes" if rows else "")
    )
