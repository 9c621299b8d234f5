"""Run by tests/test_devices.py in a fresh process (the forced device count is read when JAX
starts): small training runs into OUT/<i>/, one per RUN = DEVICES or DEVICES:RESUME_DEVICES
(cut after one chunk, then resumed on RESUME_DEVICES), each with its last checkpoint's arrays
in OUT/<i>/final.npz. Runs in one process share their compiled chunks."""

from __future__ import annotations

import argparse
import os
import sys
from functools import partial

parser = argparse.ArgumentParser()
parser.add_argument("out")
parser.add_argument("runs", nargs="+", metavar="RUN")
parser.add_argument("--host-devices", type=int, required=True)
parser.add_argument("--seeds", type=int, default=4)
parser.add_argument("--algo", default="pdgn")
args = parser.parse_args()
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.host_devices}"
)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from pdgn_jax.config import resolve  # noqa: E402
from pdgn_jax.driver.checkpoint import Checkpoints  # noqa: E402
from pdgn_jax.driver.rundir import prepare_run_dir  # noqa: E402
from pdgn_jax.driver.runner import run_training  # noqa: E402
from pdgn_jax.learner.trainer import Trainer  # noqa: E402

assert len(jax.devices()) == args.host_devices, jax.devices()
# two chunks of 3 episodes (2 warm-up, then updates), a checkpoint after each
config = resolve("spread", args.algo, "smoke", {"ckpt_every": 3})
seeds = list(range(args.seeds))
quiet = dict(progress=False, log=lambda *_: None)
for i, run in enumerate(args.runs):
    devices, _, resume_devices = run.partition(":")
    run_dir = os.path.join(args.out, str(i))
    prepare_run_dir(run_dir, config, seeds)
    if resume_devices:
        run_training(config, seeds, run_dir, devices=devices, max_chunks=1, **quiet)
        run_training(config, seeds, run_dir, resume=True, devices=resume_devices, **quiet)
    else:
        run_training(config, seeds, run_dir, devices=devices, **quiet)
    # the checkpoint holds the lanes as laid out last, padding included (devices.py)
    last = int(resume_devices or devices)
    padded = seeds + seeds[-1:] * (-len(seeds) % last)
    ckpt = Checkpoints(run_dir, 3)
    state = ckpt.restore(Trainer(config).init(padded))
    ckpt.close()
    real = partial(jax.tree.map, lambda x: x[: len(seeds)])
    state = state.replace(seeds=real(state.seeds), hparams=real(state.hparams))
    arrays = {
        jax.tree_util.keystr(p): np.asarray(x)
        for p, x in jax.tree_util.tree_leaves_with_path(state)
    }
    np.savez(os.path.join(run_dir, "final.npz"), **arrays)
sys.exit(0)
