"""Hyper-parameters as traced values, so that many settings train in one program (`pdgn sweep`).

A setting that changes no array shape (a step size, τ, γ, the ε schedule, …: TRACED) reaches the
compiled program as an argument, one value per lane (a lane is one seed of one sweep point), not
as a constant baked into it. Every run does this, a plain `pdgn train` included, so a sweep
point and the same settings trained on their own run the same program on the same values: their
numbers are bitwise equal (tests/test_sweep.py). The static config still fixes the shapes and
the structure: widths, batch size, `multipass`, `dqn_bins`, the schedule's lengths, strings.
The step-size decay powers stay constants too: XLA computes (1 + k/κ)^1.0 exactly as 1 + k/κ
when the power is a constant, not when it is an argument, so a traced power would have moved
every existing run by a rounding; a sweep over them runs one program per value instead.

Four traced settings also switch a part of the program off at one value (OFF): no gradient
clipping at max_grad_norm 0, no TRR term at trr_lambda 0, no mean penalty at mean_reg 0,
rewards stored as paid at reward_scale 1. A config at such a value keeps it as a Python
constant (the part stays out of the program), so the lanes of one program agree on every
switch: `structure` tells which configs may share a program.

    names = traced_names(config)
    values = lane_values([config, other], names)   # {name: f[lanes]}
    bound = bind(config, {name: tracer, ...})      # inside the trace: a config holding tracers
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax.core import float_dtype
from pdgn_jax.config import TrainConfig

TRACED = (
    "lr_critic",
    "lr_actor",
    "lr_kappa",
    "max_grad_norm",
    "gamma",
    "tau",
    "tau_actor",
    "eps_start",
    "eps_decay",
    "eps_end",
    "trr_lambda",
    "mean_reg",
    "log_std_min",
    "log_std_max",
    "reward_scale",
    "ou_theta",
    "ou_sigma",
)
# the value at which a traced setting removes a part of the program (see the module docstring)
OFF = {"max_grad_norm": 0.0, "trr_lambda": 0.0, "mean_reg": 0.0, "reward_scale": 1.0}
# settings that act on rewards and returns, which are float64 under jax_enable_x64 (SPEC §3); the
# others act on the float32 networks and their optimisers and stay float32
REWARD_SIDE = ("gamma", "reward_scale")


def traced_names(config: TrainConfig) -> tuple[str, ...]:
    """The settings of `config` that its program takes as arguments: TRACED less those at their
    OFF value."""
    return tuple(n for n in TRACED if not (n in OFF and getattr(config, n) == OFF[n]))


def structure(config: TrainConfig) -> TrainConfig:
    """`config` with every traced setting replaced by one placeholder (the OFF ones keep whether
    they are off): configs with equal structures differ only in traced values and train as
    lanes of one program."""
    default = TrainConfig()
    names = traced_names(config)
    placeholders = {n: getattr(default, n) for n in names}
    for name, off in OFF.items():  # on in `config`: a placeholder that is on too
        if name in names:
            placeholders[name] = off + 1.0
    return dataclasses.replace(config, **placeholders)


def lane_values(configs: Sequence[TrainConfig], names: Sequence[str]) -> dict[str, jax.Array]:
    """{name: f[lanes]}: each lane's value of every traced setting, float32 (the networks'
    dtype), except REWARD_SIDE in the env's float dtype (float64 under jax_enable_x64), so that
    the numbers meet the arrays they act on in the dtype a Python constant would have taken."""
    values = {}
    for n in names:
        dtype = float_dtype() if n in REWARD_SIDE else jnp.float32
        values[n] = jnp.asarray(np.array([getattr(c, n) for c in configs], np.float64), dtype)
    return values


def bind(config: TrainConfig, values: dict) -> TrainConfig:
    """`config` with the traced settings replaced by `values` (tracers, inside the program).
    Such a config is never validated, hashed or written: the static one is."""
    return dataclasses.replace(config, **values) if values else config


def switched_on(value, off: float) -> bool:
    """Whether a switch setting is on: a traced value is (traced_names leaves the OFF ones as
    constants), a constant is when it differs from its OFF value."""
    return isinstance(value, jax.Array) or value != off
