"""Reference policies on the modified simple spread, for reading the reward scale of Table 5.

    .venv/bin/python benchmarks/spread_reference.py [--episodes 2000] [--set num_agents=1 ...]

Prints the mean ± std episode reward (mean over agents of the undiscounted return, the paper's
"episode reward") of: standing still (no_action), uniform random hybrid actions, and a hand-written
controller that pushes every agent towards its nearest landmark (a proportional push on the axis
with the larger error, velocity-damped). None of them learns; they bracket what a learned policy
should reach on the paper's config (env defaults).
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

import envs_jax
from envs_jax.spread_scripted import nearest_landmark_action, still_action
from pdgn_jax.config import parse_sets


def policies(env):
    return {
        "stand still (no_action)": lambda state, key: still_action(env, state),
        "uniform random": lambda state, key: env.sample_action(key),
        "nearest-landmark controller": lambda state, key: nearest_landmark_action(env, state),
    }


def episode_reward(env, policy, key):
    _, state = env.reset(key)

    def step(carry, k):
        state, total = carry
        _, state, reward, _, _ = env.step(k, state, policy(state, k))
        return (state, total + reward), None

    init = (state, jnp.zeros(env.num_agents))
    (_, total), _ = jax.lax.scan(step, init, jax.random.split(key, env.max_steps))
    return jnp.mean(total)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument(
        "--set", nargs="+", default=[], metavar="KEY=VALUE", help="env settings (num_agents=1)"
    )
    args = parser.parse_args()
    _, sets = parse_sets([f"env.{kv}" for kv in args.set])  # the CLI's parsing of values
    env = envs_jax.make("spread", **sets)
    keys = jax.random.split(jax.random.PRNGKey(0), args.episodes)
    print(f"spread ({' '.join(args.set) or 'paper config'}), {args.episodes} episodes each")
    for name, policy in policies(env).items():
        rewards = jax.jit(jax.vmap(lambda k, p=policy: episode_reward(env, p, k)))(keys)
        print(f"  {name:28s} {float(rewards.mean()):8.2f} ± {float(rewards.std()):.2f}")


if __name__ == "__main__":
    main()
