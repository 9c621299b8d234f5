"""The paper's losses as pure functions of arrays (Eq. 1, 4, 7); the agents compose them."""

from __future__ import annotations

import jax
import jax.numpy as jnp

# an update without such a loss (DQN has no actor; P-DQN and P-DGN-R no TRR term): NaN, which
# the runner writes as null
NO_LOSS = float("nan")


def loss_row(critic=NO_LOSS, actor=NO_LOSS, trr=NO_LOSS) -> dict:
    """The losses one update reports, under the same three keys for every agent (f32)."""
    return {
        "critic_loss": jnp.asarray(critic, jnp.float32),
        "actor_loss": jnp.asarray(actor, jnp.float32),
        "trr_loss": jnp.asarray(trr, jnp.float32),
    }


def td_target(
    reward: jax.Array, terminal: jax.Array, next_q_max: jax.Array, gamma: float
) -> jax.Array:
    """y = r + γ·max_k Q′(o′)_k, without the bootstrap on true terminations only (Eq. 1).

    reward f[B, N], terminal bool[B], next_q_max f[B, N] -> f[B, N] (no gradient). Time-limit
    ends are not terminal: they bootstrap from the stored pre-reset o′. `gamma` is a scalar, or
    f[B] per transition (an n-step return's γ^m, replay.NStepTransition).
    """
    not_done = 1.0 - terminal.astype(reward.dtype)[:, None]
    if jnp.ndim(gamma) == 1:
        gamma = gamma[:, None]
    return jax.lax.stop_gradient(reward + gamma * not_done * next_q_max)


def critic_loss(q_taken: jax.Array, target: jax.Array) -> jax.Array:
    """Eq. 1: mean over the batch and the agents of (y − Q(o_i, x)_{a_i})²."""
    return jnp.mean((target - q_taken) ** 2)


def actor_objective(q_all: jax.Array) -> jax.Array:
    """Eq. 7's first term: −mean over batch and agents of Σ_k Q(o_i, x(o_i, C; θ))_k."""
    return -jnp.mean(jnp.sum(q_all, axis=-1))


def attention_kl(p: jax.Array, q: jax.Array, valid: jax.Array) -> jax.Array:
    """KL(p ‖ q) over the valid slots of the last axis; p, q are attention rows (zero on invalid
    slots). The 0·log 0 = 0 convention holds exactly, so identical rows give exactly 0."""
    tiny = jnp.finfo(p.dtype).tiny
    terms = jnp.where(
        valid & (p > 0), p * (jnp.log(jnp.maximum(p, tiny)) - jnp.log(jnp.maximum(q, tiny))), 0.0
    )
    return jnp.sum(terms, axis=-1)


def trr_loss(
    attention: jax.Array, next_attention: jax.Array, valid: jax.Array, direction: str = "forward"
) -> jax.Array:
    """Temporal relation regularisation (Eq. 4) without λ.

    attention: f[..., conv, N, heads, slots], the current step's G(o_t, C_t; θ);
    next_attention: same shape, G(o_{t+1}, C_t; ·), treated as a fixed target (stop-gradient);
    valid: bool[..., N, slots]. Mean over conv layers and heads of KL(G_t ‖ G_t+1) (forward) or
    KL(G_t+1 ‖ G_t) (reverse), then over agents and the batch.
    """
    if attention.shape[-4] == 0:  # no relation kernels: nothing to regularise
        return jnp.zeros((), attention.dtype)
    target = jax.lax.stop_gradient(next_attention)
    mask = valid[..., None, :, None, :]  # broadcast over conv and heads
    if direction == "forward":
        kl = attention_kl(attention, target, mask)
    else:
        kl = attention_kl(target, attention, mask)
    return jnp.mean(kl)
