"""A trained agent, played back: restore one seed's agent from a run's checkpoint and record the
trainer's greedy evaluation episode of it, state by state (used by `pdgn render` and
benchmarks/policy_kinds.py)."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp

from envs_jax import HybridAction
from pdgn_jax.errors import UserError


def restore_agent(run_dir: Path, trainer, seeds: list[int], seed: int):
    """(agent state of `seed`, checkpoint episode) from the run's latest checkpoint, reading only
    the agents (not the replay buffers)."""
    from pdgn_jax.driver.checkpoint import Checkpoints

    if not (run_dir / "checkpoints").is_dir():
        raise UserError(f"{run_dir} has no checkpoints (train it first, or wait for one)")
    checkpoints = Checkpoints(run_dir, trainer.config.ckpt_keep)
    try:
        like = jax.eval_shape(lambda: trainer.init(seeds))
        agents, episode = checkpoints.restore_agents(like)
    finally:
        checkpoints.close()
    index = seeds.index(seed)
    return jax.tree.map(lambda x: x[index], agents), episode


def record_rollout(trainer, agent_state, key):
    """The trainer's greedy evaluation episode (`Trainer.rollout`, no ε), recording every state.

    -> dict of arrays with a leading [max_steps] axis: state (s_t), next_state (s_{t+1}),
    neighbors/neighbor_mask (the graph acted on) and next_*, kind, param (clipped; of the chosen
    kind where each kind has one number, else all P), reward (mean over agents), done, valid
    (the steps before a termination, as the trainer counts them in the episode reward; mission
    rally steps included), and the env's fire outcome where it reports one; episode_reward is
    the rollout's own (a scalar)."""
    traj, _, episode_reward, extra = trainer.rollout(agent_state, key, 0.0, True, record=True)
    env = trainer.env
    # one number per kind: the chosen kind's own (f[T, N]); otherwise every column (f[T, N, P])
    clip = env.clip_action if env.param_dim == env.num_kinds else env.clip_params
    kind, param = jax.vmap(lambda k, p: clip(HybridAction(kind=k, param=p)))(traj.kind, traj.param)
    info = extra["info"]
    out = {
        "state": extra["state"],
        "next_state": extra["next_state"],
        "neighbors": traj.neighbors,
        "neighbor_mask": traj.neighbor_mask,
        "next_neighbors": info["neighbors"],
        "next_neighbor_mask": info["neighbor_mask"],
        "kind": kind,
        "param": param,
        "reward": jnp.mean(extra["reward"], axis=-1),  # the env's (not × reward_scale)
        "done": extra["done"],
        "valid": extra["alive"],
        "episode_reward": episode_reward,
    }
    if "fire_outcome" in info:
        out["fire_outcome"] = info["fire_outcome"]
    return out
