"""Two processes on localhost, each with 2 forced CPU devices, joined by `--coordinator`
(jax.distributed over gloo), train exactly what one process with 4 devices trains: the same
metrics.jsonl byte for byte and the same checkpointed arrays; only process 0 writes the run's
files. Slow: each process compiles the chunk once per device."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
TRAIN = ["-m", "pdgn_jax", "train", "--env", "spread", "--preset", "smoke", "--seeds", "4"]
TRAIN += ["--set", "ckpt_every=3", "--no-progress"]


def _env(devices: int) -> dict:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    return {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": flags.strip()}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _final_arrays(run_dir: Path) -> dict:
    code = (
        "import sys, jax, numpy as np\n"
        "from pdgn_jax.driver.checkpoint import Checkpoints\n"
        "from pdgn_jax.driver.runner import load_run_config\n"
        "from pdgn_jax.learner.trainer import Trainer\n"
        "config, seeds = load_run_config(__import__('pathlib').Path(sys.argv[1]))\n"
        "c = Checkpoints(sys.argv[1], 3); s = c.restore(Trainer(config).init(seeds)); c.close()\n"
        "np.savez(sys.argv[2], **{jax.tree_util.keystr(p): np.asarray(x)\n"
        "         for p, x in jax.tree_util.tree_leaves_with_path(s)})\n"
    )
    out = run_dir.with_suffix(".npz")
    done = subprocess.run(
        [sys.executable, "-c", code, str(run_dir), str(out)],
        env=_env(1),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return dict(np.load(out))


@pytest.mark.slow
def test_two_processes_of_two_devices_train_as_one_process_of_four(tmp_path):
    single = tmp_path / "single"
    one = subprocess.run(
        [sys.executable, *TRAIN, "--devices", "4", "--out", str(single)],
        env=_env(4),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert one.returncode == 0, one.stderr[-2000:]

    multi = tmp_path / "multi"
    port = _free_port()
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                *TRAIN,
                "--out",
                str(multi),
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
            ],
            env=_env(2),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outputs = [p.communicate(timeout=900) for p in procs]
    for p, (_, err) in zip(procs, outputs):
        assert p.returncode == 0, err[-3000:]
    assert "4 cpu device(s) over 2 processes" in outputs[0][0] + outputs[0][1]
    # process 1 says nothing (process 0 speaks for the run); gloo logs its connections itself
    assert [line for line in outputs[1][0].splitlines() if line.startswith("pdgn")] == []

    assert (single / "metrics.jsonl").read_bytes() == (multi / "metrics.jsonl").read_bytes()
    summary = json.loads((multi / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["seeds"] == [0, 1, 2, 3]
    a, b = _final_arrays(single), _final_arrays(multi)
    assert a.keys() == b.keys() and len(a) > 50
    differ = [k for k in a if not np.array_equal(a[k], b[k])]
    assert not differ, f"{len(differ)} arrays differ, e.g. {differ[:3]}"


def test_partial_process_flags_are_refused_in_one_line():
    done = subprocess.run(
        [sys.executable, *TRAIN, "--coordinator", "127.0.0.1:1234", "--out", "unused"],
        env=_env(1),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "pdgn: error: --coordinator, --num-processes and --process-id go together; missing "
        "--num-processes --process-id"
    ]
