"""Relation kernel (Eq. 2–3), actor, critic and the MP-DQN switch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.learner.networks import Actor, Critic, RelationKernel, neighbourhood, policy

N, D, K = 5, 6, 3


@pytest.fixture(scope="module")
def graph():
    key = jax.random.PRNGKey(0)
    h = jax.random.normal(key, (N, D))
    neighbors = jnp.array([[1, 2, 3], [0, 2, 1], [4, 2, 2], [3, 3, 3], [0, 1, 2]], jnp.int32)
    mask = jnp.array(
        [[1, 1, 1], [1, 1, 0], [1, 0, 0], [0, 0, 0], [1, 1, 1]], bool
    )  # agent 3 has no neighbours; empty slots hold arbitrary indices
    return h, neighbors, mask


def kernel_and_params(heads=2):
    kernel = RelationKernel(hidden=8, out=D, heads=heads)
    return kernel


def test_attention_rows_sum_to_one_and_ignore_masked_slots(graph):
    h, neighbors, mask = graph
    kernel = kernel_and_params()
    params = kernel.init(jax.random.PRNGKey(1), h, neighbors, mask)
    _, attention = kernel.apply(params, h, neighbors, mask)
    assert attention.shape == (N, 2, K + 1)
    np.testing.assert_allclose(attention.sum(-1), 1.0, rtol=1e-6)
    _, valid = neighbourhood(neighbors, mask)
    assert np.all(np.asarray(attention)[~np.broadcast_to(valid[:, None, :], attention.shape)] == 0)
    # an agent without neighbours attends only to itself
    np.testing.assert_allclose(attention[3, :, 0], 1.0)


def test_attention_matches_eq2_by_hand(graph):
    h, neighbors, mask = graph
    kernel = RelationKernel(hidden=4, out=D, heads=1)
    params = kernel.init(jax.random.PRNGKey(2), h, neighbors, mask)
    p = params["params"]
    q = h @ p["query"]["kernel"] + p["query"]["bias"]
    k = h @ p["key"]["kernel"] + p["key"]["bias"]
    v = h @ p["value"]["kernel"] + p["value"]["bias"]
    i = 1  # B+(1) = {1, 0, 2}
    slots = [1, 0, 2]
    logits = np.array([q[i] @ k[j] / 2.0 for j in slots])  # √d_k = √4
    alpha = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
    mixed = sum(a * v[j] for a, j in zip(alpha, slots))
    expected = np.maximum(mixed @ p["out"]["kernel"] + p["out"]["bias"], 0)
    out, attention = kernel.apply(params, h, neighbors, mask)
    np.testing.assert_allclose(attention[i, 0, :3], alpha, rtol=1e-5)
    np.testing.assert_allclose(out[i], expected, rtol=1e-5, atol=1e-6)


def test_kernel_is_invariant_to_the_order_of_neighbour_slots(graph):
    h, neighbors, mask = graph
    kernel = kernel_and_params()
    params = kernel.init(jax.random.PRNGKey(3), h, neighbors, mask)
    out, attention = kernel.apply(params, h, neighbors, mask)
    perm = jnp.array([2, 0, 1])
    out_p, attention_p = kernel.apply(params, h, neighbors[:, perm], mask[:, perm])
    np.testing.assert_allclose(out_p, out, rtol=1e-5, atol=1e-6)
    # the weights move with their slots (self stays slot 0)
    np.testing.assert_allclose(attention_p[:, :, 1:], attention[:, :, 1:][:, :, perm], atol=1e-6)


def test_actor_densenet_concat_and_squashed_parameters(graph):
    h, neighbors, mask = graph
    actor = Actor(
        num_params=3,
        encoder_hidden=(8,),
        encoder_out=4,
        n_conv=2,
        conv_hidden=4,
        heads=2,
        policy_hidden=(16,),
        log_std_min=-5.0,
        log_std_max=2.0,
    )
    params = actor.init(jax.random.PRNGKey(4), h, neighbors, mask)
    # the policy trunk sees [h0, h1, h2]: 3 × encoder_out inputs
    assert params["params"]["Dense_0"]["kernel"].shape == (12, 16)
    mean, log_std, attention = actor.apply(params, h, neighbors, mask)
    assert mean.shape == (N, 3) and attention.shape == (2, N, 2, K + 1)
    assert np.all((log_std >= -5) & (log_std <= 2))
    low, high = jnp.array([-20.0, -5.0, -0.7]), jnp.array([20.0, 5.0, 0.7])
    dist, squash = policy(mean * 100, log_std, low, high)
    x = dist.sample(seed=jax.random.PRNGKey(5), sample_shape=(64,))
    assert np.all((x >= low) & (x <= high))
    mode = squash.forward(jnp.zeros(3))
    np.testing.assert_allclose(mode, (low + high) / 2, atol=1e-6)


def test_kaiming_initialisation():
    actor = Actor(
        num_params=3,
        encoder_hidden=(256,),
        encoder_out=64,
        n_conv=0,
        conv_hidden=8,
        heads=2,
        policy_hidden=(256,),
        log_std_min=-5.0,
        log_std_max=2.0,
    )
    obs = jnp.zeros((2, 400))
    params = actor.init(
        jax.random.PRNGKey(0), obs, jnp.zeros((2, 1), jnp.int32), jnp.zeros((2, 1), bool)
    )
    w = params["params"]["encoder"]["Dense_0"]["kernel"]
    # He normal: std = sqrt(2 / fan_in) (flax truncates at 2σ, which shrinks the std by ~0.88)
    assert 0.8 * np.sqrt(2 / 400) < float(jnp.std(w)) < 1.05 * np.sqrt(2 / 400)
    assert np.all(params["params"]["encoder"]["Dense_0"]["bias"] == 0)


def test_multipass_pass_k_sees_only_x_k():
    """MP-DQN (Bester et al. 2019): Q_k is the shared network's k-th output on [o, x ⊙ e_k].
    Compared with the same weights in a single pass, which couples the kinds: the zero
    off-diagonal ∂Q_k/∂x_j comes from the masking, not from the MLP."""
    obs = jax.random.normal(jax.random.PRNGKey(1), (2, 4))
    x = jnp.array([[0.3, -0.2, 0.5], [-0.7, 0.9, 0.1]])
    multi = Critic(num_kinds=3, hidden=(16, 16), multipass=True)
    single = Critic(num_kinds=3, hidden=(16, 16), multipass=False)
    params = multi.init(jax.random.PRNGKey(0), obs, x)
    assert jax.tree.structure(params) == jax.tree.structure(
        single.init(jax.random.PRNGKey(0), obs, x)
    )
    q = multi.apply(params, obs, x)
    for k in range(3):
        masked = x * jnp.eye(3)[k]  # every other kind's parameter zeroed
        np.testing.assert_allclose(q[:, k], single.apply(params, obs, masked)[:, k], rtol=1e-6)

    def jacobian(critic):  # [Q_k, x_j] of the first row
        return np.asarray(jax.jacobian(lambda x: critic.apply(params, obs[0], x))(x[0]))

    off = ~np.eye(3, dtype=bool)
    assert np.all(jacobian(multi)[off] == 0.0) and np.all(np.diag(jacobian(multi)) != 0.0)
    assert np.all(jacobian(single)[off] != 0.0)  # same weights, one pass: the kinds couple


def test_multipass_keeps_every_column_of_a_kind_with_several_numbers():
    """Goal's layout: kind 0 (kick-to) owns columns 0 and 1, kinds 1 and 2 one column each.
    Pass k keeps all of kind k's columns, so Q_0 depends on both kick-to numbers and on no
    shot parameter, and Q_1, Q_2 on their own column only."""
    obs = jax.random.normal(jax.random.PRNGKey(1), (4,))
    x = jnp.array([0.3, -0.2, 0.5, -0.4])
    critic = Critic(num_kinds=3, hidden=(16,), multipass=True, param_kind=(0, 0, 1, 2))
    params = critic.init(jax.random.PRNGKey(0), obs, x)
    jac = np.asarray(jax.jacobian(lambda x: critic.apply(params, obs, x))(x))  # [Q_k, x_j]
    owns = np.array([[1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], bool)
    assert np.all(jac[~owns] == 0.0) and np.all(jac[owns] != 0.0)
