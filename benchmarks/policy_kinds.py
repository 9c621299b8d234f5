"""What the trained greedy policies of an experiment do: kind shares and parameters per seed.

    .venv/bin/python benchmarks/policy_kinds.py runs/spread-quick [--episodes 100]

For every learning run under the experiment directory and every seed, restores the latest
checkpoint's agent and plays `--episodes` greedy evaluation episodes (the trainer's own
evaluation rollout: greedy kind, mean parameters, no ε; keys PRNGKey(0 … episodes−1)). Prints
the episode reward (mean over agents, mean over episodes), the share of episodes that ended
before the time limit (engagement: every target destroyed), the share of agent-steps (those
before a termination) spent in each kind, and the mean clipped parameter of the most used
kind. Rewards and shares count only the steps before a termination (`Trainer.rollout`'s).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from pdgn_jax.driver.rollout import record_rollout, restore_agent
from pdgn_jax.driver.runner import load_run_config
from pdgn_jax.learner.trainer import Trainer


def describe(run_dir: Path, episodes: int) -> list[str]:
    config, seeds = load_run_config(run_dir)
    trainer = Trainer(config)
    names = trainer.env.kind_names

    @jax.jit
    def play(agent, keys):
        rec = jax.vmap(lambda k: record_rollout(trainer, agent, k))(keys)
        return rec["kind"], rec["param"], rec["episode_reward"], rec["valid"]  # valid [E, T]

    lines = []
    for seed in seeds:
        agent, ckpt = restore_agent(run_dir, trainer, seeds, seed)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(episodes))
        kind, param, reward, valid = jax.device_get(play(agent, keys))
        steps = np.broadcast_to(np.asarray(valid)[..., None], kind.shape)  # per agent-step
        kind, param = np.asarray(kind)[steps], np.asarray(param)[steps]
        share = np.bincount(kind, minlength=len(names)) / kind.size
        top = int(np.argmax(share))
        top_param = _param_of(param, kind, top)
        shares = ", ".join(f"{n} {s:.0%}" for n, s in zip(names, share) if s >= 0.005)
        lines.append(
            f"| {config.algo} | {seed} | {ckpt} | {np.mean(reward):.2f} | "
            f"{np.mean(~np.asarray(valid)[:, -1]):.0%} | {shares} | "
            f"{names[top]}: {top_param:.2f} |"
        )
    return lines


def _param_of(param: np.ndarray, kind: np.ndarray, k: int) -> float:
    """Mean clipped parameter over the agent-steps that chose kind k (param: the chosen kind's)."""
    return float(np.mean(param[kind == k])) if np.any(kind == k) else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", type=Path, help="an experiment directory (pdgn experiment)")
    parser.add_argument("--episodes", type=int, default=100, help="greedy episodes per seed")
    args = parser.parse_args()
    runs = sorted(p.parent for p in args.experiment.glob("*/config.json"))
    print(f"greedy policies of {args.experiment}, {args.episodes} evaluation episodes per seed\n")
    print(
        "| algo | seed | checkpoint | episode reward | ended early | kind shares (agent-steps) "
        "| top kind: mean param |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for run_dir in runs:
        config, _ = load_run_config(run_dir)
        if config.learns:
            print("\n".join(describe(run_dir, args.episodes)))


if __name__ == "__main__":
    main()
