"""Draw docs/render/goal.png: one Robot Soccer Goal episode of a scripted open-loop policy.

    .venv/bin/python benchmarks/goal_still.py [--out docs/render/goal.png] [--seed 0] [--t 3]

The policy is fixtures/pamdp/README.md's `kick5-8-12-shoot0` (kick-to x = 5, 8, 12, then shoot
at the goal centre), default noise; the first episode from PRNGKey(seed + i), i = 0, 1, …, that
scores is drawn at decision state `--t` (default 3: the shot about to be taken). Each env step
is a whole macro-action, so the trails join the states at the decisions, not every sub-step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs_jax
from envs_jax import HybridAction, render

POLICY = [(0, [5.0, 0.0, 0.0, 0.0]), (0, [8.0, 0.0, 0.0, 0.0]), (0, [12.0, 0.0, 0.0, 0.0])]
POLICY += [(1, [0.0, 0.0, 0.0, 0.0])]


def record(env, key) -> tuple[render.Episode, bool]:
    """Play POLICY from env.reset(key) until the episode ends; numpy states s_0 … s_T."""
    step = jax.jit(env.step)
    _, state = env.reset(key)
    states, kinds, params, rewards, substeps = [state], [], [], [], []
    for t, (kind, param) in enumerate(POLICY):
        action = HybridAction(jnp.array([kind]), jnp.array([param], jnp.float32))
        _, state, reward, done, info = step(jax.random.fold_in(key, t), state, action)
        states.append(state)
        kinds.append([kind])
        params.append(np.asarray(env.clip_params(action)[1]))
        rewards.append(float(reward[0]))
        substeps.append(int(info["substeps"]))
        if done:
            break
    fields = {name: np.stack([np.asarray(getattr(s, name)) for s in states]) for name in
              ("player_pos", "player_orientation", "keeper_pos", "keeper_orientation",
               "ball_pos", "ball_vel", "time")}  # fmt: skip
    t = len(rewards)
    episode = render.Episode(
        env="goal",
        config=env.config,
        states=fields,
        neighbors=np.zeros((t + 1, 1, 0), int),
        neighbor_mask=np.zeros((t + 1, 1, 0), bool),
        reward=np.asarray(rewards),
        steps={
            "kind": np.asarray(kinds),
            "param": np.stack(params),
            "substeps": np.asarray(substeps),
        },
        label="goal · scripted kick-to 5, 8, 12 then shoot at y = 0 (fixtures/pamdp policy)",
    )
    return episode, rewards[-1] == env.config.goal_reward


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/render/goal.png"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--t", type=int, default=3)
    args = parser.parse_args()
    env = envs_jax.make("goal")
    for i in range(100):
        episode, scored = record(env, jax.random.PRNGKey(args.seed + i))
        if scored and episode.num_steps > args.t:
            break
    render.save_still(episode, args.out, t=args.t)
    print(f"goal still: key {args.seed + i}, return {episode.reward.sum():.2f} -> {args.out}")


if __name__ == "__main__":
    main()
