"""A compiled chunk's metrics as the driver reads them, in Python between chunks: the rows
metrics.jsonl gets, the first non-finite value (which stops a run, or one sweep lane), the
record of failed lanes (lane_failures.json) and the progress bar's text."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.trainer import METRIC_KEYS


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


def chunk_rows(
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


def first_failure(metrics: dict, first_episode: int, seeds, losses, config: TrainConfig):
    """(episode, seed, key) of the first non-finite loss, reward or evaluation, or None."""
    watched = [*losses, "test_reward"]
    # a fixed controller (no losses) has no training episodes: only its evaluations are watched
    if losses:
        watched.insert(0, "train_reward")
    first = None
    for key in watched:
        values = np.asarray(metrics[key])
        rows = np.arange(values.shape[0]) + first_episode
        if key.endswith("_loss"):
            live = rows >= config.warmup_episodes
        elif key == "test_reward":
            # NaN is how the trainer says "no evaluation this episode"; the same test as its own
            live = ((rows + 1) % config.eval_every == 0) | (rows == config.episodes - 1)
        else:
            live = np.ones_like(rows, bool)
        live = live[:, None]
        if key.endswith("_loss") and "gradient_steps" in metrics:
            # an episode without gradient steps has NaN losses by design (the "step" schedule
            # before its replay holds warmup_transitions)
            live = live & (np.asarray(metrics["gradient_steps"]) > 0)
        bad = ~np.isfinite(values) & live
        if bad.any():
            e, s = np.argwhere(bad)[0]
            if first is None or rows[e] < first[0]:
                first = (int(rows[e]), int(seeds[s]), key)
    return first


LANE_FAILURES = "lane_failures.json"


def read_lane_failures(run_dir: Path) -> dict[int, dict]:
    """{lane id: {"episode", "key"}} of a sweep program's lanes that turned non-finite."""
    path = Path(run_dir) / LANE_FAILURES
    if not path.exists():
        return {}
    return {int(k): v for k, v in json.loads(path.read_text()).items()}


def bar_text(metrics: dict, episodes_per_s: float, learned_before: bool = True) -> str:
    """The bar's text after a chunk. The last evaluation is marked "(untrained)" when no
    gradient step came before it (this chunk's `gradient_steps` up to it, and `learned_before`:
    some step in an earlier chunk): a warm-up evaluation is the initial policy's, often below
    random, and says nothing about learning."""
    last_train = np.asarray(metrics["train_reward"])[-1]
    train = f"{float(np.mean(last_train)):.2f}" if np.all(np.isfinite(last_train)) else "-"
    tests = np.asarray(metrics["test_reward"])
    finite = [e for e, row in enumerate(tests) if np.all(np.isfinite(row))]
    test = "-"
    if finite:
        e = finite[-1]
        test = f"{float(np.mean(tests[e])):.2f}"
        steps = np.asarray(metrics.get("gradient_steps", np.ones_like(tests)))
        if not learned_before and not np.any(steps[: e + 1] > 0):
            test += " (untrained)"
    eps = float(np.asarray(metrics["epsilon"])[-1, 0])
    return f"{episodes_per_s:.2f} ep/s, train {train}, test {test}, ε {eps:.3f}"
