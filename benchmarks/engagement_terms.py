"""Where an engagement policy's return comes from: Table 1's terms, one by one, per algorithm.

    .venv/bin/python benchmarks/engagement_terms.py runs/engagement-quick [--episodes 20]

For every run under the experiment directory (learners and `os-scripted`) and every seed, plays
`--episodes` greedy evaluation episodes (the trainer's own rollout: greedy kind, mean
parameters, no ε; keys PRNGKey(0 … episodes−1)), each from its run's latest checkpoint. Every
number counts the steps before a termination, as the episode reward does, and is a mean over
agents and episodes, then over seeds (± the std over seeds):
- each reward term of Table 1 (`info["r_*"]`), summed over the episode: they add up to the
  episode reward;
- D, the distance (m) to the assigned target's centre over the agent-steps with one, and the
  share of agent-steps within the fire range R_hit of it;
- "could hit": the share of agent-steps where the scripted controller would fire (a shot at the
  assigned target's centre hits by the env's own ray test, outside the clearance zone), how
  often the policy fires there, how many of its shots were taken there, and (P-DGN, P-DGN-R,
  P-DQN) how often its critic rates the controller's shot there (its greedy parameters, the aim
  φ at the target's centre) above its own greedy action; and what a hit pays there (Table 1's
  hit reward for the assigned target), where the policy fired and where it held;
- with `--fire-where-could`, each learner once more with the controller's fire decision
  (`FireWhereCould`: where the controller would fire, fire at the centre; else its own action):
  what its motion is worth with the controller's trigger;
- the steps before the end (every target destroyed, or the time limit);
- kinds and fire outcomes: shares of agent-steps; targets destroyed per episode; the share of
  episodes ended by destroying every target.
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax import HybridAction
from envs_jax.engagement import REWARD_TERMS
from envs_jax.engagement_rewards import hit_reward
from envs_jax.fire import HIT
from envs_jax.scripted import FIRE, os_scripted_action
from pdgn_jax.driver.rollout import restore_agent
from pdgn_jax.driver.runner import load_run_config
from pdgn_jax.learner.agents import ParamAgent
from pdgn_jax.learner.trainer import Trainer

TERMS = REWARD_TERMS  # Table 1, as info["r_*"]
OUTCOMES = ("hit", "fratricide", "miss")  # info["fire_outcome"] 1, 2, 3


def play(trainer: Trainer, agent, keys) -> dict:
    """Per-episode numbers (leading [E]) of the greedy policy."""
    env = trainer.env

    def ratio(num, den):
        """Σ num / Σ den, 0 where den is empty: a share, or a mean over den's agent-steps."""
        return jnp.sum(num) / jnp.maximum(jnp.sum(den), 1)

    def episode(key):
        traj, _, reward, extra = trainer.rollout(agent, key, 0.0, True, record=True)
        alive, info, state = extra["alive"], extra["info"], extra["next_state"]
        rows = alive[:, None]  # [T, 1] against [T, N]
        out = {"reward": reward}
        for term in TERMS:
            out[term] = jnp.mean(jnp.sum(info[term] * rows, 0))
        assigned = state.assignment >= 0
        target = jnp.take_along_axis(
            state.target_pos, jnp.maximum(state.assignment, 0)[..., None], axis=1
        )  # [T, N, 2]: the post-step assignment's target, where the approach term measures D
        dist = jnp.linalg.norm(state.agent_pos - target, axis=-1)
        counted = assigned & rows
        out["D"] = ratio(dist * counted, counted)
        near = counted & (dist <= env.config.hit_range)
        out["in_range"] = ratio(near, counted)
        steps = jnp.sum(alive) * env.num_agents
        for k, name in enumerate(env.kind_names):
            out[f"kind_{name}"] = jnp.sum((traj.kind == k) & rows) / steps
        for o, name in enumerate(OUTCOMES, start=1):
            out[name] = jnp.sum((info["fire_outcome"] == o) & rows) / steps
        # could: the controller would fire here (a shot at the assigned target's centre hits,
        # by the env's own ray test on the pre-step state, outside the clearance zone)
        scripted = jax.vmap(lambda st: os_scripted_action(env, st))(extra["state"])
        could = scripted.kind == FIRE
        if isinstance(trainer.agent, ParamAgent):  # what the critic says of the controller's shot
            q = trainer.agent.q_values(agent.critic, traj.obs, traj.param)  # [T, N, K]: greedy x
            aimed = traj.param.at[..., FIRE].set(scripted.param[..., FIRE])  # φ: the centre
            q_aimed = trainer.agent.q_values(agent.critic, traj.obs, aimed)[..., FIRE]
            prefer = (q_aimed > jnp.max(q, -1)) & could & rows
            out["prefer_aimed"] = ratio(prefer, could & rows)
        could, fired = could & rows, (traj.kind == FIRE) & rows
        out["could"] = jnp.sum(could) / steps
        out["fire_if_could"] = ratio(fired & could, could)
        out["could_if_fire"] = ratio(fired & could, fired)
        # what a hit would pay there (Table 1's azimuth-diversity reward, the assigned target)
        pays = jax.vmap(
            lambda st: hit_reward(
                jnp.full(st.assignment.shape, HIT),
                st.assignment,
                st.agent_pos,
                st.target_pos,
                st.assignment,
                jnp.asarray(env.config.demand),
                env.config.hit_scale,
            )
        )(extra["state"])
        for name, where in (("pays_fired", could & fired), ("pays_held", could & ~fired)):
            out[name] = ratio(pays * where, where)
        out["steps"] = jnp.sum(alive)
        out["destroyed"] = jnp.sum(info["targets_destroyed"] * alive)
        out["ended"] = ~alive[-1] | jnp.any(info["terminated"])
        return out

    return jax.vmap(episode)(keys)


class FireWhereCould:
    """A learner's greedy policy with the controller's fire decision: where the controller would
    fire, fire at the target's centre; elsewhere the learner's own action, kind and parameters."""

    def __init__(self, agent, env):
        self.inner, self.env = agent, env

    def act(self, state, obs, neighbors, mask, env_state, key, epsilon, greedy):
        action, _ = self.inner.act(state, obs, neighbors, mask, env_state, key, epsilon, greedy)
        scripted = os_scripted_action(self.env, env_state)
        could = scripted.kind == FIRE
        kind = jnp.where(could, FIRE, action.kind).astype(action.kind.dtype)
        aim = jnp.where(could, scripted.param[:, FIRE], action.param[:, FIRE])
        return HybridAction(kind=kind, param=action.param.at[:, FIRE].set(aim)), kind


def with_trigger(trainer: Trainer) -> Trainer:
    """A copy of `trainer` whose agent is FireWhereCould of its own (a copy, so that no compiled
    program of the original trainer's sees the wrapper)."""
    trainer = copy.copy(trainer)
    trainer.agent = FireWhereCould(trainer.agent, trainer.env)
    return trainer


def measure(run_dir: Path, episodes: int, fire_where_could: bool = False) -> tuple[str, dict]:
    """(the run's name, {name: f[seeds]}): each seed's mean over its episodes. The name is the
    run directory's (an experiment's: the algorithm), so that runs of one algorithm under
    different settings, linked side by side into one directory, stay apart."""
    config, seeds = load_run_config(run_dir)
    base = trainer = Trainer(config)
    algo = run_dir.name
    if fire_where_could:
        trainer = with_trigger(trainer)
        algo += " + fire where it could"
    run = jax.jit(lambda agent, keys: play(trainer, agent, keys))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(episodes))
    per_seed = []
    for seed in seeds:
        agent, _ = restore_agent(run_dir, base, seeds, seed)  # os-scripted too: its checkpoint
        per_seed.append({k: float(np.mean(v)) for k, v in jax.device_get(run(agent, keys)).items()})
    return algo, {k: np.array([s[k] for s in per_seed]) for k in per_seed[0]}


def _cell(v: np.ndarray, fmt: str) -> str:
    return f"{v.mean():{fmt}} ± {v.std(ddof=1):{fmt}}" if v.size > 1 else f"{v.mean():{fmt}}"


def table(results: dict[str, dict]) -> list[str]:
    algos = list(results)
    lines = ["| | " + " | ".join(algos) + " |", "|---|" + "---|" * len(algos)]
    rows = [("episode reward", "reward", ".1f"), ("steps before the end", "steps", ".1f")] + [
        (t, t, ".1f") for t in TERMS
    ]
    rows += [("D to the assigned target (m)", "D", ".2f"), ("within R_hit", "in_range", ".0%")]
    first = next(iter(results.values()))
    rows += [(k.removeprefix("kind_"), k, ".0%") for k in first if k.startswith("kind_")]
    rows += [(f"fire: {o}", o, ".1%") for o in OUTCOMES]
    rows += [
        ("could hit (the controller would fire)", "could", ".1%"),
        ("fires where it could", "fire_if_could", ".0%"),
        ("could, of its shots", "could_if_fire", ".0%"),
        ("where it could: Q(fire at the centre) > its greedy Q", "prefer_aimed", ".0%"),
        ("where it could and fired: what a hit pays", "pays_fired", ".2f"),
        ("where it could and held: what a hit would pay", "pays_held", ".2f"),
    ]
    rows += [("targets destroyed", "destroyed", ".2f"), ("all destroyed", "ended", ".0%")]
    for label, key, fmt in rows:  # "–": a number the run has not (no critic of x)
        cells = [_cell(results[a][key], fmt) if key in results[a] else "–" for a in algos]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", type=Path, help="an experiment directory (pdgn experiment)")
    parser.add_argument("--episodes", type=int, default=20, help="greedy episodes per seed")
    parser.add_argument(
        "--fire-where-could",
        action="store_true",
        help="also each learner with the controller's fire decision (FireWhereCould)",
    )
    args = parser.parse_args()
    runs = sorted(p.parent for p in args.experiment.glob("*/config.json"))
    results = dict(measure(run, args.episodes) for run in runs)
    if args.fire_where_could:
        for run in runs:
            if load_run_config(run)[0].learns:
                results.update([measure(run, args.episodes, fire_where_could=True)])
    print(f"greedy policies of {args.experiment}, {args.episodes} episodes per seed\n")
    print("\n".join(table(results)))


if __name__ == "__main__":
    main()
