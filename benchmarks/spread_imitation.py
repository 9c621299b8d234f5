"""Can the learners' network pick the nearest landmark from spread's observation at all?

    .venv/bin/python benchmarks/spread_imitation.py [--samples 15000] [--steps 3000]

Supervised, no RL: an MLP of DQN's critic widths (256, 128, 256; ReLU; Adam 1e-3, batch 128) is
trained to predict the nearest-landmark controller's kind (5 classes) from one agent's
observation, on states drawn as spread's reset draws them (one agent, velocity uniform in
[−1, 1]²), and tested on 5000 fresh states. The default budget is the DQN learner's at 600
episodes: 15 000 transitions, 3000 gradient steps. Rows: the number of landmarks and the
observation's layout (the env's order, or nearest first). If accuracy falls with the number
of landmarks in the env's order and not nearest first, the observation's layout, not the RL
(credit, exploration, the critic's target), is what makes picking the nearest one hard.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import linen as nn

import envs_jax
from envs_jax.spread_scripted import nearest_landmark_action


class MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        for width in (256, 128, 256):
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(5)(x)


def dataset(env, key, n):
    def one(k):
        k_reset, k_vel = jax.random.split(k)
        _, state = env.reset(k_reset)
        state = state.replace(agent_vel=jax.random.uniform(k_vel, (1, 2), minval=-1, maxval=1))
        obs = env._observe(state, *env.graph(state))
        return obs[0], nearest_landmark_action(env, state).kind[0]

    return jax.jit(jax.vmap(one))(jax.random.split(key, n))


def accuracy(landmarks: int, order: str, samples: int, steps: int, seed: int) -> float:
    env = envs_jax.make("spread", num_agents=1, num_landmarks=landmarks, landmark_order=order)
    k_train, k_test, k_init, k_batches = jax.random.split(jax.random.PRNGKey(seed), 4)
    x, y = dataset(env, k_train, samples)
    x_test, y_test = dataset(env, k_test, 5000)
    net, opt = MLP(), optax.adam(1e-3)
    params = net.init(k_init, x[:1])

    def loss(p, xb, yb):
        return optax.softmax_cross_entropy_with_integer_labels(net.apply(p, xb), yb).mean()

    def step(carry, k):
        p, s = carry
        idx = jax.random.randint(k, (128,), 0, samples)
        g = jax.grad(loss)(p, x[idx], y[idx])
        updates, s = opt.update(g, s)
        return (optax.apply_updates(p, updates), s), None

    train = jax.jit(lambda p, ks: jax.lax.scan(step, (p, opt.init(p)), ks)[0][0])
    params = train(params, jax.random.split(k_batches, steps))
    return float(jnp.mean(jnp.argmax(net.apply(params, x_test), -1) == y_test))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=15_000)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    print(
        f"controller's kind from one agent's observation: {args.samples} samples, "
        f"{args.steps} steps; test accuracy over {args.seeds} seeds (mean, min-max)\n"
    )
    print("| landmarks | env's order | nearest first |\n| --- | --- | --- |")
    for landmarks in (1, 2, 3, 5):
        cells = []
        for order in ("index", "nearest"):
            acc = np.array(
                [accuracy(landmarks, order, args.samples, args.steps, s) for s in range(args.seeds)]
            )
            cells.append(f"{acc.mean():.3f} ({acc.min():.3f}-{acc.max():.3f})")
        print(f"| {landmarks} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
