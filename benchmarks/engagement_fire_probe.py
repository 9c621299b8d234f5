"""Can the learners' critic network tell, from engagement's observation, where a shot would hit?

    .venv/bin/python benchmarks/engagement_fire_probe.py [--episodes 200] [--steps 3000]

Supervised, no RL: an MLP of the quick preset's critic widths (128, 128, 64; ReLU; Adam 1e-3,
batch 256) is trained to predict "the controller would fire here" (a shot at the assigned
target's centre hits by the env's own ray test, outside the clearance zone:
benchmarks/engagement_terms.py's "could hit") from one agent's observation, on the agent-steps
of `--episodes` episodes of the scripted controller on the quick preset's engagement (steps
before the end), and tested on as many fresh episodes. Rows: the observation's frame, the
paper's world frame or `obs_frame=ego`. Printed: balanced accuracy (the mean of the two classes'
recall; 50 % is a coin) and the positives' recall, after `--steps` gradient steps.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import linen as nn

import envs_jax
from envs_jax.engagement_obs import observe
from envs_jax.scripted import FIRE, os_scripted_action
from experiments.engagement import PRESETS


class MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        for width in (128, 128, 64):
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


def dataset(env, key, episodes: int):
    """(obs world f[S, D], obs ego f[S, D], could bool[S]) over the agent-steps before the end."""
    ego = dataclasses.replace(env.config, obs_frame="ego")

    def episode(k):
        k_reset, k_steps = jax.random.split(k)
        _, state = env.reset(k_reset)

        def step(carry, k_step):
            state, alive = carry
            action = os_scripted_action(env, state)
            out = (
                observe(env.config, state, state.neighbors, state.neighbor_mask),
                observe(ego, state, state.neighbors, state.neighbor_mask),
                action.kind == FIRE,
                jnp.broadcast_to(alive, action.kind.shape),
            )
            _, state, _, done, info = env.step(k_step, state, action)
            return (state, alive & ~info["terminated"]), out

        steps = jax.random.split(k_steps, env.config.max_steps)
        return jax.lax.scan(step, (state, jnp.array(True)), steps)[1]

    world, egos, could, alive = jax.device_get(
        jax.jit(jax.vmap(episode))(jax.random.split(key, episodes))
    )
    keep = alive.reshape(-1)
    dim = world.shape[-1]
    return (
        world.reshape(-1, dim)[keep],
        egos.reshape(-1, dim)[keep],
        could.reshape(-1)[keep],
    )


def fit(x, y, x_test, y_test, steps: int, seed: int) -> tuple[float, float]:
    model = MLP()
    params = model.init(jax.random.PRNGKey(seed), x[:1])
    opt = optax.adam(1e-3)
    opt_state = opt.init(params)

    def loss(p, xb, yb):
        return jnp.mean(optax.sigmoid_binary_cross_entropy(model.apply(p, xb), yb))

    @jax.jit
    def update(carry, idx):
        p, s = carry
        g = jax.grad(loss)(p, x[idx], y[idx])
        u, s = opt.update(g, s)
        return (optax.apply_updates(p, u), s), None

    batches = jax.random.randint(jax.random.PRNGKey(seed + 1), (steps, 256), 0, x.shape[0])
    (params, _), _ = jax.lax.scan(update, (params, opt_state), batches)
    pred = np.asarray(model.apply(params, x_test) > 0)
    recall_pos = float(pred[y_test].mean())
    recall_neg = float((~pred[~y_test]).mean())
    return (recall_pos + recall_neg) / 2, recall_pos


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="train and test episodes each")
    parser.add_argument("--steps", type=int, default=3000, help="gradient steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    env = envs_jax.make("engagement", **PRESETS["quick"]["env_overrides"])
    k_train, k_test = jax.random.split(jax.random.PRNGKey(args.seed))
    w, e, y = dataset(env, k_train, args.episodes)
    w_t, e_t, y_t = dataset(env, k_test, args.episodes)
    print(
        f"{len(y)} train / {len(y_t)} test agent-steps, could hit {y.mean():.1%} / {y_t.mean():.1%}"
    )
    print("\n| observation | balanced accuracy | recall of 'could hit' |\n|---|---|---|")
    for name, x, x_t in (("world (the paper's)", w, w_t), ("ego (obs_frame=ego)", e, e_t)):
        acc, rec = fit(jnp.asarray(x), jnp.asarray(y), jnp.asarray(x_t), y_t, args.steps, args.seed)
        print(f"| {name} | {acc:.1%} | {rec:.1%} |")


if __name__ == "__main__":
    main()
