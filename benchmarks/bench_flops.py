"""FLOPs of the update: an analytic count of the networks' matmuls, XLA's cost analysis, and
the GFLOP/s of a large matmul and of the update's own matmul shapes timed alone (the roofline)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from bench_timing import run_once
from jax import lax

from pdgn_jax.config import TrainConfig

SEEDS = 5  # the batched form of the roofline: bench_train's seed count


# FLOPS
def dense_layers(config: TrainConfig, env) -> dict[str, list[tuple[int, int]]]:
    """(in, out) of every dense layer, by network part."""
    enc = [env.obs_dim, *config.encoder_hidden, config.encoder_out]
    e, h = config.encoder_out, config.conv_hidden
    conv = [(e, h)] * 3 + [(h, e)]  # query, key, value, out
    pol = [e * (config.n_conv + 1), *config.policy_hidden]
    crit = [env.obs_dim + env.num_kinds, *config.critic_hidden, env.num_kinds]
    return {
        "encoder": list(zip(enc[:-1], enc[1:])),
        "conv": conv * config.n_conv,
        "policy": list(zip(pol[:-1], pol[1:])) + [(pol[-1], env.num_kinds)] * 2,
        "critic": list(zip(crit[:-1], crit[1:])),
    }


def matmul_uses(config: TrainConfig, env) -> list[tuple[str, int, int, int]]:
    """Every matmul of one update as (form, in, out, count) over M = S·N rows; form is `fwd`
    (x·W), `dx` (dy·Wᵀ) or `dw` (xᵀ·dy). Passes: TD target (target actor + target critic forward),
    critic loss (forward + backward, no dx into the data), actor loss (actor forward + backward,
    no dx into o; critic forward + dx only, its weights frozen), TRR target (encoder + kernels)."""
    layers = dense_layers(config, env)
    actor = layers["encoder"] + layers["conv"] + layers["policy"]
    trunk = layers["encoder"] + layers["conv"]
    critic = layers["critic"]
    uses: dict[tuple[str, int, int], int] = {}

    def add(form, shapes, skip_first=False):
        for i, (a, b) in enumerate(shapes):
            if not (skip_first and i == 0):
                uses[(form, a, b)] = uses.get((form, a, b), 0) + 1

    add("fwd", actor + critic)  # TD target on o′
    add("fwd", critic), add("dw", critic), add("dx", critic, skip_first=True)  # critic loss
    add("fwd", actor), add("dw", actor), add("dx", actor, skip_first=True)  # actor
    add("fwd", critic), add("dx", critic)  # frozen critic in the actor loss
    add("fwd", trunk)  # TRR target G(o′, C_t)
    return [(f, a, b, n) for (f, a, b), n in uses.items()]


def analytic_flops(config: TrainConfig, env) -> float:
    rows = config.batch_size * env.num_agents
    dense = sum(2 * rows * a * b * n for _, a, b, n in matmul_uses(config, env))
    # attention logits and mixing: H·(K+1)·d_k multiply-adds each, per row, per kernel and pass
    # (forward on o, o′ (target), o′ (TRR); backward ×2 on o)
    slots = env.num_neighbors + 1
    attention = 2 * rows * 2 * slots * config.conv_hidden * config.n_conv * 5
    return float(dense + attention)


def cost_flops(compiled) -> float:
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", float("nan")))


# ROOFLINE
def matmul_program(form: str, m: int, a: int, b: int, seeds: int | None, iters: int):
    """`iters` matmuls of one form in a loop, each depending on the last (no hoisting, no
    allocation between them); returns (compiled fn, args, flops per call)."""
    lead = () if seeds is None else (seeds,)
    key = jax.random.PRNGKey(0)
    x = jax.random.normal(key, (*lead, m, a))
    w = jax.random.normal(key, (*lead, a, b))
    dy = jax.random.normal(key, (*lead, m, b))
    bd = ((0,), (0,)) if seeds else ((), ())
    o = len(lead)
    ops = {
        "fwd": lambda x, w, dy: lax.dot_general(x, w, (((o + 1,), (o,)), bd)),
        "dx": lambda x, w, dy: lax.dot_general(dy, w, (((o + 1,), (o + 1,)), bd)),
        "dw": lambda x, w, dy: lax.dot_general(x, dy, (((o,), (o,)), bd)),
    }
    op = ops[form]

    def loop(x, w, dy):
        def body(_, carry):
            total, x, w = carry
            out = lax.optimization_barrier(op(x, w, dy))
            # a carry through the cheapest operand: the matmul cannot be hoisted
            return (
                (total + out.ravel()[0], x * 1.0001, w)
                if form == "dw"
                else (
                    total + out.ravel()[0],
                    x,
                    w * 1.0001,
                )
            )

        return lax.fori_loop(0, iters, body, (jnp.zeros(()), x, w))[0]

    compiled = jax.jit(loop).lower(x, w, dy).compile()
    return compiled, (x, w, dy), 2.0 * m * a * b * iters * (seeds or 1)


def roofline(config, env, rounds: int, quick: bool) -> dict:
    """GFLOP/s of a large matmul and of the update's matmul mix (1 seed and batched over seeds)."""
    big_n = 1024 if quick else 2048
    big = matmul_program("fwd", big_n, big_n, big_n, None, 3)
    rows = config.batch_size * env.num_agents
    uses = matmul_uses(config, env)
    progs = {"big": big}
    for seeds in (None, SEEDS):
        for form, a, b, _ in uses:
            iters = max(2, int(4e9 / (2 * rows * a * b * (seeds or 1))))
            progs[(seeds, form, a, b)] = matmul_program(form, rows, a, b, seeds, iters)
    times = {k: [] for k in progs}
    for _ in range(rounds):
        for k, (fn, args, _) in progs.items():
            fn(*args).block_until_ready()
            times[k].append(run_once(fn, *args)[0])
    rate = {k: progs[k][2] / float(np.median(times[k])) / 1e9 for k in progs}
    out = {"big_n": big_n, "big": rate["big"], "shapes": []}
    for seeds in (None, SEEDS):
        flops = sum(2.0 * rows * a * b * n * (seeds or 1) for _, a, b, n in uses)
        secs = sum(
            2.0 * rows * a * b * n * (seeds or 1) / (rate[(seeds, f, a, b)] * 1e9)
            for f, a, b, n in uses
        )
        out["mix_1" if seeds is None else "mix_5"] = flops / secs / 1e9
    for form, a, b, n in sorted(uses, key=lambda u: -u[1] * u[2] * u[3]):
        out["shapes"].append((form, a, b, n, rate[(None, form, a, b)], rate[(SEEDS, form, a, b)]))
    return out
