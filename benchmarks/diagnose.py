"""Why a trained run's agents act as they do: critic against Monte-Carlo, Gaussian head, kinds,
the critic's slope in the parameters, and (spread) the nearest-landmark controller.

    .venv/bin/python benchmarks/diagnose.py RUN_DIR [--episodes 50] [--json OUT.json]

For every seed of a pdgn, pdgn-r or pdqn run (dqn: critic and kinds only), restores the latest
checkpoint's agent and plays `--episodes` episodes (keys PRNGKey(0 … E−1)) of two policies: the
greedy one (the trainer's evaluation: greedy kind, mean parameters, no ε) and the behaviour one
(Gaussian samples and ε-greedy at the ε of the checkpoint's last training episode).

The critic bootstraps at the time limit (it learns an infinite-horizon value), so a return-to-go
cut at the env's T steps is biased. Episodes are therefore played H steps past the time limit,
with H the smallest such that γ^H ≤ 0.05, and every measurement uses only the steps t < T (the
states a normal episode visits; the env's observation does not show the time): each of them has
≥ H steps of real return after it, or a true termination. On greedy episodes Q of the taken
action should match G; on behaviour episodes Q (which assumes the greedy policy afterwards) may
differ by what exploration costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax import HybridAction
from envs_jax.core import ConfigError
from pdgn_jax.driver.rollout import restore_agent
from pdgn_jax.driver.runner import load_run_config
from pdgn_jax.errors import UserError
from pdgn_jax.learner.agents import ParamAgent
from pdgn_jax.learner.networks import policy
from pdgn_jax.learner.schedules import epsilon as epsilon_schedule
from pdgn_jax.learner.trainer import Trainer

TOL = 0.05  # γ^H ≤ TOL: what a return-to-go over H steps may miss of the value, relatively
NEAR = 0.05  # "at a bound": log_std within this of its clip; x within this share of its range


def horizon(gamma: float, tol: float = TOL) -> int:
    """The smallest H with γ^H ≤ tol (γ = 0.9: H = 29)."""
    return math.ceil(math.log(tol) / math.log(gamma) - 1e-9)


def returns_to_go(reward: jax.Array, alive: jax.Array, gamma: float) -> jax.Array:
    """G_t = Σ_j γ^j r_{t+j} over the steps before a termination: reward f[T, N] (the stored
    reward), alive bool[T] -> f[T, N]."""

    def back(g, r):
        g = r + gamma * g
        return g, g

    _, g = jax.lax.scan(back, jnp.zeros_like(reward[0]), reward * alive[:, None], reverse=True)
    return g


def own_slopes(agent: ParamAgent, critic, obs: jax.Array, x: jax.Array) -> jax.Array:
    """dQ_k/dx_p for every parameter column p of kind k, in env units: f[..., P]. Agents' rows
    are independent in the critic, so the gradient of the sum over rows is each row's own."""
    columns = []
    for p, k in enumerate(agent.env.param_kind):
        grad = jax.grad(lambda x, k=k: jnp.sum(agent.q_values(critic, obs, x)[..., k]))(x)
        columns.append(grad[..., p])
    return jnp.stack(columns, -1)


def actor_slopes(agent: ParamAgent, critic, obs: jax.Array, mean: jax.Array) -> jax.Array:
    """d Σ_k Q_k(o, x(mean)) / d mean_p at the greedy x (Eq. 7's objective, as the actor's ascent
    direction; every kind's Q pulls on every column): f[..., P]."""
    squash = policy(mean, jnp.zeros_like(mean), agent.low, agent.high)[1]
    return jax.grad(lambda m: jnp.sum(agent.q_values(critic, obs, squash.forward(m))))(mean)


def controller_action(agent: ParamAgent, env_state, greedy_x: jax.Array):
    """The nearest-landmark controller's (kind i32[N], x f[N, P]): its own kind's columns, the
    greedy x elsewhere, so that Q sees the controller's action differ from the greedy one only
    in what the env reads (a critic without multipass also looks at the other columns)."""
    from envs_jax.spread_scripted import nearest_landmark_action

    action = nearest_landmark_action(agent.env, env_state)
    own = jnp.asarray(agent.env.param_kind)[None, :] == action.kind[:, None]
    return action.kind, jnp.where(own, action.param, greedy_x)


def make_measure(trainer: Trainer, steps: int):
    """A jitted (agent, keys u32[E, 2], ε, greedy) -> per-step arrays with leading [E, steps]:
    `trainer` plays the episodes (built with the extended horizon), `steps` is the env's T."""
    agent, env, gamma = trainer.agent, trainer.env, trainer.config.gamma
    params = isinstance(agent, ParamAgent)

    def episode(state, key, epsilon, greedy):
        traj, valid, _, extra = trainer.rollout(state, key, epsilon, greedy, record=True)
        g = returns_to_go(traj.reward, extra["alive"], gamma)
        cut = jax.tree.map(lambda a: a[:steps], (traj, valid, g, extra["state"]))
        traj, valid, g, env_state = cut
        obs, kind = traj.obs, traj.kind
        _, clipped = jax.vmap(env.clip_params)(HybridAction(kind=kind, param=traj.param))
        out = {"valid": valid, "G": g, "kind": kind, "param": clipped}
        if not params:  # DQN: Q of the taken discrete action
            q = agent.q.apply(state.q, obs)
            out["Q"] = jnp.take_along_axis(q, traj.action[..., None], -1)[..., 0]
            return out
        q = agent.q_values(state.critic, obs, traj.param)
        out["Q"] = jnp.take_along_axis(q, kind[..., None], -1)[..., 0]
        mean, log_std, _ = agent.actor.apply(state.actor, obs, traj.neighbors, traj.neighbor_mask)
        x, _ = agent.parameters(state.actor, obs, traj.neighbors, traj.neighbor_mask)
        out |= {"log_std": log_std, "mean": mean, "x": x}
        out["slope"] = own_slopes(agent, state.critic, obs, x)
        out["actor_slope"] = actor_slopes(agent, state.critic, obs, mean)
        if env.name == "spread":
            k_c, x_c = jax.vmap(lambda s, x: controller_action(agent, s, x))(env_state, x)
            q_c = agent.q_values(state.critic, obs, x_c)
            out["Q_controller"] = jnp.take_along_axis(q_c, k_c[..., None], -1)[..., 0]
            out["Q_greedy"] = jnp.max(agent.q_values(state.critic, obs, x), -1)
        return out

    @jax.jit
    def measure(state, keys, epsilon):
        return {
            name: jax.vmap(lambda k, g=greedy: episode(state, k, epsilon, g))(keys)
            for name, greedy in (("greedy", True), ("behaviour", False))
        }

    return measure


def column_names(env) -> list[str]:
    """One label per parameter column: the kind's name (with [i] where a kind has several),
    marked "unused" for a kind the env runs without its parameter (the critic still sees it)."""
    return [
        (name if size == 1 else f"{name}[{i}]") + ("" if used else " (unused)")
        for name, size, used in zip(env.kind_names, env.param_sizes, env.kind_has_param)
        for i in range(size)
    ]


def _mean(a: np.ndarray) -> float:
    return float(a.mean()) if a.size else float("nan")


def summarise(env, config, m: dict) -> dict:
    """One policy's numbers from its per-step arrays (numpy), over the agent-steps t < T before a
    termination."""
    rows = np.broadcast_to(m["valid"][..., None], m["kind"].shape)  # [E, T, N]
    q, g = m["Q"][rows], m["G"][rows]
    out = {
        "critic": {
            "mean_Q": float(q.mean()),
            "mean_G": float(g.mean()),
            "mean_Q_minus_G": float((q - g).mean()),
            "corr": float(np.corrcoef(q, g)[0, 1]),
            "agent_steps": int(q.size),
        }
    }
    kind, param = m["kind"][rows], m["param"][rows]
    out["kinds"] = {}
    for k, name in enumerate(env.kind_names):
        chosen = kind == k
        columns = param[chosen][:, env.param_slice(k)]
        value = _mean(columns) if env.kind_has_param[k] else float("nan")  # else: env ignores it
        out["kinds"][name] = {"share": float(chosen.mean()), "mean_param": float(value)}
    if "log_std" not in m:
        return out
    low, high = np.asarray(env.param_low), np.asarray(env.param_high)
    log_std, mean, x = m["log_std"][rows], m["mean"][rows], m["x"][rows]
    slope, actor = m["slope"][rows], m["actor_slope"][rows]
    near = NEAR * (high - low)
    out["head"], out["slope"] = {}, {}
    for p, name in enumerate(column_names(env)):
        s = log_std[:, p]
        out["head"][name] = {
            "log_std_mean": float(s.mean()),
            "log_std_min": float(s.min()),
            "log_std_max": float(s.max()),
            "at_log_std_min": float(np.mean(s <= config.log_std_min + NEAR)),
            "at_log_std_max": float(np.mean(s >= config.log_std_max - NEAR)),
            "mean_mean": float(mean[:, p].mean()),
            "x_mean": float(x[:, p].mean()),
            "x_near_low": float(np.mean(x[:, p] <= low[p] + near[p])),
            "x_near_high": float(np.mean(x[:, p] >= high[p] - near[p])),
        }
        out["slope"][name] = {
            "dQ_dx": float(slope[:, p].mean()),
            "dQ_dx_positive": float(np.mean(slope[:, p] > 0)),
            "dQ_dx_chosen": _mean(slope[kind == env.param_kind[p], p]),  # where k is taken
            "dQ_dx_chosen_positive": _mean(slope[kind == env.param_kind[p], p] > 0),
            "actor_grad": float(actor[:, p].mean()),
            "actor_grad_positive": float(np.mean(actor[:, p] > 0)),
        }
    if "Q_controller" in m:
        q_c, q_g = m["Q_controller"][rows], m["Q_greedy"][rows]
        out["controller"] = {
            "mean_Q_controller": float(q_c.mean()),
            "mean_Q_greedy": float(q_g.mean()),
            "prefers_controller": float(np.mean(q_c > q_g)),
        }
    return out


def diagnose(run_dir: Path, episodes: int) -> dict:
    """Every seed's numbers for both policies, with the settings they were measured under."""
    config, seeds = load_run_config(run_dir)
    if config.algo not in ("pdgn", "pdgn-r", "pdqn", "dqn"):
        raise UserError(f"diagnose reads pdgn, pdgn-r, pdqn or dqn runs, not {config.algo!r}")
    steps, h = Trainer(config).env.max_steps, horizon(config.gamma)
    longer = {**dict(config.env_overrides), "max_steps": steps + h}
    trainer = Trainer(dataclasses.replace(config, env_overrides=tuple(sorted(longer.items()))))
    measure = make_measure(trainer, steps)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(episodes))
    result = {"run": str(run_dir), "algo": config.algo, "env": config.env, "episodes": episodes}
    result |= {"gamma": config.gamma, "T": steps, "H": h, "seeds": {}}
    for seed in seeds:
        agent, ckpt = restore_agent(run_dir, trainer, seeds, seed)
        eps = float(epsilon_schedule(config, max(ckpt - 1, 0)))
        m = jax.tree.map(np.asarray, jax.device_get(measure(agent, keys, eps)))
        per = {name: summarise(trainer.env, config, m[name]) for name in m}
        result["seeds"][str(seed)] = {"checkpoint": ckpt, "epsilon": eps, **per}
    return result


F, PCT = "{:.3f}".format, "{:.0%}".format
# measurement -> (title, [(header, key, format)]); those in PER_COLUMN have a row per column
SECTIONS = {
    "critic": ("1. Critic vs Monte-Carlo (taken actions, stored rewards)", [
        ("mean Q", "mean_Q", F), ("mean G", "mean_G", F), ("mean Q − G", "mean_Q_minus_G", F),
        ("corr(Q, G)", "corr", F), ("agent-steps", "agent_steps", str)]),
    "head": (f"2. Gaussian head (at a bound: within {NEAR}; near an end: {NEAR:.0%} of range)", [
        ("log_std mean", "log_std_mean", F), ("min", "log_std_min", F), ("max", "log_std_max", F),
        ("at min", "at_log_std_min", PCT), ("at max", "at_log_std_max", PCT),
        ("pre-squash mean", "mean_mean", F), ("x mean", "x_mean", F),
        ("x near low", "x_near_low", PCT), ("x near high", "x_near_high", PCT)]),
    "kinds": ("3. Kinds (share of agent-steps, mean clipped parameter when chosen)", [
        ("share", "share", PCT), ("mean param", "mean_param", F)]),
    "slope": ("4. Slopes at the greedy x (env units; dΣQ/d mean: the actor's ascent)", [
        ("dQ_k/dx_k", "dQ_dx", F), ("> 0", "dQ_dx_positive", PCT),
        ("dQ_k/dx_k where k taken", "dQ_dx_chosen", F), ("> 0", "dQ_dx_chosen_positive", PCT),
        ("dΣQ/d mean", "actor_grad", F), ("> 0", "actor_grad_positive", PCT)]),
    "controller": ("5. Nearest-landmark controller vs greedy action, by the critic", [
        ("mean Q controller", "mean_Q_controller", F), ("mean Q greedy", "mean_Q_greedy", F),
        ("critic prefers controller", "prefers_controller", PCT)]),
}  # fmt: skip
PER_COLUMN = ("head", "kinds", "slope")


def tables(result: dict) -> list[str]:
    """The markdown tables, one per measurement, rows by seed and policy (and column)."""
    seeds = result["seeds"].items()
    info = ", ".join(
        f"seed {s}: checkpoint {d['checkpoint']}, ε {d['epsilon']:.3f}" for s, d in seeds
    )
    g, h = result["gamma"], result["H"]
    out = [
        f"## {result['run']} ({result['env']}/{result['algo']}), {result['episodes']} episodes "
        f"per seed and policy; {info}",
        f"\nSteps t < T = {result['T']} of episodes played H = {h} steps past the time limit "
        f"(γ = {g}, γ^H = {g**h:.3f}).",
    ]
    for section, (title, columns) in SECTIONS.items():
        rows = []
        for seed, per in seeds:
            for name in ("greedy", "behaviour"):
                values = per[name].get(section)
                if values is None:
                    continue
                nested = section in PER_COLUMN
                for label, v in values.items() if nested else [(None, values)]:
                    cells = [seed, name, *([label] if nested else [])]
                    cells += ["nan" if v[k] != v[k] else fmt(v[k]) for _, k, fmt in columns]
                    rows.append("| " + " | ".join(map(str, cells)) + " |")
        if rows:
            column = ["kind" if section == "kinds" else "column"] if section in PER_COLUMN else []
            head = ["seed", "policy", *column, *(c[0] for c in columns)]
            out += [f"\n### {title}\n", "| " + " | ".join(head) + " |"]
            out += ["|" + " --- |" * len(head), *rows]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="a run directory (pdgn train)")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per seed and policy")
    parser.add_argument("--json", type=Path, help="also write every number here")
    args = parser.parse_args(argv)
    try:
        if args.episodes < 1:
            raise UserError(f"--episodes {args.episodes}: need at least 1")
        result = diagnose(args.run_dir, args.episodes)
    except (UserError, ConfigError) as e:
        print(f"diagnose: error: {e}", file=sys.stderr)
        return 2
    print("\n".join(tables(result)))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
