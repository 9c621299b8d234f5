"""The algorithms as configurations of shared parts (SPEC §4).

- `ParamAgent`: P-DGN (relation kernels + TRR), P-DGN-R (λ = 0) and P-DQN (no relation kernels):
  actor x(o, C; θ) for every kind's parameter, critic Q(o, x; ω) for every kind.
- `DQNAgent`: parameter-shared DQN over each kind × `dqn_bins` parameter values.
- `ScriptedAgent`: the classical Olfati–Saber controller of the engagement env (no learning).
- `agents_bester.BesterAgent`: Bester et al. 2019's P-DQN and MP-DQN (their recipe, not ours).

registry.py maps every algorithm name to its class; the agents share parts (exploration.py,
losses.py, networks.py, schedules.py), never import each other.

Every agent has init(key) -> state, act(state, obs, neighbors, mask, env_state, key, epsilon,
greedy) -> (HybridAction, action id i32[N]) and update(state, batch, key) -> (state, losses),
with the same three loss keys (NaN where an algorithm has no such loss). An agent whose
exploration has state (Bester's OU noise) also has explore(state, obs, neighbors, mask, env_state,
key, epsilon) -> (HybridAction, action id, state), which the trainer calls instead of a
non-greedy act and carries through the episode.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from envs_jax import HybridAction
from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.exploration import epsilon_greedy
from pdgn_jax.learner.hparams import switched_on
from pdgn_jax.learner.losses import (
    NO_LOSS,
    actor_objective,
    critic_loss,
    loss_row,
    td_target,
    trr_loss,
)
from pdgn_jax.learner.networks import Actor, Critic, QNetwork, kaiming, neighbourhood, policy
from pdgn_jax.learner.pass_through import configured, pass_through, squashed_offset
from pdgn_jax.learner.replay import Transition, bootstrap
from pdgn_jax.learner.schedules import optimizer, soft_update, step_sizes


@struct.dataclass
class ParamAgentState:
    actor: dict
    critic: dict
    actor_target: dict
    critic_target: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    steps: jax.Array  # i32, gradient steps taken


class ParamAgent:
    """P-DGN / P-DGN-R / P-DQN: the actor proposes every kind's parameter, the critic picks the
    kind by argmax_k Q(o, x)_k (Algorithm 1)."""

    def __init__(self, config: TrainConfig, env):
        self.config, self.env = config, env
        self.num_kinds = env.num_kinds
        self.low = jnp.asarray(env.param_low, jnp.float32)
        self.high = jnp.asarray(env.param_high, jnp.float32)
        # A pass-through (param_init, param_init_weights; off by default, the paper has none)
        # starts the head's mode at the domain's initial parameters: atanh(W·s + b) is added to
        # the mean, whose own output layer then starts near zero, N(0, param_out_init_std²).
        self.pass_through = pass_through(config, env) if configured(config) else None
        small = config.param_out_init_std
        mean_init = kaiming if self.pass_through is None else jax.nn.initializers.normal(small)
        self.actor = Actor(
            num_params=env.param_dim,
            encoder_hidden=config.encoder_hidden,
            encoder_out=config.encoder_out,
            n_conv=config.relation_kernels,
            conv_hidden=config.conv_hidden,
            heads=config.n_heads,
            policy_hidden=config.policy_hidden,
            log_std_min=config.log_std_min,
            log_std_max=config.log_std_max,
            mean_init=mean_init,
        )
        param_kind = tuple(int(k) for k in env.param_kind)
        self.critic = Critic(env.num_kinds, config.critic_hidden, config.multipass, param_kind)
        critic_lr, actor_lr = step_sizes(config)
        self.critic_opt, self.actor_opt = optimizer(config, critic_lr), optimizer(config, actor_lr)
        # TRR is a term of the loss only with λ > 0 and attention to regularise; otherwise it is
        # neither computed nor logged as a number (NaN), so P-DGN-R shows no fake zero loss.
        self.uses_trr = switched_on(config.trr_weight, 0.0) and config.relation_kernels > 0
        # explore_guide: a fixed controller whose action an ε event may take (exploration.py)
        self.guide = controller(config.explore_guide) if config.explore_guide else None

    # shapes of one graph, for init
    def _dummy(self):
        n, k = self.env.num_agents, self.env.num_neighbors
        obs = jnp.zeros((n, self.env.obs_dim), jnp.float32)
        return obs, jnp.zeros((n, k), jnp.int32), jnp.zeros((n, k), bool)

    def init(self, key: jax.Array) -> ParamAgentState:
        k_actor, k_critic = jax.random.split(key)
        obs, neighbors, mask = self._dummy()
        actor = self.actor.init(k_actor, obs, neighbors, mask)
        critic = self.critic.init(k_critic, obs, jnp.zeros((obs.shape[0], self.env.param_dim)))
        return ParamAgentState(
            actor=actor,
            critic=critic,
            actor_target=actor,
            critic_target=critic,
            actor_opt=self.actor_opt.init(actor),
            critic_opt=self.critic_opt.init(critic),
            steps=jnp.zeros((), jnp.int32),
        )

    def normalise(self, x: jax.Array) -> jax.Array:
        """Parameters into [−1, 1] per kind before the critic, so kinds with wide ranges
        (engagement: ±20 vs ±π/4) do not dominate its input."""
        return 2.0 * (x - self.low) / (self.high - self.low) - 1.0

    def head(self, actor_params, obs, neighbors, mask):
        """(pre-squash mean, log σ, attention) of the actor, the pass-through's offset added."""
        mean, log_std, attention = self.actor.apply(actor_params, obs, neighbors, mask)
        if self.pass_through is not None:
            mean = mean + squashed_offset(obs, *self.pass_through)
        return mean, log_std, attention

    def squash(self, mean, log_std, key=None):
        """A reparametrised sample of the squashed Gaussian, or its mode (the squashed mean)
        when key is None. One graph takes one key; a batch of graphs f[B, N, ·] takes keys
        u32[B, 2], one per graph (the networks run on the whole batch, the draws stay per graph)."""
        if key is None:
            return policy(mean, log_std, self.low, self.high)[1].forward(mean)

        def draw(mean, log_std, key):
            return policy(mean, log_std, self.low, self.high)[0].sample(seed=key)

        for _ in range(mean.ndim - 2):  # one key per graph
            draw = jax.vmap(draw)
        return draw(mean, log_std, key)

    def parameters(self, actor_params, obs, neighbors, mask, key=None):
        """x(o, C; θ) f[..., N, K] (see `squash`) and the attention weights."""
        mean, log_std, attention = self.head(actor_params, obs, neighbors, mask)
        return self.squash(mean, log_std, key), attention

    def q_values(self, critic_params, obs, x):
        return self.critic.apply(critic_params, obs, self.normalise(x))

    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy: bool):
        k_sample, k_explore = jax.random.split(key)
        x, _ = self.parameters(state.actor, obs, neighbors, mask, None if greedy else k_sample)
        kind = jnp.argmax(self.q_values(state.critic, obs, x), axis=-1).astype(jnp.int32)
        if not greedy:
            guide = None if self.guide is None else self.guide(self.env, env_state, k_explore)
            kind, x = epsilon_greedy(
                k_explore,
                epsilon,
                kind,
                x,
                self.num_kinds,
                self.low,
                self.high,
                guide,
                self.config.explore_guide_share,
            )
        return HybridAction(kind=kind, param=x), kind

    # UPDATE
    def td_targets(self, state: ParamAgentState, batch: Transition) -> jax.Array:
        """y f[B, N] with the target networks on o′ and the *stored* graph C_t (the topological
        stability constraint: one graph for both steps); n steps ahead, o_{t+m} with C_{t+m−1}
        (replay.bootstrap)."""
        next_obs, neighbors, mask, discount = bootstrap(batch, self.config.gamma)
        x, _ = self.parameters(state.actor_target, next_obs, neighbors, mask)
        next_q = jnp.max(self.q_values(state.critic_target, next_obs, x), axis=-1)
        return td_target(batch.reward, batch.terminal, next_q, discount)

    def critic_loss(self, critic_params, batch: Transition, targets: jax.Array) -> jax.Array:
        q = self.q_values(critic_params, batch.obs, batch.param)  # [B, N, K]
        q_taken = jnp.take_along_axis(q, batch.kind[..., None], axis=-1)[..., 0]
        return critic_loss(q_taken, targets)

    def actor_loss(self, actor_params, critic_params, batch: Transition, key, trr_params):
        """Eq. 7 with ω = critic_params held fixed (only θ is differentiated), + λ·TRR (Eq. 4),
        + mean_reg·mean(μ²) where set (not the paper's; off by default)."""
        c = self.config
        b = batch.obs.shape[0]
        keys = jax.random.split(key, b) if c.actor_loss_sample else None

        graph = (batch.neighbors, batch.neighbor_mask)  # C_t, for o and for o′
        mean, log_std, attention = self.head(actor_params, batch.obs, *graph)
        x = self.squash(mean, log_std, keys)
        objective = actor_objective(
            self.q_values(jax.lax.stop_gradient(critic_params), batch.obs, x)
        )
        loss = objective
        if switched_on(c.mean_reg, 0.0):  # off at 0: not in the program (hparams.OFF)
            loss = loss + c.mean_reg * jnp.mean(jnp.square(mean))
        if not self.uses_trr:
            return loss, (objective, jnp.full((), NO_LOSS, objective.dtype))

        target = self.head(trr_params, batch.next_obs, *graph)[2]  # G(o′, C_t), fixed
        _, valid = neighbourhood(*graph)
        trr = trr_loss(attention, target, valid, c.trr_direction)
        return loss + c.trr_weight * trr, (objective, trr)

    def update_critic(self, state: ParamAgentState, batch: Transition):
        targets = self.td_targets(state, batch)
        loss, grads = jax.value_and_grad(self.critic_loss)(state.critic, batch, targets)
        updates, opt = self.critic_opt.update(grads, state.critic_opt, state.critic)
        return state.replace(
            critic=optax.apply_updates(state.critic, updates), critic_opt=opt
        ), loss

    def update_actor(self, state: ParamAgentState, batch: Transition, key):
        trr_params = state.actor_target if self.config.trr_target == "target" else state.actor
        grad_fn = jax.value_and_grad(self.actor_loss, has_aux=True)
        (_, (objective, trr)), grads = grad_fn(
            state.actor, state.critic, batch, key, jax.lax.stop_gradient(trr_params)
        )
        updates, opt = self.actor_opt.update(grads, state.actor_opt, state.actor)
        actor = optax.apply_updates(state.actor, updates)
        return state.replace(actor=actor, actor_opt=opt), objective, trr

    def update(self, state: ParamAgentState, batch: Transition, key):
        """One gradient step: critic (Eq. 1), then the actor against the updated critic (Eq. 7),
        then soft target updates of both (τ)."""
        state, c_loss = self.update_critic(state, batch)
        state, a_loss, trr = self.update_actor(state, batch, key)
        tau = self.config.tau
        state = state.replace(
            actor_target=soft_update(state.actor_target, state.actor, tau),
            critic_target=soft_update(state.critic_target, state.critic, tau),
            steps=state.steps + 1,
        )
        return state, loss_row(c_loss, a_loss, trr)


@struct.dataclass
class DQNState:
    q: dict
    q_target: dict
    opt: optax.OptState
    steps: jax.Array


def discrete_actions(env, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """DQN's action set: (kind i32[A], param f32[A, P]), one action per distinct effect; each
    row of `param` is a whole HybridAction.param row (zeros outside the kind's columns).

    Each kind with a parameter gets `bins` evenly spaced values over each of its parameters'
    ranges (ends included; a kind with s numbers gets the bins^s grid); a kind without one
    appears once. The env's no-ops (`noop_param`: spread's no_action and its moves of magnitude
    0, engagement's accelerate 0 and turn 0) all do the same thing: the first is kept."""
    noop = np.asarray(env.noop_param, np.float64)
    low_all = np.asarray(env.param_low, np.float64)
    high_all = np.asarray(env.param_high, np.float64)
    kinds, params, have_noop = [], [], False
    for k in range(env.num_kinds):
        cols = env.param_slice(k)
        low, high = low_all[cols], high_all[cols]
        if env.kind_has_param[k]:
            axes = [np.linspace(lo, hi, bins) for lo, hi in zip(low, high)]
            values = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(low))
        else:
            values = low[None, :]
        for v in values:
            # linspace may miss the no-op by rounding; a grid step is ≥ range / (bins − 1)
            single = len(v) == 1 and not np.isnan(noop[k])
            close = single and abs(v[0] - noop[k]) <= 1e-6 * (high[0] - low[0])
            is_noop = single and (close or not env.kind_has_param[k])
            if is_noop and have_noop:
                continue
            have_noop |= is_noop
            row = np.zeros(env.param_dim)
            row[cols] = v
            kinds.append(k)
            params.append(row)
    return np.asarray(kinds, np.int32), np.asarray(params, np.float32).reshape(-1, env.param_dim)


class DQNAgent:
    """Parameter-shared DQN over the discretised hybrid action set, with the same exploration
    schedule, optimiser (critic step size) and soft target updates as P-DGN."""

    def __init__(self, config: TrainConfig, env):
        self.config, self.env = config, env
        kinds, params = discrete_actions(env, config.dqn_bins)
        self.action_kind, self.action_param = jnp.asarray(kinds), jnp.asarray(params)
        self.num_actions = len(kinds)
        self.q = QNetwork(self.num_actions, config.critic_hidden)
        self.opt = optimizer(config, step_sizes(config)[0])

    def init(self, key: jax.Array) -> DQNState:
        obs = jnp.zeros((self.env.num_agents, self.env.obs_dim), jnp.float32)
        q = self.q.init(key, obs)
        return DQNState(q=q, q_target=q, opt=self.opt.init(q), steps=jnp.zeros((), jnp.int32))

    def to_hybrid(self, action: jax.Array) -> HybridAction:
        return HybridAction(kind=self.action_kind[action], param=self.action_param[action])

    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy: bool):
        del neighbors, mask, env_state
        action = jnp.argmax(self.q.apply(state.q, obs), axis=-1).astype(jnp.int32)
        if not greedy:
            k_event, k_action = jax.random.split(key)
            n = action.shape[0]
            event = jax.random.uniform(k_event, (n,)) < epsilon
            action = jnp.where(
                event, jax.random.randint(k_action, (n,), 0, self.num_actions, jnp.int32), action
            )
        return self.to_hybrid(action), action

    def loss(self, q_params, q_target, batch: Transition) -> jax.Array:
        next_obs, _, _, discount = bootstrap(batch, self.config.gamma)
        next_q = jnp.max(self.q.apply(q_target, next_obs), axis=-1)
        targets = td_target(batch.reward, batch.terminal, next_q, discount)
        q = self.q.apply(q_params, batch.obs)
        q_taken = jnp.take_along_axis(q, batch.action[..., None], axis=-1)[..., 0]
        return critic_loss(q_taken, targets)

    def update(self, state: DQNState, batch: Transition, key):
        del key
        loss, grads = jax.value_and_grad(self.loss)(state.q, state.q_target, batch)
        updates, opt = self.opt.update(grads, state.opt, state.q)
        q = optax.apply_updates(state.q, updates)
        state = DQNState(
            q=q,
            q_target=soft_update(state.q_target, q, self.config.tau),
            opt=opt,
            steps=state.steps + 1,
        )
        return state, loss_row(critic=loss)


@struct.dataclass
class ScriptedState:
    steps: jax.Array


# fixed controllers by algorithm name: (module, function(env, env_state, key) -> HybridAction)
CONTROLLERS = {
    "os-scripted": ("envs_jax.scripted", "os_scripted_action"),
    "still": ("envs_jax.spread_scripted", "still_action"),
    "nearest-landmark": ("envs_jax.spread_scripted", "nearest_landmark_action"),
}


def controller(name: str):
    """The fixed controller `name` of CONTROLLERS: function(env, env_state, key) -> HybridAction."""
    import importlib

    module, function = CONTROLLERS[name]
    return getattr(importlib.import_module(module), function)


class ScriptedAgent:
    """A fixed controller of an env (CONTROLLERS: engagement's Olfati–Saber law, spread's stand
    still and nearest-landmark push), as an algorithm that never learns, so it runs through the
    same collection, evaluation and report. The config checks the env it needs (`envs` of
    pdgn_jax/algorithms.py) before a run directory exists."""

    def __init__(self, config: TrainConfig, env):
        self.config, self.env = config, env
        self.policy = controller(config.algo)

    def init(self, key: jax.Array) -> ScriptedState:
        del key
        return ScriptedState(steps=jnp.zeros((), jnp.int32))

    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy: bool):
        action = self.policy(self.env, env_state, key)
        return action, action.kind

    def update(self, state, batch, key):
        return state, loss_row()


class RandomAgent:
    """Uniform random kinds and parameters: the floor every learned policy must clear."""

    def __init__(self, config: TrainConfig, env):
        self.config, self.env = config, env

    def init(self, key: jax.Array) -> ScriptedState:
        del key
        return ScriptedState(steps=jnp.zeros((), jnp.int32))

    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy: bool):
        action = self.env.sample_action(key)
        return action, action.kind

    def update(self, state, batch, key):
        return state, loss_row()
