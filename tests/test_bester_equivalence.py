"""`bester-pdqn` / `bester-mpdqn` (pdgn_jax/learner/agents_bester.py) against cycraig/MP-DQN's own
PyTorch
agents, replayed from fixtures that benchmarks/record_pamdp_fixtures.py recorded from their code
(tests/fixtures/pamdp_original/, docs/pamdp-original.md): their initial weights go into our param
trees, their 10 batches through our update, and after every update our four networks' weights,
our Q loss and actor objective must be theirs; so must the greedy actions on 50 of their states,
before and after. No torch needed: the fixtures are plain .npz.

Per fixture: Platform's or Goal's observation and parameter shapes with their pass-through layer,
their step sizes, τ, γ and output initialisation, 16-wide networks, 32-transition batches, and a
clip_grad at which clipping binds in about half of the parameter network's updates (checked).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_jax
from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.agents_bester import BesterState
from pdgn_jax.learner.registry import make_agent
from pdgn_jax.learner.replay import Transition

FIXTURES = Path(__file__).parent / "fixtures" / "pamdp_original"
CASES = [(env, algo) for env in ("platform", "goal") for algo in ("pdqn", "mpdqn")]
UPDATES = 10
# Tolerances, float32 on both sides (PyTorch's kernels and float64 Adam bias corrections against
# XLA's and optax's float32 ones), each over all 10 updates of the 4 fixtures, measured largest
# error in brackets (docs/pamdp-original.md): a network's weights within 1e-5 of its largest
# weight (the bound) [1.6e-7]; a tensor's displacement from its initial weights within
# 2e-3 of theirs [6.0e-4], which is what the step sizes (1e-3 to 1e-5) moved, so that a wrong
# gradient cannot hide under the 1e-5; the Q loss and the actor objective within 1e-4 relative
# [9.2e-6, 1.9e-5]; greedy parameters within 1e-5 [see the doc], greedy kinds equal.
WEIGHT_RTOL, DISPLACEMENT_RTOL, LOSS_RTOL, X_ATOL = 1e-5, 2e-3, 1e-4, 1e-5


def load(env: str, algo: str) -> dict:
    with np.load(FIXTURES / f"{env}-{algo}.npz") as data:
        return {k: data[k] for k in data.files}


def our_agent(fix: dict):
    """Our agent with the recorded config, and its state holding their initial weights."""
    meta = json.loads(str(fix["meta"]))
    config = dataclasses.replace(
        TrainConfig(),
        env=meta["env"],
        algo=f"bester-{meta['algo']}",
        update_schedule="step",
        batch_size=meta["batch_size"],
        lr_critic=meta["learning_rate_actor"],  # their Q-network is the "actor"
        lr_actor=meta["learning_rate_actor_param"],
        lr_schedule="constant",
        tau=meta["tau_actor"],
        tau_actor=meta["tau_actor_param"],
        gamma=meta["gamma"],
        max_grad_norm=meta["clip_grad"],
        critic_hidden=(meta["hidden"],),
        policy_hidden=(meta["hidden"],),
        param_init=tuple(float(b) for b in fix["passthrough_bias"]),
        param_init_weights=tuple(tuple(float(w) for w in row) for row in fix["passthrough_weight"]),
    )
    config.validate()
    agent = make_agent(config, envs_jax.make(meta["env"]))
    critic, actor = critic_tree(fix, "q", 0), actor_tree(fix, "x", 0)
    state = BesterState(  # fresh Adam moments (zeros, count 0), as theirs
        critic=critic,
        actor=actor,
        critic_target=critic_tree(fix, "q_target", 0),
        actor_target=actor_tree(fix, "x_target", 0),
        critic_opt=agent.critic_opt.init(critic),
        actor_opt=agent.actor_opt.init(actor),
        noise=jnp.zeros((1, agent.env.param_dim), jnp.float32),
        steps=jnp.zeros((), jnp.int32),
    )
    return agent, state


def _dense(fix: dict, prefix: str, k: int) -> dict:
    # torch Linear: weight [out, in], y = x W^T + b; flax Dense: kernel [in, out]
    return {"kernel": fix[f"{prefix}.weight"][k].T, "bias": fix[f"{prefix}.bias"][k]}


def critic_tree(fix: dict, net: str, k: int) -> dict:
    """Their QActor / MultiPassQActor (layers.i over [state, x]) as our Critic's params."""
    n = sum(1 for key in fix if key.startswith(f"{net}/layers.") and key.endswith(".weight"))
    return {"params": {"q": {f"Dense_{i}": _dense(fix, f"{net}/layers.{i}", k) for i in range(n)}}}


def actor_tree(fix: dict, net: str, k: int) -> dict:
    """Their ParamActor (layers.i, then the output layer) as our parameter MLP's params; its
    frozen pass-through layer is our config (param_init, param_init_weights), checked equal."""
    n = sum(1 for key in fix if key.startswith(f"{net}/layers.") and key.endswith(".weight"))
    tree = {f"Dense_{i}": _dense(fix, f"{net}/layers.{i}", k) for i in range(n)}
    tree[f"Dense_{n}"] = _dense(fix, f"{net}/action_parameters_output_layer", k)
    passthrough = f"{net}/action_parameters_passthrough_layer"
    for part in ("weight", "bias"):  # their layer holds the float32 of their float64 numbers
        frozen = fix[f"passthrough_{part}"].astype(np.float32)
        np.testing.assert_array_equal(fix[f"{passthrough}.{part}"][k], frozen)
    return {"params": tree}


def batch(agent, fix: dict, k: int) -> Transition:
    """Their k-th batch as our Transition: one agent (N = 1), no graph, parameters in env units."""
    action = jnp.asarray(fix["batch/action"][k])
    size = action.shape[0]
    kind = action[:, :1].astype(jnp.int32)
    return Transition(
        obs=jnp.asarray(fix["batch/obs"][k])[:, None],
        action=kind,
        kind=kind,
        param=agent.to_env(action[:, None, 1:]),
        neighbors=jnp.zeros((size, 1, 0), jnp.int32),
        neighbor_mask=jnp.zeros((size, 1, 0), bool),
        reward=jnp.asarray(fix["batch/reward"][k]),
        next_obs=jnp.asarray(fix["batch/next_obs"][k])[:, None],
        terminal=jnp.asarray(fix["batch/terminal"][k][:, 0]) > 0,
    )


def worst(diff, scale) -> float:
    """max |diff| in units of max |scale|."""
    return float(np.max(np.abs(diff)) / max(float(np.max(np.abs(scale))), 1e-30))


def compare(state, fix: dict, k: int) -> list[str]:
    """The four networks after update k against theirs: what is off. Each network's weights
    within WEIGHT_RTOL of its largest weight; each tensor's displacement from the initial
    weights within DISPLACEMENT_RTOL of theirs, where it moved by more than a thousand float32
    ulps (the parameter target network, τ = 0.001, barely moves in 10 updates: its weights are
    checked, its displacement is rounding)."""
    problems = []
    for ours_tree, net, tree in (
        (state.critic, "q", critic_tree),
        (state.actor, "x", actor_tree),
        (state.critic_target, "q_target", critic_tree),
        (state.actor_target, "x_target", actor_tree),
    ):
        theirs, initial = tree(fix, net, k), tree(fix, net, 0)
        paths = [
            jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(theirs)[0]
        ]
        ours, theirs, initial = (
            [np.asarray(x) for x in jax.tree.leaves(t)] for t in (ours_tree, theirs, initial)
        )
        scale = max(float(np.max(np.abs(t))) for t in theirs)
        err = max(float(np.max(np.abs(o - t))) for o, t in zip(ours, theirs)) / scale
        if err > WEIGHT_RTOL:
            problems.append(f"update {k}: {net} off by {err:.2e} of its largest weight")
        for path, o, t, i in zip(paths, ours, theirs, initial):
            moved = t - i
            if np.max(np.abs(moved)) > 1e3 * np.finfo(np.float32).eps * np.max(np.abs(t)):
                drift = worst((o - i) - moved, moved)
                if drift > DISPLACEMENT_RTOL:
                    problems.append(f"update {k}: {net}{path} moved {drift:.2e} off theirs")
    return problems


def greedy(agent, state, obs):
    """Our greedy act on states f[S, 1, obs_dim] -> (kinds i32[S], x f[S, P] in [−1, 1])."""
    action, _ = agent.act(state, obs, None, None, None, jax.random.PRNGKey(0), 0.0, True)
    return action.kind[:, 0], agent.parameters(state.actor, obs)[:, 0]


def check_greedy(kinds, x, fix: dict, tag: str) -> list[str]:
    problems = []
    theirs = fix[f"{tag}/greedy_kind"]
    if not np.array_equal(kinds, theirs):
        differ = np.flatnonzero(np.asarray(kinds) != theirs)
        problems.append(f"{tag}: greedy kinds differ on states {differ.tolist()}")
    err = float(np.max(np.abs(np.asarray(x) - fix[f"{tag}/greedy_x"])))
    if err > X_ATOL:
        problems.append(f"{tag}: greedy parameters off by {err:.2e}")
    return problems


def replay(env: str, algo: str) -> list[str]:
    """The whole check of one fixture: -> what differs (empty when ours is theirs). One compiled
    program: the greedy acts, then the 10 updates (a scan over their batches), then again."""
    fix = load(env, algo)
    agent, state = our_agent(fix)
    batches = jax.tree.map(lambda *b: jnp.stack(b), *(batch(agent, fix, k) for k in range(UPDATES)))
    obs = jnp.asarray(fix["probe_states"])[:, None]  # 50 states, one agent each

    @jax.jit
    def run(state, batches):
        before = greedy(agent, state, obs)

        def step(state, b):
            state, losses = agent.update(state, b, jax.random.PRNGKey(0))
            return state, (state, losses)

        state, (states, losses) = jax.lax.scan(step, state, batches)
        return before, states, losses, greedy(agent, state, obs)

    before, states, losses, after = run(state, batches)
    problems = check_greedy(*before, fix, "init")
    for k in range(1, UPDATES + 1):
        for key, theirs in (("critic_loss", "critic_loss"), ("actor_loss", "actor_objective")):
            ours, theirs = float(losses[key][k - 1]), fix[theirs][k - 1]
            if abs(ours - theirs) > LOSS_RTOL * abs(theirs):
                problems.append(f"update {k}: {key} {ours:.8g}, theirs {theirs:.8g}")
        problems += compare(jax.tree.map(lambda x, k=k: x[k - 1], states), fix, k)
    return problems + check_greedy(*after, fix, "final")


@pytest.mark.parametrize("env,algo", CASES)
def test_our_update_is_their_update(env, algo):
    problems = replay(env, algo)
    assert not problems, f"{env} {algo}: {len(problems)} differences, first: " + "; ".join(
        problems[:4]
    )


@pytest.mark.parametrize("env,algo", CASES)
def test_the_fixtures_exercise_what_they_claim(env, algo):
    """Clipping binds in some updates and not in others; the batches hold terminal and
    non-terminal transitions; the greedy kinds are not all one kind, so that a mix-up of kinds
    would show (after the updates their P-DQN on Goal picks kick-to on every one of the
    recorder's 1400 candidate states, so there only the initial kinds are mixed)."""
    fix = load(env, algo)
    meta = json.loads(str(fix["meta"]))
    norms = fix["grad_norm"]  # [update, (Q-network, parameter network)], before clipping
    assert np.any(norms[:, 1] > meta["clip_grad"]) and np.any(norms[:, 1] < meta["clip_grad"])
    assert meta["inverting_gradients"] and not meta["zero_index_gradients"]
    assert fix["batch/terminal"].any() and not fix["batch/terminal"].all()
    assert len(set(fix["init/greedy_kind"].tolist())) >= 2
    assert len(set(fix["final/greedy_kind"].tolist())) >= (
        1 if (env, algo) == ("goal", "pdqn") else 2
    )
