"""Every random key our training loop draws with, logged and checked for reuse: the part of
issue 19's "why" that the replay (pamdp_replay.py) cannot see, since it hands our loop their
draws instead of ours.

Not project code: a diagnosis script. It trains ENV with ALGO (the `paper` preset; the
"step" schedule runs as in production, every seed in lock step, step_chunk.py) for a few
episodes, with the functions that draw wrapped so that each call also logs its key
(jax.debug.callback, outside the arithmetic): the ε coin and random kind
(exploration.epsilon_greedy as the agent calls it), the OU draw (BesterAgent.explore), the env
noise (platform.noise_draws) and the replay indices (step_schedule.sample), in training and in
the evaluations. Then it counts the keys per site and any key used twice: within a site,
across sites, across seeds. A reused key means two draws that should be independent are the
same numbers (the laws of each draw on its own, which tests check, would not show it).

    .venv/bin/python benchmarks/key_audit.py --seeds 3 --episodes 200
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter, defaultdict

import numpy as np


def audit(env_name: str, algo: str, seeds: list[int], episodes: int) -> dict:
    """{(site, seed): key data [calls, 2]}: each seed trained alone (one lane: no masked steps,
    whose discarded draws would repeat a key), evaluations of one episode (the same reason),
    one compiled program for all seeds."""
    import jax

    import envs_jax.platform as platform
    import pdgn_jax.learner.agents_bester as agents_bester
    import pdgn_jax.learner.step_schedule as step_schedule
    from pdgn_jax.config import resolve
    from pdgn_jax.learner.trainer import Trainer

    log = defaultdict(list)  # site -> key data, one row per call

    def logged(site, key):
        jax.debug.callback(
            lambda k: log[site].append(np.asarray(k).copy()), jax.random.key_data(key)
        )

    eps0, noise0, sample0 = agents_bester.epsilon_greedy, platform.noise_draws, step_schedule.sample
    explore0 = agents_bester.BesterAgent.explore

    def eps_greedy(key, *a, **k):
        logged("epsilon_greedy", key)
        return eps0(key, *a, **k)

    def noise(key, *a, **k):
        logged("env noise", key)
        return noise0(key, *a, **k)

    def sample(buffer, key, batch_size):
        logged("replay sample", key)
        return sample0(buffer, key, batch_size)

    def explore(self, state, obs, neighbors, mask, env_state, key, epsilon):
        logged("explore (OU)", key)
        return explore0(self, state, obs, neighbors, mask, env_state, key, epsilon)

    patches = [
        (agents_bester, "epsilon_greedy", eps_greedy),
        (platform, "noise_draws", noise),
        (step_schedule, "sample", sample),
        (agents_bester.BesterAgent, "explore", explore),
    ]
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    for owner, name, new in patches:
        setattr(owner, name, new)
    try:
        one = dict(episodes=episodes, eval_episodes=1, final_eval_episodes=1)
        trainer = Trainer(resolve(env_name, algo, "paper", one))
        train = jax.jit(trainer.train_chunk, static_argnums=1)
        keys = {}
        for seed in seeds:
            log.clear()
            _, metrics = train(trainer.init([seed]), episodes)
            jax.block_until_ready(metrics)
            jax.effects_barrier()
            for site, rows in log.items():
                keys[site, seed] = np.stack(rows).reshape(-1, rows[0].shape[-1])
    finally:
        for owner, name, old in originals:
            setattr(owner, name, old)
    return keys


def reuse(keys: dict) -> list[str]:
    """Lines: per site, the calls over all seeds and the keys used more than once (within a
    seed); then keys shared between sites or between seeds."""
    out, owners = [], defaultdict(set)
    for site in sorted({site for site, _ in keys}):
        calls = twice = 0
        for (s, seed), rows in keys.items():
            if s != site:
                continue
            counts = Counter(map(bytes, rows))
            calls += len(rows)
            twice += sum(c for c in counts.values() if c > 1)
            for k in counts:
                owners[k].add((site, seed))
        out.append(f"{site}: {calls} calls, {twice} of them with a key used twice")
    across_sites = sum(len({site for site, _ in o}) > 1 for o in owners.values())
    across_seeds = sum(len({seed for _, seed in o}) > 1 for o in owners.values())
    out.append(f"keys used at two sites: {across_sites}; keys used by two seeds: {across_seeds}")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="platform", help="platform (the wrapped env noise is its)")
    p.add_argument("--algo", default="bester-mpdqn", help="bester-mpdqn or bester-pdqn")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--episodes", type=int, default=200)
    args = p.parse_args(argv)
    if args.env != "platform" or not args.algo.startswith("bester-"):
        print("key_audit: wraps Platform's env noise and BesterAgent's draws only", file=sys.stderr)
        return 2
    keys = audit(args.env, args.algo, list(range(args.seeds)), args.episodes)
    print(f"{args.env}/{args.algo} (paper), seeds 0-{args.seeds - 1}, {args.episodes} episodes")
    for line in reuse(keys):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
