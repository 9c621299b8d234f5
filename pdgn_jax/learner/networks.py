"""Flax networks of P-DGN and its baselines (paper §3.3–3.4, sizes §4.1.3 and §4.2).

Every module works on one graph, obs f[N, obs_dim] with neighbours i32[N, K], or on a batch of
graphs with leading axes (f[B, N, obs_dim], i32[B, N, K]), with the same parameters. The update
passes whole batches rather than vmapping a one-graph call: XLA:CPU then sees 2-D weight-gradient
matmuls (rows × in)ᵀ·(rows × out) instead of contractions over (graph, agent) or per-seed batched
ones, which it emitted with a transposing copy and ran at a third of the matmul rate. Dense layers
use Kaiming (He) normal initialisation and zero biases, as in the paper ("Kaiming initialization").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp

kaiming = nn.initializers.he_normal()


class Dense(nn.Dense):
    """nn.Dense on the rows of x flattened to 2-D (same parameters and result, one contraction
    axis for the weight gradient; see the module docstring)."""

    def __call__(self, x: jax.Array) -> jax.Array:
        y = super().__call__(x.reshape(-1, x.shape[-1]))
        return y.reshape(*x.shape[:-1], self.features)


def dense(features: int, name: str | None = None, kernel_init=kaiming) -> nn.Dense:
    return Dense(features, kernel_init=kernel_init, bias_init=nn.initializers.zeros, name=name)


class MLP(nn.Module):
    """ReLU MLP; the last layer is linear unless `activate_final`. Kernels of the hidden layers
    and of the output layer are drawn by `hidden_init` and `out_init` (both Kaiming by default;
    Bester et al.'s networks use other draws, agents_bester.py)."""

    hidden: Sequence[int]
    out: int
    activate_final: bool = False
    hidden_init: Callable = kaiming
    out_init: Callable = kaiming

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(dense(width, kernel_init=self.hidden_init)(x))
        x = dense(self.out, kernel_init=self.out_init)(x)
        return nn.relu(x) if self.activate_final else x


def neighbourhood(neighbors: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """B+(i) = {i} ∪ B(i) as slots: (index i32[..., N, K+1], valid bool[..., N, K+1]); self is
    slot 0."""
    lead, n = neighbors.shape[:-2], neighbors.shape[-2]
    self_idx = jnp.broadcast_to(jnp.arange(n, dtype=neighbors.dtype)[:, None], (*lead, n, 1))
    index = jnp.concatenate([self_idx, neighbors], axis=-1)
    valid = jnp.concatenate([jnp.ones((*lead, n, 1), bool), mask], axis=-1)
    return index, valid


def gather_slots(x: jax.Array, index: jax.Array) -> jax.Array:
    """x[index] per graph: x f[..., N, H, d], index i32[..., N, S] -> f[..., N, S, H, d]."""
    *lead, n, heads, d = x.shape
    s = index.shape[-1]
    flat = x.reshape(-1, n, heads * d)
    rows = jnp.take_along_axis(flat, index.reshape(-1, n * s, 1), axis=1)
    return rows.reshape(*lead, n, s, heads, d)


class RelationKernel(nn.Module):
    """Multi-head dot-product attention over the agent and its graph neighbours (Eq. 2–3).

    α^m_ij = softmax_j∈B+(i) (W_Q^m h_i · W_K^m h_j / √d_k); h'_i = σ(concat_m Σ_j α^m_ij W_V^m h_j)
    with σ a single ReLU layer. `hidden` is the width of all heads together (d_k = hidden/heads).
    Returns (h' f[..., N, out], attention f[..., N, heads, K+1]); masked slots get exactly zero
    weight.
    """

    hidden: int
    out: int
    heads: int

    @nn.compact
    def __call__(self, h: jax.Array, neighbors: jax.Array, mask: jax.Array):
        heads_shape = (*h.shape[:-1], self.heads, self.hidden // self.heads)
        d_k = heads_shape[-1]
        index, valid = neighbourhood(neighbors, mask)
        q = dense(self.hidden, "query")(h).reshape(heads_shape)
        k = gather_slots(dense(self.hidden, "key")(h).reshape(heads_shape), index)  # [N, K+1, H, d]
        v = gather_slots(dense(self.hidden, "value")(h).reshape(heads_shape), index)
        # Products and sums, not einsums: as einsums XLA made each (agent, head) pair a tiny
        # batched matmul (1×d_k @ d_k×slots); elementwise it fuses them with the slot gather.
        logits = jnp.swapaxes(jnp.sum(q[..., None, :, :] * k, axis=-1), -1, -2)
        logits = logits / jnp.sqrt(d_k).astype(h.dtype)
        # A large finite negative (not −inf) keeps gradients finite; exp underflows to exactly 0.
        logits = jnp.where(valid[..., None, :], logits, -1e30)
        attention = jax.nn.softmax(logits, axis=-1)
        mixed = jnp.sum(jnp.swapaxes(attention, -1, -2)[..., None] * v, axis=-3)
        mixed = mixed.reshape(*h.shape[:-1], self.hidden)
        return nn.relu(dense(self.out, "out")(mixed)), attention


class Actor(nn.Module):
    """Encoder → `n_conv` relation kernels → DenseNet concat [h0, h1, …] → Gaussian policy head.

    Returns (mean f[..., N, P], log_std f[..., N, P], attention f[..., n_conv, N, heads, K+1]) in
    the unsquashed space; `policy` turns them into parameters within each kind's range. With
    n_conv = 0 this is P-DQN's actor (encoder → Gaussian head).
    """

    num_params: int  # P: every kind's parameters side by side (= K where each kind has one)
    encoder_hidden: Sequence[int]
    encoder_out: int
    n_conv: int
    conv_hidden: int
    heads: int
    policy_hidden: Sequence[int]
    log_std_min: float
    log_std_max: float
    mean_init: Callable = kaiming  # the mean output's kernel (small under a pass-through)

    @nn.compact
    def __call__(self, obs: jax.Array, neighbors: jax.Array, mask: jax.Array):
        h = MLP(self.encoder_hidden, self.encoder_out, activate_final=True, name="encoder")(obs)
        features, attentions = [h], []
        for _ in range(self.n_conv):
            kernel = RelationKernel(self.conv_hidden, self.encoder_out, self.heads)
            h, attention = kernel(h, neighbors, mask)
            features.append(h)
            attentions.append(attention)
        x = jnp.concatenate(features, axis=-1)
        for width in self.policy_hidden:  # the shared trunk of the mean and log-std heads
            x = nn.relu(dense(width)(x))
        mean = dense(self.num_params, "mean", self.mean_init)(x)
        log_std = jnp.clip(dense(self.num_params, "log_std")(x), self.log_std_min, self.log_std_max)
        if attentions:
            attention = jnp.stack(attentions, axis=-4)
        else:
            n, slots = obs.shape[-2], neighbors.shape[-1] + 1
            attention = jnp.zeros((*obs.shape[:-2], 0, n, self.heads, slots), obs.dtype)
        return mean, log_std, attention


def policy(mean: jax.Array, log_std: jax.Array, low: jax.Array, high: jax.Array):
    """The Gaussian policy squashed into [low, high] per kind: tanh then affine (distrax)."""
    squash = distrax.Chain(
        [distrax.ScalarAffine(shift=(high + low) / 2, scale=(high - low) / 2), distrax.Tanh()]
    )
    return distrax.Transformed(distrax.Normal(mean, jnp.exp(log_std)), squash), squash


class Critic(nn.Module):
    """Q(o_i, x) for every kind from [o_i, x_all] (P-DQN's single pass).

    With `multipass` (MP-DQN), pass k sees only kind k's parameters (the others zeroed) and
    supplies Q_k, which removes the spurious dependence of Q_k on x_j, j ≠ k.
    obs f[..., obs_dim], x f[..., P] (normalised to [−1, 1]) -> Q f[..., K]. `param_kind` (the
    kind of each of the P columns) defaults to one column per kind.
    """

    num_kinds: int
    hidden: Sequence[int]
    multipass: bool = False
    param_kind: tuple[int, ...] | None = None
    hidden_init: Callable = kaiming
    out_init: Callable = kaiming

    @nn.compact
    def __call__(self, obs: jax.Array, x: jax.Array) -> jax.Array:
        net = MLP(self.hidden, self.num_kinds, False, self.hidden_init, self.out_init, name="q")
        if not self.multipass:
            return net(jnp.concatenate([obs, x], axis=-1))
        columns = self.param_kind if self.param_kind is not None else range(self.num_kinds)
        own = jnp.arange(self.num_kinds)[:, None] == jnp.asarray(columns)[None, :]  # [K, P]
        x_k = x[..., None, :] * own.astype(x.dtype)  # [..., K passes, P]
        obs_k = jnp.broadcast_to(
            obs[..., None, :], (*obs.shape[:-1], self.num_kinds, obs.shape[-1])
        )
        q = net(jnp.concatenate([obs_k, x_k], axis=-1))  # [..., K passes, K]
        return jnp.diagonal(q, axis1=-2, axis2=-1)


class QNetwork(nn.Module):
    """DQN's Q over a discretised action set: obs f[..., obs_dim] -> Q f[..., actions]."""

    num_actions: int
    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(self.hidden, self.num_actions, name="q")(obs)
