"""Experiment loggers beside metrics.jsonl: `--log tensorboard` and `--log wandb` (both off by
default, each behind its extra: `pip install 'pdgn-jax[tensorboard]'` / `'pdgn-jax[wandb]'`).

Each writes the rows metrics.jsonl gets, as they are appended, one stream per seed: a
TensorBoard event directory `RUN/tensorboard/seed-<s>/` (tensorboardX), or one Weights & Biases
run per seed, grouped by the run directory's name, offline unless `WANDB_MODE` says otherwise
(`RUN/wandb/`; `wandb sync RUN/wandb/offline-run-*` uploads them). A value is logged under its
metrics.jsonl key at step = the episode; null values (no evaluation, no loss) are not logged.
metrics.jsonl stays the record: a logger is a view of it, and a run resumed from its checkpoint
sends the rows past the checkpoint again (TensorBoard purges its own past them; W&B runs are
resumed by id, `RUN/wandb_ids.json`, and keep the last value of a step).
Only process 0 of a multi-process run logs, as it alone writes the run directory.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from pdgn_jax.errors import UserError

KINDS = ("tensorboard", "wandb")
_EXTRA = {"tensorboard": ("tensorboardX", "tensorboard"), "wandb": ("wandb", "wandb")}


def _import(kind: str):
    module, extra = _EXTRA[kind]
    try:
        return __import__(module)
    except ImportError:
        raise UserError(
            f"--log {kind} needs {module}: pip install 'pdgn-jax[{extra}]' or {module}"
        ) from None


def _values(row: dict, keys) -> dict[str, float]:
    return {k: row[k] for k in keys if row.get(k) is not None}


class TensorBoardLog:
    def __init__(self, run_dir: Path, seeds, config, start: int, keys):
        tensorboardx = _import("tensorboard")
        self.keys = keys
        # purge_step: events of a resumed run's earlier life at or past `start` are dropped.
        # The event file is named by the second it opens in: the suffix keeps a life that starts
        # in the same second as an earlier one from overwriting its file, and sorts after it.
        self.writers = {
            seed: tensorboardx.SummaryWriter(
                logdir=str(Path(run_dir) / "tensorboard" / f"seed-{seed}"),
                purge_step=start if start > 0 else None,
                flush_secs=30,
                filename_suffix=f".episode-{start:09d}",
            )
            for seed in seeds
        }

    def write(self, rows: list[dict]) -> None:
        for row in rows:
            writer = self.writers[row["seed"]]
            for key, value in _values(row, self.keys).items():
                writer.add_scalar(key, value, global_step=row["episode"])

    def close(self) -> None:
        for writer in self.writers.values():
            writer.close()


class WandbLog:
    IDS = "wandb_ids.json"

    def __init__(self, run_dir: Path, seeds, config, start: int, keys):
        wandb = _import("wandb")
        self.keys = keys
        run_dir = Path(run_dir)
        ids_path = run_dir / self.IDS
        ids = json.loads(ids_path.read_text()) if ids_path.exists() else {}
        mode = os.environ.get("WANDB_MODE", "offline")
        (run_dir / "wandb").mkdir(exist_ok=True)
        self.runs = {}
        for seed in seeds:
            run = wandb.init(
                project=os.environ.get("WANDB_PROJECT", "pdgn-jax"),
                group=run_dir.name,
                name=f"{run_dir.name}-seed-{seed}",
                id=ids.get(str(seed)),
                resume="allow" if str(seed) in ids else None,
                dir=str(run_dir),
                config={**config.to_json(), "seed": seed},
                mode=mode,
                reinit="create_new",
                settings=wandb.Settings(silent=True, console="off"),
            )
            run.define_metric("episode")
            run.define_metric("*", step_metric="episode")
            ids[str(seed)] = run.id
            self.runs[seed] = run
        from pdgn_jax.driver.rundir import write_atomic

        write_atomic(ids_path, json.dumps(ids, indent=2) + "\n")

    def write(self, rows: list[dict]) -> None:
        for row in rows:
            values = _values(row, self.keys)
            self.runs[row["seed"]].log({"episode": row["episode"], **values})

    def close(self) -> None:
        for run in self.runs.values():
            run.finish()


def open_loggers(kinds, run_dir: Path, seeds, config, start: int, keys) -> list:
    """The loggers `--log` names (none by default), opened for a run starting at `start`."""
    classes = {"tensorboard": TensorBoardLog, "wandb": WandbLog}
    return [classes[kind](run_dir, seeds, config, start, keys) for kind in dict.fromkeys(kinds)]
