"""The update in PyTorch eager beside ours (`benchmarks/torch_update.py`, run as a subprocess):
the check that both compute the same step, and a timed round."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np

from pdgn_jax.learner.replay import sample
from pdgn_jax.learner.trainer import RunnerState, Trainer

TORCH_SCRIPT = Path(__file__).resolve().parent / "torch_update.py"


def pick(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


# TORCH
def torch_available() -> bool:
    try:
        import importlib.util

        return importlib.util.find_spec("torch") is not None
    except ValueError:
        return False


def torch_check(trainer: Trainer, state: RunnerState, tmp: Path) -> dict | None:
    """One deterministic update (policy mean, fresh optimisers) in JAX and in torch_update.py from
    the same parameters and batch -> max relative differences of losses and updated kernels."""
    config = dataclasses.replace(trainer.config, actor_loss_sample=False)
    agent = Trainer(config, trainer.env).agent
    seed = pick(state.seeds, 0)
    agent_state = agent.init(jax.random.PRNGKey(1))
    batch = sample(seed.buffer, jax.random.PRNGKey(2), config.batch_size)
    arrays = {f"batch/{k}": np.asarray(v) for k, v in vars(batch).items()}
    for net in ("actor", "critic", "actor_target", "critic_target"):
        for path, leaf in jax.tree_util.tree_flatten_with_path(getattr(agent_state, net))[0]:
            names = [p.key for p in path][1:]  # drop "params"
            arrays["/".join([net, *names])] = np.asarray(leaf)
    file = tmp / "torch_check.npz"
    np.savez(file, **arrays)
    new_state, losses = jax.jit(agent.update)(agent_state, batch, jax.random.PRNGKey(3))
    cmd = [sys.executable, str(TORCH_SCRIPT), "--check", str(file)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    file.unlink()
    if out.returncode != 0:
        print(out.stderr[-2000:], file=sys.stderr)
        return None
    ref = json.loads(out.stdout.strip().splitlines()[-1])
    loss_diff = max(
        abs(ref["losses"][k] - float(losses[k])) / max(abs(float(losses[k])), 1e-12)
        for k in ref["losses"]
    )
    kernel_diff = 0.0
    for name, value in ref["kernels"].items():
        net, *path = name.split("/")
        ours = getattr(new_state, net)["params"]
        for p in path:
            ours = ours[p]
        ours, theirs = np.asarray(ours), np.asarray(value, np.float32)
        kernel_diff = max(kernel_diff, float(np.max(np.abs(ours - theirs)) / np.max(np.abs(ours))))
    return {"losses": loss_diff, "kernels": kernel_diff, "values": ref["losses"]}


def torch_round(steps: int) -> dict | None:
    cmd = [
        sys.executable,
        str(TORCH_SCRIPT),
        "--steps",
        str(steps),
        "--threads",
        str(os.cpu_count()),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        print(out.stderr[-2000:], file=sys.stderr)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])
