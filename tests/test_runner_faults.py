"""The run directory under faults (docs/run-format.md, "Guarantees"): signals, a second process,
torn and corrupt files, a full disk, NaN evaluations, failed runs inside an experiment.

Every CLI run here is the spread smoke preset with two seeds, the config tests/test_cli.py uses,
so one compiled program serves them all."""

import errno
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import orbax.checkpoint as ocp
import pytest
from test_cli import SMOKE, corrupt, one_line_error

from pdgn_jax.cli import main
from pdgn_jax.config import resolve
from pdgn_jax.driver import rundir, runner
from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.driver.chunk_metrics import first_failure
from pdgn_jax.driver.progress import Eta, format_eta
from pdgn_jax.driver.rundir import LOCK_NAME, AppendLog, hold, read_jsonl, write_atomic
from pdgn_jax.driver.runner import _Signals, prepare_run_dir, run_training
from pdgn_jax.learner.trainer import Trainer


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted smoke run: what every faulted run must end up identical to."""
    out = tmp_path_factory.mktemp("reference") / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    return (out / "metrics.jsonl").read_text()


def resume(out) -> int:
    return main(["train", "--resume", str(out), "--no-progress"])


def leftovers(out: Path) -> list[Path]:
    """Temporary files of interrupted writes, ours or orbax's."""
    return [p for p in out.rglob("*") if ".tmp-" in p.name or "orbax-checkpoint-tmp" in p.name]


# SIGNALS


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_second_signal_aborts_and_leaves_a_valid_summary(
    capsys, monkeypatch, tmp_path, signum, code
):
    real = Trainer.train_chunk

    def chunk_then_two_signals(self, state, n):
        out = real(self, state, n)
        for _ in range(2):
            os.kill(os.getpid(), signum)
            time.sleep(0.05)  # the handler runs here
        return out

    monkeypatch.setattr(Trainer, "train_chunk", chunk_then_two_signals)
    out = tmp_path / "run"
    handler = signal.getsignal(signum)
    assert main([*SMOKE, "--out", str(out)]) == code
    assert signal.getsignal(signum) is handler  # the run's handlers are gone after it
    assert "aborted without saving" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "aborted" and not summary["complete"]
    assert summary["signal"] == signal.Signals(signum).name
    assert not leftovers(out)
    monkeypatch.undo()
    assert resume(out) == 0  # and the run goes on from what it had


def test_signals_after_the_last_chunk_started_leave_a_finished_run(capsys, monkeypatch, tmp_path):
    """A signal during the last chunk stops nothing (every episode gets done): the run is
    finished, exit 0, the signal noted in its summary. Two more while the run closes its
    checkpoints cannot abort what is left (before, the first made it "interrupted", exit 130,
    and the second escaped with no summary)."""
    real_chunk, real_close = Trainer.train_chunk, Checkpoints.close
    calls = []

    def signal_in_the_last_chunk(self, state, n):
        calls.append(n)
        if len(calls) == 2:  # smoke: 6 episodes in chunks of 3
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
        return real_chunk(self, state, n)

    def two_signals_then_close(self):
        for _ in range(2):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
        real_close(self)

    monkeypatch.setattr(Trainer, "train_chunk", signal_in_the_last_chunk)
    monkeypatch.setattr(Checkpoints, "close", two_signals_then_close)
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["complete"], summary
    assert summary["signal"] == "SIGTERM"  # recorded: an experiment stops on it
    assert "aborted" not in capsys.readouterr().err


def test_a_signal_in_a_run_s_last_chunk_stops_the_experiment_after_it(
    capsys, monkeypatch, tmp_path
):
    """The run it lands in finished (the test above: its summary notes the signal); the
    experiment starts no other run and exits as the signal says; the rerun skips the finished
    one and does the rest. The runs are stood in for (no compile): what is tested is the loop."""
    trained = []

    def finished_with_a_late_signal(config, seeds, run_dir, **kwargs):
        trained.append(config.algo)
        summary = {
            **dict(env=config.env, algo=config.algo, preset=config.preset, seeds=list(seeds)),
            **dict(episodes_total=config.episodes, episodes_done=config.episodes),
            **dict(complete=True, status="finished", final_eval_episode=config.episodes - 1),
            "final_test_reward": [0.0] * len(seeds),
        }
        if len(trained) == 1:
            summary["signal"] = "SIGTERM"  # what run_training notes (the test above)
        write_atomic(run_dir / "summary.json", json.dumps(summary))
        return summary

    monkeypatch.setattr(runner, "run_training", finished_with_a_late_signal)
    out = tmp_path / "exp"
    argv = [
        *("experiment", "--preset", "smoke", "--seeds", "2", "--no-progress", "--no-report"),
        *("--out", str(out), "--algos", "random", "still"),
    ]
    assert main(argv) == 143
    assert trained == ["random"] and not (out / "still").exists()
    assert "experiment interrupted; rerun" in capsys.readouterr().out
    assert main(argv) == 0
    assert trained == ["random", "still"]
    assert "random: already finished" in capsys.readouterr().out


def test_the_signal_notice_does_not_reenter_stdout(capfd, monkeypatch):
    """The handler may land inside a print; printing again there raises RuntimeError
    ("reentrant call") from the BufferedWriter. It writes to fd 2 directly instead."""

    class Busy:
        def write(self, text):
            raise RuntimeError("reentrant call inside <_io.BufferedWriter name='<stdout>'>")

        flush = write

    with _Signals() as signals:
        monkeypatch.setattr(sys, "stdout", Busy())
        monkeypatch.setattr(sys, "stderr", Busy())
        signals._handle(signal.SIGINT, None)
        monkeypatch.undo()
    assert signals.received == "SIGINT"
    assert "pdgn: SIGINT: finishing the current chunk" in capfd.readouterr().err


# ONE PROCESS PER RUN DIRECTORY


def test_a_live_run_directory_is_refused_and_a_dead_owners_lock_taken_over(capsys, tmp_path):
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    before = (out / "metrics.jsonl").read_text()
    # a live owner: the lock held through another open file, with the owner's pid in it
    fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.pwrite(fd, b"4242 elsewhere\n", 0)
    capsys.readouterr()
    try:
        one_line_error(capsys, ["train", "--resume", str(out)], "in use by another pdgn process")
        line = one_line_error(
            capsys, [*SMOKE, "--out", str(tmp_path / "run")], "(pid 4242 elsewhere"
        )
        assert str(out / LOCK_NAME) in line
        assert (out / "metrics.jsonl").read_text() == before
    finally:
        os.close(fd)  # the owner dies: the kernel drops its flock, its pid stays in the file
    assert resume(out) == 0
    assert "took over the lock" in capsys.readouterr().out
    assert (out / LOCK_NAME).read_text() == ""  # a clean exit leaves no pid behind


def test_two_spellings_of_one_directory_are_one_lock(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (tmp_path / "link").symlink_to(run, target_is_directory=True)
    with hold(run, log=lambda *_: None):
        for other in (tmp_path / "link", tmp_path / "run" / ".." / "run"):
            with hold(other, log=lambda *_: None):  # the process's own lock, not another's
                pass


def test_stale_temporaries_of_dead_writers_go_when_the_lock_is_taken(tmp_path):
    """A kill -9 inside write_atomic leaves .FILE.tmp-<pid>; the next owner of the lock removes
    those of dead processes and keeps a live one's (a report may be writing)."""
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        text=True,
        capture_output=True,
        check=True,
    ).stdout.strip()
    run = tmp_path / "run"
    run.mkdir()
    stale = run / f".summary.json.tmp-{dead}"
    live = run / f".report.md.tmp-{os.getppid()}"
    for p in (stale, live):
        p.write_text('{"status": "fini')
    said = []
    with hold(run, log=said.append):
        assert not stale.exists() and live.exists()
    assert len(said) == 1 and str(stale) in said[0]


# TORN AND CORRUPT FILES


# ~10 s: slow suite (default suite budget); test_report_runs.py covers torn lines for the report
@pytest.mark.slow
def test_a_torn_last_line_is_dropped_on_resume_and_timing_rows_too(capsys, tmp_path, reference):
    out = tmp_path / "run"
    config = resolve("spread", "pdgn", "smoke")
    prepare_run_dir(out, config, [0, 1])
    part = run_training(config, [0, 1], out, progress=False, log=lambda *_: None, max_chunks=1)
    assert part["episodes_done"] == 3
    # a kill in the next chunk: its timing row and a whole row written, the next row cut short
    rows = [json.loads(line) for line in reference.splitlines()]
    with open(out / "metrics.jsonl", "a") as f:
        f.write(json.dumps(rows[6]) + "\n" + json.dumps(rows[7])[:25])
    with open(out / "timing.jsonl", "a") as f:
        f.write(json.dumps({"episode": 5, "seconds": 1.0, "episodes_per_s": 3.0}) + "\n")
    capsys.readouterr()
    assert resume(out) == 0
    assert "dropped the torn last line" in capsys.readouterr().out
    assert (out / "metrics.jsonl").read_text() == reference
    assert [r["episode"] for r in read_jsonl(out / "timing.jsonl")[0]] == [2, 5]


def test_a_bad_line_before_the_last_is_corruption(capsys, tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text('{"episode": 0}\n{"episo\n{"episode": 1}\n')
    with pytest.raises(Exception, match="line 2 is not valid JSON: the file is corrupt"):
        read_jsonl(path)
    path.write_text('{"episode": 0}\n{"episode": 1}\n{"epi')
    assert read_jsonl(path) == ([{"episode": 0}, {"episode": 1}], True)


# ~15-30 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_a_corrupt_latest_checkpoint_falls_back_and_orbax_temporaries_go(
    capsys, tmp_path, reference
):
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    corrupt(out / "checkpoints" / "6")
    killed = out / "checkpoints" / "9.orbax-checkpoint-tmp-1700000000"  # a write cut short
    killed.mkdir()
    (killed / "partial").write_bytes(b"\0" * 64)
    capsys.readouterr()
    assert resume(out) == 0
    said = capsys.readouterr().out
    assert "falling back to the checkpoint at episode 3" in said
    assert "a checkpoint write that was cut short" in said and not killed.exists()
    assert (out / "checkpoints-corrupt" / "6").is_dir()  # kept aside, not deleted
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["3", "6"]
    assert (out / "metrics.jsonl").read_text() == reference  # rows past 3 recomputed identically


def test_resume_without_a_checkpoint(capsys, tmp_path):
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    shutil.rmtree(out / "checkpoints")
    before = (out / "metrics.jsonl").read_text()
    capsys.readouterr()
    one_line_error(capsys, ["train", "--resume", str(out)], "has no checkpoint although")
    assert (out / "metrics.jsonl").read_text() == before
    # nothing trained yet (killed while compiling): starting from 0 loses nothing, and says so
    fresh = tmp_path / "fresh"
    prepare_run_dir(fresh, resolve("spread", "pdgn", "smoke"), [0, 1])
    assert resume(fresh) == 0
    assert "has no checkpoint yet" in capsys.readouterr().out


# A FULL DISK


def test_disk_full_during_a_checkpoint_keeps_the_last_good_one(
    capsys, monkeypatch, tmp_path, reference
):
    real = ocp.CheckpointManager.save

    def full_at_episode_6(self, step, *args, **kwargs):
        if step == 6:  # what a full disk leaves: a partial temporary directory, then ENOSPC
            tmp = Path(self.directory) / "6.orbax-checkpoint-tmp-1"
            tmp.mkdir()
            (tmp / "array").write_bytes(b"\0" * 8)
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "array"))
        return real(self, step, *args, **kwargs)

    monkeypatch.setattr(ocp.CheckpointManager, "save", full_at_episode_6)
    out = tmp_path / "run"
    line = one_line_error(capsys, [*SMOKE, "--out", str(out)], "the disk is full")
    assert "keeps its last good checkpoint (episode 3)" in line
    assert not leftovers(out)
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    monkeypatch.undo()  # space freed
    assert resume(out) == 0
    assert (out / "metrics.jsonl").read_text() == reference


def test_a_full_disk_at_the_summary_or_at_open_is_one_line(capsys, monkeypatch, tmp_path):
    real = rundir.write_atomic

    def summary_full(path, text):
        if Path(path).name == "summary.json":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, text)

    monkeypatch.setattr(rundir, "write_atomic", summary_full)
    out = tmp_path / "run"
    line = one_line_error(capsys, [*SMOKE, "--out", str(out)], "the disk is full")
    assert "keeps its last good checkpoint (episode 6)" in line
    assert not (out / "summary.json").exists() and not leftovers(out)
    monkeypatch.undo()
    assert resume(out) == 0  # all trained already: the resume only writes the summary
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"

    def no_inode(path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(runner, "AppendLog", no_inode)
    line = one_line_error(capsys, ["train", "--resume", str(out)], "the disk is full")
    assert "metrics.jsonl" in line


def test_a_failed_append_leaves_whole_rows_only(monkeypatch, tmp_path):
    log = AppendLog(tmp_path / "metrics.jsonl")
    log.append([{"episode": 0}])
    real = os.write

    def half_then_full(fd, data):
        real(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OSError):
        log.append([{"episode": 1}, {"episode": 2}])
    monkeypatch.undo()
    log.close()
    assert (tmp_path / "metrics.jsonl").read_text() == '{"episode": 0}\n'


def test_a_failed_rewrite_keeps_the_old_file(monkeypatch, tmp_path):
    path = tmp_path / "summary.json"
    path.write_text('{"status": "finished"}\n')

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError):
        write_atomic(path, '{"status": "inter')
    assert path.read_text() == '{"status": "finished"}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


# NAN EVALUATIONS, FAILED RUNS IN AN EXPERIMENT


def test_a_nan_evaluation_stops_the_run_like_a_nan_loss():
    config = resolve("spread", "pdgn", "smoke")  # eval_every 3: episodes 2 and 5 evaluate
    nan = np.nan
    metrics = {
        "train_reward": np.zeros((3, 2)),
        "test_reward": np.array([[nan, nan], [nan, nan], [-1.0, -2.0]]),  # NaN: no evaluation
        "critic_loss": np.zeros((3, 2)),
    }
    assert first_failure(metrics, 0, [7, 8], ("critic_loss",), config) is None
    metrics["test_reward"][2, 1] = nan
    assert first_failure(metrics, 0, [7, 8], ("critic_loss",), config) == (2, 8, "test_reward")
    # a fixed controller (no losses) is watched too: evaluation is all it has
    assert first_failure(metrics, 0, [7, 8], (), config) == (2, 8, "test_reward")
    # the first bad episode wins, whichever key it is in (episodes 3..5: 5 evaluates)
    metrics["critic_loss"][1, 0] = np.inf
    assert first_failure(metrics, 3, [7, 8], ("critic_loss",), config) == (4, 7, "critic_loss")


# a whole-program compile of its own: slow suite
@pytest.mark.slow
def test_a_replay_too_small_for_its_episodes_stops_the_run_in_one_line(capsys, tmp_path):
    """60 slots of spread's 25-step episodes hold 3 runs (episodes) from the third episode on:
    a frame ring sized for runs of 60 steps (replay.py) runs out there, and the run stops saying
    which setting to lower rather than train on wrong observations; the chunks before stand.
    Sized for runs of 25, the same run trains on."""
    sets = ["--set", "buffer_size=60", "chunk_episodes=1"]
    out = tmp_path / "run"
    argv = [*SMOKE, "--out", str(out), *sets, "replay_min_run=60"]
    one_line_error(capsys, argv, "smaller replay_min_run")
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["status"], summary["reason"]) == ("failed", "replay-overflow")
    assert "episodes 2-2" in summary["message"] and summary["episodes_done"] == 2
    assert main([*SMOKE, "--out", str(tmp_path / "fits"), *sets, "replay_min_run=25"]) == 0


# ~25 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_a_failed_run_does_not_block_the_experiment(capsys, tmp_path):
    out = tmp_path / "exp"
    argv = [
        *("experiment", "--preset", "smoke", "--seeds", "2", "--no-progress", "--no-report"),
        *("--out", str(out), "--algos", "pdgn", "random", "--set", "lr_critic=1e30"),
        *("max_grad_norm=0", "episodes=12", "lr_schedule=constant", "warmup_episodes=3"),
    ]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "pdgn: failed: non-finite" in captured.out
    assert captured.err.strip().splitlines()[-1].startswith("pdgn: error: 1 run(s) failed: pdgn")
    status = {
        a: json.loads((out / a / "summary.json").read_text())["status"] for a in ("pdgn", "random")
    }
    assert status == {"pdgn": "failed", "random": "finished"}
    assert json.loads((out / "pdgn" / "summary.json").read_text())["reason"] == "non-finite"
    # rerunning skips it (it would fail again the same way) instead of looping on it
    assert main(argv) == 1
    captured = capsys.readouterr().out
    assert "pdgn: failed earlier" in captured and "random: already finished" in captured


def test_a_write_error_inside_an_experiment_is_resumed_by_the_rerun(capsys, monkeypatch, tmp_path):
    """Unlike a divergence, a full disk is not deterministic: free space, rerun, it resumes."""
    real = ocp.CheckpointManager.save

    def full_at_episode_6(self, step, *args, **kwargs):
        if step == 6:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.directory))
        return real(self, step, *args, **kwargs)

    monkeypatch.setattr(ocp.CheckpointManager, "save", full_at_episode_6)
    out = tmp_path / "exp"
    argv = [
        *("experiment", "--preset", "smoke", "--seeds", "2", "--no-progress", "--no-report"),
        *("--out", str(out), "--algos", "pdgn"),
    ]
    one_line_error(capsys, argv, "the disk is full")
    summary = json.loads((out / "pdgn" / "summary.json").read_text())
    assert (summary["status"], summary["reason"]) == ("failed", "write-error")
    monkeypatch.undo()  # space freed
    assert main(argv) == 0
    assert "failed earlier" not in capsys.readouterr().out
    assert json.loads((out / "pdgn" / "summary.json").read_text())["status"] == "finished"


# THE ETA


def test_eta_waits_for_a_learning_chunk_then_prices_each_kind():
    eta = Eta(total=1000, warmup=100)
    eta.add(0, 20, 30.0, compiled=True)  # the compiler's time, not the episodes'
    eta.add(20, 20, 0.2, compiled=False)  # warm-up: 0.01 s per episode
    assert eta.remaining(40) is None and format_eta(None) == "ETA after warm-up"
    eta.add(80, 40, 0.2 + 160.0, compiled=False)  # 20 warm-up + 20 learning at 8 s
    assert eta.remaining(120) == pytest.approx(880 * 8.0)
    assert eta.remaining(50) == pytest.approx(50 * 0.01 + 900 * 8.0)
    assert format_eta(880 * 8.0) == "ETA 1:57:20"
    # resumed past warm-up, the first (compiled) learning chunk is a provisional estimate
    resumed = Eta(total=1000, warmup=100)
    resumed.add(500, 20, 200.0, compiled=True)
    assert resumed.remaining(520) == pytest.approx(480 * 10.0)
    resumed.add(520, 20, 160.0, compiled=False)
    assert resumed.remaining(540) == pytest.approx(460 * 8.0)
    # all of warm-up in the compile chunk: the next chunk's 10 warm-up episodes (1 s each) have
    # no measured rate, so it only bounds the learning cost until a learning-only chunk is timed
    early = Eta(total=100, warmup=30)
    early.add(0, 20, 30.0, compiled=True)
    early.add(20, 20, 10 * 1.0 + 10 * 8.0, compiled=False)
    assert early.remaining(40) == pytest.approx(60 * 9.0)
    early.add(40, 20, 20 * 8.0, compiled=False)
    assert early.remaining(60) == pytest.approx(40 * 8.0)
