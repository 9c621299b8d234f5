"""*Our* agent in their loop, on their env: the agent-side ablation of
benchmarks/pamdp_original.py (`train --our-agent`; docs/pamdp-original.md).

Not project code and not run on its own: `pamdp_original.py train` imports it with the flag.
Their run script's loop, env, wrappers, ε schedule (their `end_episode`), replay memory (their
`Memory`, sampled with their RandomState) and update timing (their `step`: one update per env
step once 500 transitions are stored) drive our `bester-mpdqn` agent
(pdgn_jax/learner/agents_bester.py, the `paper` preset's settings): its networks and their
initialisation, its acting (`explore`: OU + ε, with JAX keys) and its update (jitted). So what
differs from their run is our agent alone; what differs from our trainer's run is their loop
around it. Needs the hybrid venv (make install-hybrid).
"""

from __future__ import annotations

import numpy as np
from pamdp_our_env import HostJax  # this file's folder is on sys.path: the script's own


def jax_tree_shapes(tree):
    import jax

    return jax.tree.map(lambda a: tuple(a.shape), tree)


def _networks(agent, q_module, x_module):
    """(critic, actor) flax params from their Q- and parameter-network modules (torch Linear
    [out, in] -> flax Dense kernel [in, out]); the pass-through is config on our side, and
    theirs must be the same (checked)."""
    import jax.numpy as jnp

    q = {k: v.detach().numpy() for k, v in q_module.state_dict().items()}
    x = {k: v.detach().numpy() for k, v in x_module.state_dict().items()}
    bias = x["action_parameters_passthrough_layer.bias"]
    np.testing.assert_allclose(bias, np.asarray(agent.pass_b), rtol=1e-6)
    return _critic_tree(q, jnp.asarray), _actor_tree(x, jnp.asarray)


def _dense(d: dict, prefix: str, leaf) -> dict:
    return {"kernel": leaf(d[f"{prefix}.weight"].T), "bias": leaf(d[f"{prefix}.bias"])}


def _critic_tree(q: dict, leaf) -> dict:
    """Their Q-network's state dict (or per-parameter moments, by the same names) as our tree."""
    return {"params": {"q": {f"Dense_{i}": _dense(q, f"layers.{i}", leaf) for i in (0, 1)}}}


def _actor_tree(x: dict, leaf) -> dict:
    """Their parameter network's (the frozen pass-through left out) as our tree."""
    out = "action_parameters_output_layer"
    return {"params": {"Dense_0": _dense(x, "layers.0", leaf), "Dense_1": _dense(x, out, leaf)}}


def _same_shapes(a, b) -> bool:
    return jax_tree_shapes(a) == jax_tree_shapes(b)


def their_weights(agent, state, theirs):
    """`state` (our BesterAgent's) with their agent's Q- and parameter-network weights as they
    are now. Targets = online, as at their start. Also used by pamdp_replay.py."""
    critic, actor = _networks(agent, theirs.actor, theirs.actor_param)
    assert _same_shapes(critic, state.critic) and _same_shapes(actor, state.actor)
    return state.replace(critic=critic, actor=actor, critic_target=critic, actor_target=actor)


def their_whole_state(agent, state, theirs):
    """`state` with everything their agent learns with (pamdp_replay.their_state): the four
    networks, both Adams' first and second moments and step count, the OU process, the number
    of updates. Their Adam's step is per parameter; all of them must agree (one count here)."""
    import jax.numpy as jnp

    critic, actor = _networks(agent, theirs.online.actor, theirs.online.actor_param)
    critic_t, actor_t = _networks(agent, theirs.target.actor, theirs.target.actor_param)

    def adam(opt_state, moments, tree):
        if not moments:  # no update yet: Adam as it starts
            assert theirs.updates == 0
            return opt_state
        counts = {t for _, _, t in moments.values()}
        if len(counts) != 1:
            raise ValueError(f"their Adam steps differ between parameters: {sorted(counts)}")
        (count,) = counts
        m = {k: v[0] for k, v in moments.items()}
        v = {k: v[1] for k, v in moments.items()}
        # the parameter network's moments have no pass-through entries (it is frozen)
        mu, nu = (tree(d, jnp.asarray) for d in (m, v))
        clip, (adam_state, schedule) = opt_state
        assert _same_shapes(mu, adam_state.mu) and _same_shapes(nu, adam_state.nu)
        n = jnp.asarray(count, adam_state.count.dtype)
        adam_state = adam_state._replace(count=n, mu=mu, nu=nu)
        return (clip, (adam_state, schedule._replace(count=n)))

    for moments in (theirs.critic_adam, theirs.actor_adam):
        assert all(t == theirs.updates for _, _, t in moments.values())
    return state.replace(
        critic=critic,
        actor=actor,
        critic_target=critic_t,
        actor_target=actor_t,
        critic_opt=adam(state.critic_opt, theirs.critic_adam, _critic_tree),
        actor_opt=adam(state.actor_opt, theirs.actor_adam, _actor_tree),
        noise=jnp.asarray(theirs.noise, state.noise.dtype).reshape(state.noise.shape),
        steps=jnp.asarray(theirs.updates, state.steps.dtype),
    )


class OurAgent(HostJax):
    """Their agent's interface as their loop and evaluate() use it, over our BesterAgent."""

    BUILT = ("batch_size", "agent", "Transition", "_explore", "_greedy", "_update", "_from_env")

    def __init__(self, seed: int, opts: dict, theirs=None):
        self.seed, self.opts = seed, opts
        self.epsilon, self.epsilon_final = 1.0, opts["epsilon_final"]
        self.epsilon_initial, self.epsilon_steps = 1.0, opts["epsilon_steps"]
        self.np_random = np.random.RandomState(seed)  # replay indices, as theirs
        self.noise = True  # their evaluate() sets None: greedy, no OU
        self._step, self._episode, self.loss_func = 0, 0, None
        self._build()
        import jax
        from agents.memory.memory import Memory

        self.state = self.agent.init(jax.random.PRNGKey(seed))
        if theirs is not None:
            self.state = their_weights(self.agent, self.state, theirs)
        self.key = np.asarray(jax.random.key_data(jax.random.PRNGKey(seed + 7_777_777)))
        self.replay_memory = Memory(opts["replay_memory_size"], (9,), (4,), next_actions=False)

    def _build(self):
        import jax

        import envs_jax
        from pdgn_jax.config import resolve
        from pdgn_jax.learner.registry import make_agent
        from pdgn_jax.learner.replay import Transition

        config = resolve("platform", "bester-mpdqn", "paper")
        for ours, theirs in (("batch_size", "batch_size"), ("gamma", "gamma")):
            assert getattr(config, ours) == self.opts[theirs], (ours, theirs)
        self.batch_size = config.batch_size
        self.agent = make_agent(config, envs_jax.make("platform"))
        self.Transition = Transition
        self._explore = jax.jit(
            lambda st, obs, k, e: self.agent.explore(st, obs, None, None, None, k, e)
        )
        self._greedy = jax.jit(
            lambda st, obs, k: self.agent.act(st, obs, None, None, None, k, 0.0, True)[0]
        )
        self._update = jax.jit(self.agent.update)
        self._from_env = jax.jit(self.agent.from_env)

    def start_episode(self):
        pass

    def end_episode(self):  # their PDQNAgent.end_episode: ε linear per episode
        self._episode += 1
        ep = self._episode
        if ep < self.epsilon_steps:
            frac = ep / self.epsilon_steps
            self.epsilon = self.epsilon_initial - (self.epsilon_initial - self.epsilon_final) * frac
        else:
            self.epsilon = self.epsilon_final

    def act(self, state):
        """-> (kind, its parameters, all parameters), in [−1, 1] units as theirs."""
        import jax.numpy as jnp

        obs = jnp.asarray(state, jnp.float32)[None, :]
        if self.noise is None and self.epsilon == 0.0:  # their evaluate()
            action = self._greedy(self.state, obs, self._next_key())
        else:
            action, _, self.state = self._explore(
                self.state, obs, self._next_key(), jnp.float32(self.epsilon)
            )
        kind = int(action.kind[0])
        x = np.asarray(self._from_env(action.param))[0].astype(np.float32)
        return kind, x[kind : kind + 1], x

    def step(self, state, action, reward, next_state, next_action, terminal, time_steps=1):
        kind, all_params = action
        self._step += 1
        flat = np.concatenate(([kind], all_params)).ravel()
        self.replay_memory.append(state, flat, reward, next_state, terminal=terminal)
        if self._step >= self.batch_size and self._step >= self.opts["initial_memory_threshold"]:
            self._optimize()

    def _optimize(self):
        import jax.numpy as jnp

        s, a, r, s2, t = self.replay_memory.sample(self.batch_size, random_machine=self.np_random)
        kind = jnp.asarray(a[:, 0].astype(np.int32))[:, None]
        param = self.agent.to_env(jnp.asarray(a[:, 1:], jnp.float32))[:, None, :]
        b = s.shape[0]
        batch = self.Transition(
            obs=jnp.asarray(s, jnp.float32)[:, None, :],
            action=kind,
            kind=kind,
            param=param,
            neighbors=jnp.zeros((b, 1, 0), jnp.int32),
            neighbor_mask=jnp.zeros((b, 1, 0), bool),
            reward=jnp.asarray(r, jnp.float32).reshape(b, 1),
            next_obs=jnp.asarray(s2, jnp.float32)[:, None, :],
            terminal=jnp.asarray(t.reshape(b) > 0.5),
        )
        self.state, row = self._update(self.state, batch, self._next_key())
        if self.loss_func is not None:
            self.loss_func.values.append(float(row["critic_loss"]))
