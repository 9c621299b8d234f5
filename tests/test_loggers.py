"""`--log tensorboard wandb` (pdgn_jax/driver/loggers.py): a real run's rows, read back from the
event files with the libraries' own readers (TensorBoard's EventAccumulator; W&B's record protobuf),
equal metrics.jsonl's, seed by seed; and a resumed run's streams hold each episode once."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from pdgn_jax.cli import main
from pdgn_jax.config import resolve
from pdgn_jax.driver.rundir import prepare_run_dir, read_rows
from pdgn_jax.driver.runner import run_training
from pdgn_jax.learner.trainer import METRIC_KEYS

pytest.importorskip("tensorboardX")
pytest.importorskip("tensorboard")
pytest.importorskip("wandb")

# a smoke run of the probe (2 seeds, 6 episodes): the cheapest P-DGN chunk to compile
SMOKE = ["train", "--env", "probe", "--preset", "smoke", "--seeds", "2", "--no-progress"]


def tensorboard_scalars(logdir: Path) -> dict[str, dict[int, float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(logdir))
    events.Reload()
    return {tag: {e.step: e.value for e in events.Scalars(tag)} for tag in events.Tags()["scalars"]}


def wandb_history(run_file: Path) -> list[dict]:
    """The history rows of an offline W&B run file: its records are protobufs
    (wandb.proto.wandb_internal_pb2.Record) in LevelDB's log format, after a 7-byte header."""
    from wandb.proto import wandb_internal_pb2

    data = run_file.read_bytes()
    assert data[:4] == b":W&B"
    records, pending, pos, block = [], b"", 7, 32768
    while pos + 7 <= len(data):
        if block - pos % block < 7:  # a block's tail too short for a header is padding
            pos += block - pos % block
            continue
        _crc, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
        if kind == 0:  # zero padding
            continue
        pending += chunk
        if kind in (1, 4):  # FULL or LAST
            records.append(pending)
            pending = b""
    rows = []
    for raw in records:
        record = wandb_internal_pb2.Record()
        record.ParseFromString(raw)
        if record.WhichOneof("record_type") == "history":
            items = record.history.item
            rows.append({i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in items})
    return rows


def by_seed(rows: list[dict], seed: int) -> dict[str, dict[int, float]]:
    out: dict[str, dict[int, float]] = {}
    for row in rows:
        if row["seed"] == seed:
            for key in METRIC_KEYS:
                if row[key] is not None:
                    out.setdefault(key, {})[row["episode"]] = row[key]
    return out


# ~45 s (W&B offline start-up): slow suite; test_a_resumed_run_logs_each_episode_once keeps
# the loggers in the default one
@pytest.mark.slow
def test_tensorboard_and_wandb_get_every_row_of_every_seed(tmp_path, monkeypatch):
    monkeypatch.delenv("WANDB_MODE", raising=False)  # offline is the default
    out = tmp_path / "run"
    assert main([*SMOKE, "--out", str(out), "--log", "tensorboard", "wandb"]) == 0
    rows = read_rows(out / "metrics.jsonl")
    ids = json.loads((out / "wandb_ids.json").read_text())
    for seed in (0, 1):
        want = by_seed(rows, seed)
        assert {"train_reward", "test_reward", "critic_loss", "trr_loss"} <= set(want)
        tb = tensorboard_scalars(out / "tensorboard" / f"seed-{seed}")
        assert tb.keys() == want.keys()
        for key, values in want.items():
            assert tb[key] == pytest.approx(values, rel=1e-6), key  # float32 events
        (run_file,) = (out / "wandb").glob(f"offline-run-*-{ids[str(seed)]}/run-*.wandb")
        history = wandb_history(run_file)
        assert [h["episode"] for h in history] == list(range(6))
        got: dict[str, dict[int, float]] = {}
        for h in history:
            for key in METRIC_KEYS:
                if key in h:
                    got.setdefault(key, {})[h["episode"]] = h[key]
        assert got == want


def test_a_resumed_run_logs_each_episode_once(tmp_path, monkeypatch):
    """Cut after its first chunk (checkpoint at episode 3), with stray TensorBoard events at
    episodes 3-4 (what a kill after logging, before the checkpoint, leaves), then resumed: each
    stream holds episodes 0-5 once, with metrics.jsonl's values. Every event file opens in the
    same second (tensorboardX names a file by it), as a quick resume's do."""
    from types import SimpleNamespace

    from tensorboardX import SummaryWriter, event_file_writer

    monkeypatch.setattr(event_file_writer, "time", SimpleNamespace(time=lambda: 1766000000.5))

    config = resolve("probe", "pdgn", "smoke")
    out = tmp_path / "run"
    prepare_run_dir(out, config, [0, 1])
    quiet = dict(progress=False, log=lambda *_: None, log_to=("tensorboard", "wandb"))
    run_training(config, [0, 1], out, max_chunks=1, **quiet)
    stray = SummaryWriter(logdir=str(out / "tensorboard" / "seed-1"))
    for episode in (3, 4):
        stray.add_scalar("train_reward", 999.0, global_step=episode)
    stray.close()
    run_training(config, [0, 1], out, resume=True, **quiet)
    rows = read_rows(out / "metrics.jsonl")
    want = by_seed(rows, 1)["train_reward"]
    assert sorted(want) == list(range(6))
    assert tensorboard_scalars(out / "tensorboard" / "seed-1")["train_reward"] == pytest.approx(
        want, rel=1e-6
    )
    run_id = json.loads((out / "wandb_ids.json").read_text())["1"]
    files = sorted((out / "wandb").glob(f"offline-run-*-{run_id}/run-*.wandb"))
    episodes = [h["episode"] for f in files for h in wandb_history(f)]
    assert len(files) == 2 and episodes == list(range(6))  # the same W&B run, resumed by id


def test_without_the_library_the_flag_is_one_line(tmp_path, monkeypatch, capsys):
    import builtins

    real = builtins.__import__

    def no_wandb(name, *args, **kwargs):
        if name == "wandb":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_wandb)
    assert main([*SMOKE, "--out", str(tmp_path / "run"), "--log", "wandb"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pdgn: error: --log wandb needs wandb: pip install") and "\n" not in err
