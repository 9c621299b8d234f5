"""Eq. 1 (TD target and critic loss), Eq. 4 (TRR) and Eq. 7 (actor objective) by hand."""

import jax
import jax.numpy as jnp
import numpy as np

from pdgn_jax.learner.losses import actor_objective, attention_kl, critic_loss, td_target, trr_loss


def test_td_target_bootstraps_except_on_true_terminations():
    reward = jnp.array([[1.0, -1.0], [0.5, 0.0]])
    next_q = jnp.array([[2.0, 4.0], [10.0, -3.0]])
    terminal = jnp.array([False, True])  # a time-limit end is *not* terminal
    y = td_target(reward, terminal, next_q, 0.9)
    np.testing.assert_allclose(y, [[1.0 + 1.8, -1.0 + 3.6], [0.5, 0.0]], rtol=1e-6)


def test_td_target_has_no_gradient():
    g = jax.grad(lambda q: jnp.sum(td_target(jnp.zeros((1, 2)), jnp.array([False]), q, 0.9)))(
        jnp.ones((1, 2))
    )
    assert np.all(g == 0)


def test_critic_loss_is_the_mean_squared_td_error():
    q = jnp.array([[1.0, 2.0], [3.0, 5.0]])
    y = jnp.array([[0.0, 2.0], [4.0, 1.0]])
    assert float(critic_loss(q, y)) == (1 + 0 + 1 + 16) / 4


def test_actor_objective_sums_over_kinds_and_averages_over_agents():
    q = jnp.array([[[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]]])  # [B=1, N=2, K=3]
    assert float(actor_objective(q)) == -(6.0 + 0.0) / 2


def test_attention_kl_by_hand():
    # the masked slot holds mass in both rows (and more in p than q): it must not count
    p = jnp.array([0.5, 0.3, 0.2])
    q = jnp.array([0.25, 0.65, 0.1])
    valid = jnp.array([True, True, False])
    expected = 0.5 * np.log(0.5 / 0.25) + 0.3 * np.log(0.3 / 0.65)
    np.testing.assert_allclose(attention_kl(p, q, valid), expected, rtol=1e-6)
    # 0·log 0 = 0 on a valid slot where p = 0, whatever q holds there
    p0, q0 = jnp.array([1.0, 0.0, 0.0]), jnp.array([0.5, 0.5, 0.0])
    np.testing.assert_allclose(attention_kl(p0, q0, jnp.ones(3, bool)), np.log(2.0), rtol=1e-6)


def _attention(key, shape):
    return jax.nn.softmax(jax.random.normal(key, shape), axis=-1)


def test_trr_is_zero_for_identical_inputs_and_positive_otherwise():
    shape = (4, 2, 5, 3, 3)  # [B, conv, N, heads, slots]
    a = _attention(jax.random.PRNGKey(0), shape)
    b = _attention(jax.random.PRNGKey(1), shape)
    valid = jnp.ones((4, 5, 3), bool)
    assert float(trr_loss(a, a, valid)) == 0.0
    assert float(trr_loss(a, b, valid)) > 0.0
    # forward and reverse are the two KL directions
    forward = trr_loss(a, b, valid, "forward")
    np.testing.assert_allclose(trr_loss(b, a, valid, "reverse"), forward, rtol=1e-6)
    assert abs(float(trr_loss(a, b, valid, "reverse")) - float(forward)) > 1e-6


def test_trr_averages_kl_over_conv_layers_heads_agents_and_batch():
    shape = (2, 2, 3, 2, 4)
    a = _attention(jax.random.PRNGKey(2), shape)
    b = _attention(jax.random.PRNGKey(3), shape)
    valid = jnp.ones((2, 3, 4), bool)
    kl = np.sum(np.asarray(a) * (np.log(np.asarray(a)) - np.log(np.asarray(b))), axis=-1)
    np.testing.assert_allclose(trr_loss(a, b, valid), kl.mean(), rtol=1e-5)


def test_trr_gradient_flows_only_into_the_current_step():
    shape = (2, 1, 3, 2, 3)
    la = jax.random.normal(jax.random.PRNGKey(4), shape)
    lb = jax.random.normal(jax.random.PRNGKey(5), shape)
    valid = jnp.ones((2, 3, 3), bool)

    def loss(la, lb):
        return trr_loss(jax.nn.softmax(la, -1), jax.nn.softmax(lb, -1), valid)

    g_current, g_next = jax.grad(loss, argnums=(0, 1))(la, lb)
    assert np.any(np.asarray(g_current) != 0)
    assert np.all(np.asarray(g_next) == 0)


def test_trr_ignores_masked_slots():
    """Rows that agree on the valid slots and differ only on a masked one give exactly 0, in both
    directions; the same rows with that slot valid do not."""
    a = jnp.array([0.6, 0.3, 0.1])[None, None, None, None, :]  # [B, conv, N, heads, slots]
    b = jnp.array([0.6, 0.3, 0.7])[None, None, None, None, :]
    valid = jnp.array([True, True, False])[None, None, :]
    assert float(trr_loss(a, b, valid)) == 0.0
    assert float(trr_loss(a, b, valid, "reverse")) == 0.0
    all_valid = jnp.ones((1, 1, 3), bool)
    np.testing.assert_allclose(trr_loss(a, b, all_valid), 0.1 * np.log(0.1 / 0.7), rtol=1e-6)
