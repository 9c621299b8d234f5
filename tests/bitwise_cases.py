"""Short training runs whose numbers were recorded before the replay stored each observation once
(commit 55c6185, `python tests/bitwise_cases.py --record FILE` with that tree on PYTHONPATH):
tests/test_replay_bitwise.py trains them again and asks for the same bits.

Each case is small but has what the replay must get right: buffers that wrap several times,
episodes that terminate mid-scan (Countdown: 1-4 of 6 steps), mission rallies (steps that are
not stored inside an episode), both update schedules, float64 observations under x64.

A case's record: every metric (f32 values), and SHA-256 digests of the agent states (params,
targets, optimiser states, noise), the run keys, and the stored transitions of each seed
(`buffer.data` up to `buffer.size`, as `sample` reads them).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))  # bester_helpers, when run as a script

from bester_helpers import Countdown, bester_config  # noqa: E402
from engagement_helpers import MISSION  # noqa: E402
from pins import machine  # noqa: E402

from pdgn_jax.config import resolve  # noqa: E402
from pdgn_jax.learner.trainer import Trainer  # noqa: E402

TINY = {"episodes": 6, "warmup_episodes": 2, "epoch": 2, "chunk_episodes": 3, "eval_every": 3}


def _countdown(algo, **sets):
    return bester_config(algo, buffer_size=9, episodes=10, chunk_episodes=5, **sets), Countdown()


# name: (x64, build() -> (config, env or None)); built lazily, so that x64 is on while building
CASES = {
    "countdown-mpdqn-step": (False, lambda: _countdown("bester-mpdqn")),
    "countdown-pdqn-episode": (
        False,
        lambda: _countdown("bester-pdqn", update_schedule="episode", warmup_episodes=3, epoch=2),
    ),
    "countdown-mpdqn-step-x64": (True, lambda: _countdown("bester-mpdqn")),
    "spread-pdgn": (False, lambda: (resolve("spread", "pdgn", "smoke", {"buffer_size": 60}), None)),
    "probe2-pdgn-r-x64": (
        True,
        lambda: (
            resolve("probe", "pdgn-r", "smoke", {"n_conv": 1, "buffer_size": 7}, {"max_steps": 2}),
            None,
        ),
    ),
    **{
        f"mission-{algo}": (
            False,
            lambda algo=algo: (
                resolve("engagement", algo, "smoke", {**TINY, "buffer_size": 50}, MISSION),
                None,
            ),
        )
        for algo in ("pdgn", "pdgn-r", "pdqn", "dqn")
    },
    "mission-pdgn-step": (
        False,
        lambda: (
            resolve(
                "engagement",
                "pdgn",
                "smoke",
                {**TINY, "buffer_size": 50, "update_schedule": "step", "warmup_transitions": 8},
                MISSION,
            ),
            None,
        ),
    ),
}


def digest(tree) -> str:
    h = hashlib.sha256()
    for x in jax.tree.leaves(tree):
        x = np.asarray(x)
        h.update(f"{x.dtype}{x.shape}".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


def train(name: str, **sets) -> dict:
    """The record of case `name`, its config with `sets` applied (e.g. replay_min_run)."""
    x64, build = CASES[name]
    with jax.enable_x64(x64):
        config, env = build()
        config = dataclasses.replace(config, **sets)
        trainer = Trainer(config, env)
        state = trainer.init([0, 1])
        chunks = []
        done = 0
        while done < config.episodes:
            n = min(config.chunk_episodes, config.episodes - done)
            state, metrics = trainer.train_chunk(state, n)
            chunks.append(jax.device_get(metrics))
            done += n
        state = jax.device_get(state)
        buffer = state.seeds.buffer
        data = buffer.data
        stored = [
            digest(jax.tree.map(lambda x, s=s: x[s, : int(buffer.size[s])], data)) for s in (0, 1)
        ]
        return {
            "metrics": {
                k: np.concatenate([c[k] for c in chunks]).tolist()
                for k in chunks[0]
                if k != "gradient_steps"
            },
            "agent": digest(state.seeds.agent),
            "key": digest(state.seeds.key),
            "stored": stored,
            "size": np.asarray(buffer.size).tolist(),
            # since the frame ring: it ran out, and reads would be wrong (absent before)
            "overflowed": bool(np.any(getattr(buffer, "overflowed", False))),
        }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path, required=True)
    args = parser.parse_args()
    records = {"machine": machine()}  # where the digests are bits (tests/pins.py)
    for name in CASES:
        print(name, flush=True)
        records[name] = train(name)
    args.record.write_text(json.dumps(records, indent=1) + "\n")
