"""Bester, James & Konidaris 2019's P-DQN and MP-DQN ("Multi-Pass Q-Networks for Deep
Reinforcement Learning with Parameterised Action Spaces"), as configurations of the shared parts.

Not the P-DGN paper's P-DQN baseline (`pdqn`, a Gaussian parameter head): here the parameter
network is deterministic, x(s) = MLP(s) + W·s + b, with a frozen pass-through layer (W, b) that
starts every kind's parameters where the domain's designers put them; its gradient is Σ_k Q
w.r.t. x, *inverted* at the parameter bounds (Hausknecht & Stone 2016) and pushed back through
the network. Parameters live in [−1, 1] (their ScaledParameterisedActionWrapper) and are mapped
to the env's units only in the HybridAction. docs/design.md lists each piece and every departure.

    bester-pdqn:  Q(s, x_all) in one pass (P-DQN)
    bester-mpdqn: K passes, pass k sees only kind k's parameters (MP-DQN), networks.Critic
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from envs_jax import HybridAction
from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.exploration import epsilon_greedy
from pdgn_jax.learner.losses import actor_objective, critic_loss, loss_row, td_target
from pdgn_jax.learner.networks import MLP, Critic
from pdgn_jax.learner.pass_through import pass_through
from pdgn_jax.learner.replay import Transition, bootstrap
from pdgn_jax.learner.schedules import optimizer, soft_update, step_sizes

# torch.nn.init.kaiming_normal_(nonlinearity="relu"): N(0, 2/fan_in), not truncated (flax's
# he_normal truncates at 2σ)
torch_kaiming = nn.initializers.variance_scaling(2.0, "fan_in", "normal")
# torch.nn.Linear's default kernel (kaiming_uniform_ with a = √5): U(±1/√fan_in)
torch_linear = nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform")


def _normal(std: float, zero_default):
    return nn.initializers.normal(std) if std > 0 else zero_default


def invert_gradients(ascent: jax.Array, x: jax.Array, low, high) -> jax.Array:
    """Hausknecht & Stone's inverting gradients (their `_invert_gradients`): an ascent direction
    that pushes x up is scaled by (high − x)/(high − low), one that pushes it down by
    (x − low)/(high − low); past a bound the factor turns negative and pushes x back in."""
    width = high - low
    return jnp.where(ascent > 0, ascent * (high - x) / width, ascent * (x - low) / width)


@struct.dataclass
class BesterState:
    critic: dict  # Q-network ω (their "actor")
    actor: dict  # parameter network θ (their "actor_param"), without the frozen pass-through
    critic_target: dict
    actor_target: dict
    critic_opt: optax.OptState
    actor_opt: optax.OptState
    noise: jax.Array  # f[N, P]: the OU process of each agent, carried across episodes
    steps: jax.Array  # i32, gradient steps taken


class BesterAgent:
    """P-DQN (bester-pdqn) or MP-DQN (bester-mpdqn): kind = argmax_k Q(s, x(s))_k."""

    def __init__(self, config: TrainConfig, env):
        self.config, self.env = config, env
        self.num_kinds, p = env.num_kinds, env.param_dim
        self.low = jnp.asarray(env.param_low, jnp.float32)
        self.high = jnp.asarray(env.param_high, jnp.float32)
        self.pass_w, self.pass_b = pass_through(config, env)
        self.actor = MLP(
            config.policy_hidden,
            p,
            hidden_init=torch_kaiming,
            out_init=_normal(config.param_out_init_std, nn.initializers.zeros),
        )
        self.critic = Critic(
            env.num_kinds,
            config.critic_hidden,
            multipass=config.algo == "bester-mpdqn",
            param_kind=tuple(int(k) for k in env.param_kind),
            hidden_init=torch_kaiming,
            out_init=_normal(config.q_out_init_std, torch_linear),
        )
        # [K, P]: the columns of each kind, where OU noise goes when that kind is chosen
        self.own = jnp.asarray(np.arange(env.num_kinds)[:, None] == env.param_kind[None, :])
        critic_lr, actor_lr = step_sizes(config)
        # one optimiser per network: clipping (clip_grad) is of each network's own gradient norm
        self.critic_opt, self.actor_opt = optimizer(config, critic_lr), optimizer(config, actor_lr)

    def init(self, key: jax.Array) -> BesterState:
        k_actor, k_critic = jax.random.split(key)
        n, p = self.env.num_agents, self.env.param_dim
        obs = jnp.zeros((n, self.env.obs_dim), jnp.float32)
        actor = self.actor.init(k_actor, obs)
        critic = self.critic.init(k_critic, obs, jnp.zeros((n, p), jnp.float32))
        return BesterState(
            critic=critic,
            actor=actor,
            critic_target=critic,
            actor_target=actor,
            critic_opt=self.critic_opt.init(critic),
            actor_opt=self.actor_opt.init(actor),
            noise=jnp.zeros((n, p), jnp.float32),  # X₀ = μ = 0
            steps=jnp.zeros((), jnp.int32),
        )

    # units: the networks work in [−1, 1], the env in [param_low, param_high]
    def to_env(self, x: jax.Array) -> jax.Array:
        return (self.high - self.low) * (x + 1.0) / 2.0 + self.low

    def from_env(self, param: jax.Array) -> jax.Array:
        return 2.0 * (param - self.low) / (self.high - self.low) - 1.0

    def parameters(self, actor_params, obs: jax.Array) -> jax.Array:
        """x(s) f[..., P] in [−1, 1] units (not clipped, as theirs): the trained MLP plus the frozen
        pass-through W·s + b, which is config, not a parameter, so nothing can train it."""
        return self.actor.apply(actor_params, obs) + obs @ self.pass_w.T + self.pass_b

    def q_values(self, critic_params, obs: jax.Array, x: jax.Array) -> jax.Array:
        return self.critic.apply(critic_params, obs, x)

    # ACT
    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy: bool):
        """Greedy: x(s) and argmax_k Q. Otherwise an ε event (per agent) draws the kind uniformly;
        with `ou_noise` the parameters stay x(s) and the chosen kind's columns get the current OU
        sample (state.noise, advanced by `explore`), without it every parameter is uniform in
        range (their use_ornstein_noise switch)."""
        del neighbors, mask, env_state
        x = self.parameters(state.actor, obs)
        kind = jnp.argmax(self.q_values(state.critic, obs, x), axis=-1).astype(jnp.int32)
        if not greedy:
            kind, x_random = epsilon_greedy(key, epsilon, kind, x, self.num_kinds, -1.0, 1.0)
            if self.config.ou_noise:
                x = x + state.noise * self.own[kind].astype(x.dtype)
            else:
                x = x_random
        return HybridAction(kind=kind, param=self.to_env(x)), kind

    def explore(self, state, obs, neighbors, mask, env_state, key, epsilon):
        """One exploring act: advance each agent's OU process, then act on its new sample
        -> (action, kind, state). The trainer carries the state through the episode."""
        k_noise, k_act = jax.random.split(key)
        if self.config.ou_noise:
            c, x = self.config, state.noise
            x = x - c.ou_theta * x + c.ou_sigma * jax.random.normal(k_noise, x.shape, x.dtype)
            state = state.replace(noise=x)
        action, kind = self.act(state, obs, neighbors, mask, env_state, k_act, epsilon, False)
        return action, kind, state

    # UPDATE
    def critic_loss(self, critic_params, state: BesterState, batch: Transition) -> jax.Array:
        """Their Q loss: MSE (F.mse_loss) to r + γ·max_k Q′(s′, x′(s′))_k, both targets."""
        next_obs, _, _, discount = bootstrap(batch, self.config.gamma)
        next_x = self.parameters(state.actor_target, next_obs)
        next_q = jnp.max(self.q_values(state.critic_target, next_obs, next_x), axis=-1)
        targets = td_target(batch.reward, batch.terminal, next_q, discount)
        q = self.q_values(critic_params, batch.obs, self.from_env(batch.param))
        q_taken = jnp.take_along_axis(q, batch.kind[..., None], axis=-1)[..., 0]
        return critic_loss(q_taken, targets)

    def actor_grads(self, state: BesterState, obs: jax.Array):
        """-> (objective −mean Σ_k Q(s, x(s))_k, gradient for θ): the ascent direction of
        mean Σ_k Q w.r.t. x (Q-network fixed), inverted at the bounds, then back through x(s; θ)
        as their `-delta_a * x` backward does."""
        x, pullback = jax.vjp(lambda actor: self.parameters(actor, obs), state.actor)
        critic = jax.lax.stop_gradient(state.critic)
        objective, descent = jax.value_and_grad(
            lambda x: actor_objective(self.q_values(critic, obs, x))
        )(x)
        ascent = invert_gradients(-descent, x, -1.0, 1.0)
        (grads,) = pullback(-ascent)
        return objective, grads

    def update(self, state: BesterState, batch: Transition, key):
        """One gradient step: the Q-network, then the parameter network against the updated
        Q-network, then the soft target updates (τ for Q, tau_actor for x), as their
        _optimize_td_loss."""
        del key
        c = self.config
        loss, grads = jax.value_and_grad(self.critic_loss)(state.critic, state, batch)
        updates, critic_opt = self.critic_opt.update(grads, state.critic_opt, state.critic)
        state = state.replace(
            critic=optax.apply_updates(state.critic, updates), critic_opt=critic_opt
        )
        objective, grads = self.actor_grads(state, batch.obs)
        updates, actor_opt = self.actor_opt.update(grads, state.actor_opt, state.actor)
        state = state.replace(actor=optax.apply_updates(state.actor, updates), actor_opt=actor_opt)
        state = state.replace(
            critic_target=soft_update(state.critic_target, state.critic, c.tau),
            actor_target=soft_update(state.actor_target, state.actor, c.tau_actor),
            steps=state.steps + 1,
        )
        return state, loss_row(critic=loss, actor=objective)
