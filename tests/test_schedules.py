"""ε schedule, two-timescale Robbins–Monro step sizes and soft target updates."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.schedules import epsilon, optimizer, soft_update, step_sizes


def test_epsilon_is_linear_per_episode_and_floored():
    c = TrainConfig(eps_start=1.0, eps_decay=2e-4, eps_end=0.1)  # Table 4
    values = [float(epsilon(c, e)) for e in (0, 1, 800, 2500, 4500, 4999)]
    np.testing.assert_allclose(values, [1.0, 0.9998, 0.84, 0.5, 0.1, 0.1], rtol=1e-6)
    c2 = TrainConfig(eps_start=1.0, eps_decay=1e-4, eps_end=0.1)  # Table 2
    assert float(epsilon(c2, 9000)) == pytest.approx(0.1)
    assert float(epsilon(c2, 4000)) == pytest.approx(0.6)


def test_step_sizes_are_robbins_monro_and_two_timescale():
    c = TrainConfig(lr_critic=1e-2, lr_actor=1e-3, lr_kappa=100.0)
    critic, actor = step_sizes(c)
    k = np.array([0, 1, 10, 100, 10_000, 10**6, 10**8], np.float64)
    a_c = np.array([float(critic(i)) for i in k])
    a_a = np.array([float(actor(i)) for i in k])
    np.testing.assert_allclose(a_c[0], 1e-2)
    np.testing.assert_allclose(a_a[0], 1e-3)
    np.testing.assert_allclose(a_c[3], 1e-2 / 2**0.6, rtol=1e-6)  # k = κ
    np.testing.assert_allclose(a_a[3], 1e-3 / 2, rtol=1e-6)
    ratio = a_a / a_c
    # α_a/α_c = 0.1·(1 + k/κ)^−0.4 decreases monotonically to 0
    assert np.all(np.diff(ratio) < 0)
    np.testing.assert_allclose(ratio, 0.1 * (1 + k / 100.0) ** -0.4, rtol=1e-5)
    # powers in (0.5, 1]: Σα diverges and Σα² converges (Robbins–Monro)
    assert 0.5 < c.lr_critic_power <= 1 and 0.5 < c.lr_actor_power <= 1


def test_constant_schedule_for_ablations():
    c = dataclasses.replace(TrainConfig(), lr_schedule="constant")
    critic, actor = step_sizes(c)
    assert float(critic(10**6)) == pytest.approx(c.lr_critic)
    assert float(actor(10**6)) == pytest.approx(c.lr_actor)


def adam_steps(opt, grads, steps):
    """|Δw| of each of `steps` updates under a constant gradient. Adam's bias-corrected moments
    are then exactly g and g², so each step is α(k)·g/(|g| + ε) ≈ α(k) per coordinate."""
    params = {"w": jnp.zeros(grads.shape)}
    state = opt.init(params)
    sizes = []
    for _ in range(steps):
        updates, state = opt.update({"w": grads}, state, params)
        sizes.append(np.asarray(updates["w"]))
        params = jax.tree.map(lambda p, u: p + u, params, updates)
    return np.stack(sizes)


@pytest.mark.parametrize("max_grad_norm", [0.0, 1.0])
def test_optimizer_applies_the_step_size_schedule(max_grad_norm):
    """Step k of the optimiser moves each coordinate by α(k) (k = 0, 1, …) against the gradient,
    with or without clipping (a global rescale, which Adam's normalisation undoes)."""
    c = TrainConfig(lr_critic=0.1, lr_actor=0.02, lr_kappa=2.0, max_grad_norm=max_grad_norm)
    grads = jnp.array([3.0, -0.5, 40.0])
    for schedule in step_sizes(c):
        steps = adam_steps(optimizer(c, schedule), grads, 6)
        alpha = np.array([float(schedule(k)) for k in range(6)])
        assert alpha[0] > 1.5 * alpha[-1]  # the schedule decays over these steps
        np.testing.assert_allclose(steps, -alpha[:, None] * np.sign(grads), rtol=1e-4)


def test_soft_update_arithmetic():
    target = {"w": jnp.array([1.0, 2.0]), "b": jnp.array(0.0)}
    online = {"w": jnp.array([3.0, -2.0]), "b": jnp.array(10.0)}
    new = soft_update(target, online, 0.01)
    np.testing.assert_allclose(new["w"], [1.02, 1.96], rtol=1e-6)
    np.testing.assert_allclose(new["b"], 0.1, rtol=1e-6)
