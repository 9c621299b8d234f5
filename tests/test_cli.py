"""`pdgn train` from the command line: bad input gives one line and a non-zero exit, never a
traceback, and never loses what is already written."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import pytest

from pdgn_jax.cli import main
from pdgn_jax.config import TrainConfig
from pdgn_jax.driver import runner

SMOKE = ["train", "--preset", "smoke", "--seeds", "2", "--no-progress"]


def one_line_error(capsys, argv, needle, expect=2):
    """Run the CLI; it must exit `expect` with one `pdgn: error:` line on stderr holding
    `needle`. argparse exits by SystemExit: its code is checked the same way."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == expect, (code, err)
    assert len(err) == 1 and err[0].startswith("pdgn: error:"), err
    assert needle in err[0], err[0]
    return err[0]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "--algo", "ppo"], "unknown algo 'ppo'; valid: pdgn, pdgn-r"),
        (["train", "--env", "gridworld"], "unknown env 'gridworld'; valid: engagement"),
        (["train", "--preset", "huge"], "unknown preset 'huge' for spread; valid: paper"),
        (["train", "--set", "episodes"], "malformed --set 'episodes'; expected key=value"),
        (["train", "--set", "episodes=many"], "episodes='many' has type str, expected int"),
        (["train", "--set", "learning_rate=1"], "unknown train override(s) learning_rate"),
        (["train", "--set", "env.num_agents=2.5"], "num_agents=2.5 has type float"),
        (["train", "--set", "env.radius=1"], "unknown spread env override(s) radius"),
        (["train", "--set", "gamma=1.5"], "need 0 < gamma < 1"),
        (["train", "--resume", "/nonexistent/run"], "run directory /nonexistent/run does not"),
        (["train", "--resume", "/x", "--seeds", "2"], "drop --seeds (to change them"),
        (["train", "--resume", "/x", "--first-seed", "0"], "drop --first-seed"),
        (["train", "--resume", "/x", "--set", "episodes=9"], "drop --set"),
        (["train", "--resume", "/x", "--env", "probe"], "drop --env"),
        (["train", "--seeds", "0"], "--seeds 0: need at least one seed"),
        (["train", "--bogus"], "unrecognized arguments: --bogus"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_bad_input_is_one_line(capsys, argv, needle):
    one_line_error(capsys, argv, needle)


def test_argparse_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--bogus"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unrecognized arguments: --bogus" in err[0]


def test_train_resume_and_refuse_to_overwrite(capsys, tmp_path):
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    files = {p.name for p in out.iterdir()}
    assert {"config.json", "metrics.jsonl", "summary.json", "timing.jsonl", "checkpoints"} <= files
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "pdgn" and config["seeds"] == [0, 1] and config["episodes"] == 6
    rows = (out / "metrics.jsonl").read_text().splitlines()
    assert len(rows) == 6 * 2
    row = json.loads(rows[-1])
    assert set(row) == {
        "episode",
        "seed",
        "train_reward",
        "test_reward",
        "test_success",
        "epsilon",
        "critic_loss",
        "actor_loss",
        "trr_loss",
    }
    assert "seconds" not in (out / "metrics.jsonl").read_text()  # wall-clock goes elsewhere
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and len(summary["final_test_reward"]) == 2
    before = (out / "metrics.jsonl").read_text()
    capsys.readouterr()
    one_line_error(capsys, [*SMOKE, "--out", str(out)], "already holds a run")
    assert (out / "metrics.jsonl").read_text() == before
    # a finished run resumed is a no-op that keeps every row
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0
    assert (out / "metrics.jsonl").read_text() == before


def test_a_run_records_its_backend_and_seed_axis_and_logs_the_x64_warning(
    capsys, monkeypatch, tmp_path
):
    """The start line and every timing.jsonl row name the backend the chunks ran on and the
    seed axis "auto" became there (devices.placement); devices.x64_warning's line, when it has
    one (a GPU under x64), is logged."""
    monkeypatch.setattr(runner, "x64_warning", lambda: "pdgn: warning: float64 on a GPU")
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    backend = jax.default_backend()
    axis = TrainConfig().seed_axis_for(backend)  # map on this CPU
    assert (
        f"; {backend}, seed_axis {axis} (auto), 1 {backend} device(s), 2 lane(s) each -> {out}"
        in printed
    )
    assert "pdgn: warning: float64 on a GPU" in printed
    rows = [json.loads(r) for r in (out / "timing.jsonl").read_text().splitlines()]
    assert rows and all(r["backend"] == backend and r["seed_axis"] == axis for r in rows)
    assert json.loads((out / "config.json").read_text())["seed_axis"] == "auto"


def corrupt(checkpoint: Path) -> None:
    for f in checkpoint.rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and "METADATA" not in f.name:
            f.write_bytes(b"garbage")


def test_corrupt_checkpoints_are_reported_and_nothing_is_lost(capsys, tmp_path):
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out)]) == 0
    for checkpoint in (out / "checkpoints").iterdir():  # every one: nothing to fall back to
        corrupt(checkpoint)
    before = (out / "metrics.jsonl").read_text()
    capsys.readouterr()
    one_line_error(capsys, ["train", "--resume", str(out)], "is corrupt or does not match")
    assert (out / "metrics.jsonl").read_text() == before
    assert (out / "config.json").exists()
    assert not (out / "checkpoints-corrupt").exists()  # nothing moved when none can be read


# ~15-30 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_nan_stops_the_run_and_keeps_the_last_good_checkpoint(capsys, tmp_path):
    out = tmp_path / "run"
    # an absurd critic step size blows the critic up within a few updates after warm-up
    argv = [
        *SMOKE,
        "--out",
        str(out),
        "--set",
        "lr_critic=1e30",
        "max_grad_norm=0",
        "episodes=12",
        "lr_schedule=constant",
        "warmup_episodes=3",
    ]
    line = one_line_error(capsys, argv, "non-finite")
    assert "keeps its last good checkpoint" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and not summary["complete"]
    saved = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    rows = [json.loads(r) for r in (out / "metrics.jsonl").read_text().splitlines()]
    bad = int(line.split("at episode ")[1].split()[0])
    # the checkpoint after the clean warm-up chunk survives; none of the diverged state
    assert saved == [3] and "(episode 3)" in line and bad >= 3
    # the rows before the bad episode, all of them, and none at or after it
    assert sorted({r["episode"] for r in rows}) == list(range(bad))
    for r in rows:
        for key in ("train_reward", "test_reward", "critic_loss", "actor_loss", "trr_loss"):
            assert r[key] is None or (isinstance(r[key], float) and math.isfinite(r[key])), r


# ~15 s subprocess run: slow suite; test_runner_faults.py keeps the signal logic in the default one
@pytest.mark.slow
def test_sigterm_saves_a_checkpoint_and_exits_cleanly(tmp_path):
    """A real SIGTERM (a scheduler's notice) to the real entry point: it behaves like Ctrl-C
    (tests/test_runner_faults.py sends SIGINT in-process) and exits 128 + 15."""
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "pdgn_jax",
        "train",
        "--env",
        "probe",
        "--preset",
        "smoke",
        "--seeds",
        "1",
        "--no-progress",
        "--out",
        str(out),
        "--set",
        "episodes=3000",
        "chunk_episodes=3",
        "ckpt_every=3000",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    timing = out / "timing.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and (not timing.exists() or timing.stat().st_size == 0):
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    saved = [int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()]
    assert saved == [summary["episodes_done"]] and 0 < summary["episodes_done"] < 3000
    assert "resume with --resume" in stdout


def test_python_m_entry_point_has_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "pdgn_jax", "train", "--algo", "nope"],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "pdgn: error: unknown algo 'nope'; valid: pdgn, pdgn-r, pdqn, dqn, os-scripted, random, "
        "still, nearest-landmark, bester-pdqn, bester-mpdqn"
    ]


def test_envs_lists_sizes_and_the_numbers_a_kind_takes(capsys):
    assert main(["envs", "goal"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("goal: 1 agent, obs_dim 17, kinds kick_to (2 numbers), shoot_goal")
    assert main(["envs", "spread"]) == 0
    assert "agents, obs_dim" in capsys.readouterr().out.splitlines()[0]


@pytest.mark.parametrize("command", ["train", "experiment", "sweep"])
def test_the_help_names_every_algorithm_env_and_preset(command, capsys):
    """The lists come from the config and the experiments, not from a string typed once (the
    help of `train` once lacked the Bester agents)."""
    import envs_jax
    from experiments import spread
    from pdgn_jax.config import ALGOS

    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for name in envs_jax.names():
        assert name in text, name
    if command != "experiment":  # experiment runs its table's algorithms
        for algo in ALGOS:
            assert algo in text, algo
    if command != "sweep":
        for preset in spread.PRESETS:
            assert preset in text, preset
