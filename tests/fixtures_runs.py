"""Synthetic run directories in the format of docs/run-format.md, with answers known in advance.

Each seed's test curve rises linearly to a chosen final value, so the report's "final = last
evaluation" must find exactly `finals`; train rewards are a deterministic wiggle around the test
curve. Knobs let a test break one thing at a time (no summary, interrupted, short metrics, …).
"""

from __future__ import annotations

import json
import math
from pathlib import Path


def eval_episodes(episodes: int, eval_every: int) -> list[int]:
    """The evaluation episodes of docs/run-format.md: every eval_every-th, and the last."""
    eps = [e for e in range(episodes) if e % eval_every == eval_every - 1]
    return eps if eps and eps[-1] == episodes - 1 else [*eps, episodes - 1]


def write_run(
    path: Path,
    algo: str,
    finals: list[float],
    *,
    seeds: list[int] | None = None,
    env: str = "spread",
    env_overrides: dict | None = None,
    preset: str = "quick",
    episodes: int = 20,
    eval_every: int = 5,
    episodes_done: int | None = None,
    evals: dict[int, list[float]] | None = None,
    summary: bool = True,
    status: str = "finished",
    extra_config: dict | None = None,
    metric: str = "test_reward",
) -> Path:
    """Write one run; `evals[seed]` overrides the test rewards at the evaluation episodes. With
    another `metric` (e.g. test_success) the evaluations go to that column and test_reward gets
    other numbers (100 × them), so a report reading the wrong column is caught."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    seeds = list(range(len(finals))) if seeds is None else seeds
    done = episodes if episodes_done is None else episodes_done
    config = {
        "env": env,
        "env_overrides": env_overrides or {},
        "algo": algo,
        "preset": preset,
        "seeds": seeds,
        "episodes": episodes,
        "eval_every": eval_every,
        "gamma": 0.9,
        **(extra_config or {}),
    }
    (path / "config.json").write_text(json.dumps(config))
    all_evals = eval_episodes(episodes, eval_every)
    evals = evals or {
        s: [f - 10 + 10 * (j + 1) / len(all_evals) for j in range(len(all_evals))]
        for s, f in zip(seeds, finals)
    }
    lines = []
    for e in range(done):
        for i, s in enumerate(seeds):
            test = evals[s][all_evals.index(e)] if e in all_evals else None
            trend = finals[i] - 10 + 10 * e / episodes
            lines.append(
                {
                    "episode": e,
                    "seed": s,
                    "train_reward": trend - 3 + 2 * math.sin(e + 7 * i),
                    "test_reward": test,
                    **(
                        {metric: test, "test_reward": None if test is None else 100 * test}
                        if metric != "test_reward"
                        else {}
                    ),
                    "epsilon": max(0.1, 1 - 0.01 * e),
                    "critic_loss": None,
                    "actor_loss": None,
                    "trr_loss": None,
                }
            )
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    if summary:
        last = [e for e in all_evals if e < done]
        info = {
            "env": env,
            "algo": algo,
            "preset": preset,
            "seeds": seeds,
            "episodes_total": episodes,
            "episodes_done": done,
            "complete": done == episodes and status == "finished",
            "status": status,
            "final_eval_episode": last[-1] if last else None,
            "final_test_reward": [evals[s][len(last) - 1] for s in seeds] if last else None,
        }
        (path / "summary.json").write_text(json.dumps(info))
    return path
