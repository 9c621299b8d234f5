"""Exploration and step-size schedules and the soft target update (SPEC §4)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.hparams import switched_on


def epsilon(config: TrainConfig, episode: jax.Array) -> jax.Array:
    """ε(e) = max(ε_end, ε_start − ε_decay·e): linear per episode from episode 0 (warm-up
    included)."""
    e = jnp.asarray(episode, jnp.float32)
    return jnp.maximum(config.eps_end, config.eps_start - config.eps_decay * e)


def robbins_monro(base: float, power: float, kappa: float) -> optax.Schedule:
    """α(k) = base / (1 + k/κ)^power. With 0.5 < power ≤ 1, Σα = ∞ and Σα² < ∞."""

    def schedule(count):
        return base / (1.0 + jnp.asarray(count, jnp.float32) / kappa) ** power

    return schedule


def step_sizes(config: TrainConfig) -> tuple[optax.Schedule, optax.Schedule]:
    """(critic, actor) step sizes. Two timescales: the actor's decays faster, so α_a/α_c → 0."""
    if config.lr_schedule == "constant":
        return optax.constant_schedule(config.lr_critic), optax.constant_schedule(config.lr_actor)
    return (
        robbins_monro(config.lr_critic, config.lr_critic_power, config.lr_kappa),
        robbins_monro(config.lr_actor, config.lr_actor_power, config.lr_kappa),
    )


def optimizer(config: TrainConfig, schedule: optax.Schedule) -> optax.GradientTransformation:
    """Adam with the given step-size schedule, after optional global-norm clipping."""
    adam = optax.adam(schedule)
    if switched_on(config.max_grad_norm, 0.0):
        return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), adam)
    return adam


def soft_update(target, online, tau: float):
    """θ' ← τ·θ + (1 − τ)·θ' for every leaf."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)
