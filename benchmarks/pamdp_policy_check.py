"""The original's learned MP-DQN policy in their env and in ours: does our Platform port agree
under a learned closed-loop policy (docs/pamdp-original.md)? Not project code; two steps, each
in its own venv:

    # 1. their agent from a checkpoint of benchmarks/pamdp_original.py, greedy in their env
    .venv-orig/bin/python benchmarks/pamdp_policy_check.py export \\
        runs/pamdp-original/platform/seed-0 --out runs/policy-check/platform-seed-0.npz
    # 2. the same weights in our bester-mpdqn, greedy in our env; both return samples compared
    .venv/bin/python benchmarks/pamdp_policy_check.py compare runs/policy-check/platform-seed-0.npz

Step 1 needs the checkouts (MPDQN_REPO, GYM_PLATFORM_REPO) and a run with a checkpoint.pkl (one
stopped by --stop-at, or still going).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EPISODES = 1000


def export(args) -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    import pamdp_original as P

    try:
        P.enter(args, ("mpdqn", "gym_platform"))
    except P.Problem as e:
        print(f"pamdp_policy_check: {e}", file=sys.stderr)
        return 2
    import numpy as np

    path = Path(args.run) / "checkpoint.pkl"
    if not path.is_file():
        print(f"pamdp_policy_check: {path}: no checkpoint", file=sys.stderr)
        return 2
    saved = P.load_checkpoint(path)
    agent, domain = saved["agent"], saved["domain"]
    out = {f"q/{k}": v.numpy() for k, v in agent.actor.state_dict().items()}
    out.update({f"x/{k}": v.numpy() for k, v in agent.actor_param.state_dict().items()})
    domain.eval_raw.np_random = np.random.RandomState(args.seed)
    domain.eval_raw._update_seeds()
    agent.epsilon, agent.noise = 0.0, None
    returns = [P.episode(domain, agent, learn=False, reward_scale=1.0)[0] for _ in range(EPISODES)]
    out["returns"], out["episode"] = np.array(returns), np.array(saved["episode"])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.out, **out)
    print(
        f"{path} (episode {saved['episode']}): their env, greedy, {EPISODES} episodes: "
        f"mean return {np.mean(returns):.4f} -> {args.out}"
    )
    return 0


def compare(args) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from scipy.stats import ks_2samp

    import envs_jax
    from pdgn_jax.config import resolve
    from pdgn_jax.learner.registry import make_agent

    data = dict(np.load(args.exported))

    def dense(prefix):  # torch Linear [out, in] -> flax Dense kernel [in, out]
        return {"kernel": data[f"{prefix}.weight"].T, "bias": data[f"{prefix}.bias"]}

    config = resolve("platform", "bester-mpdqn", "paper")
    env = envs_jax.make("platform")
    agent = make_agent(config, env)
    passthrough = data["x/action_parameters_passthrough_layer.bias"]
    np.testing.assert_allclose(passthrough, np.asarray(agent.pass_b), rtol=1e-6)
    state = agent.init(jax.random.PRNGKey(0)).replace(
        critic={"params": {"q": {"Dense_0": dense("q/layers.0"), "Dense_1": dense("q/layers.1")}}},
        actor={
            "params": {
                "Dense_0": dense("x/layers.0"),
                "Dense_1": dense("x/action_parameters_output_layer"),
            }
        },
    )

    def episode(key):
        obs, s = env.reset(key)

        def body(carry, k):
            obs, s, ret, done = carry
            action, _ = agent.act(state, obs, None, None, None, k, 0.0, True)
            obs, s, reward, ends, _ = env.step(k, s, action)
            return (obs, s, ret + jnp.where(done, 0.0, reward[0]), done | ends), None

        init = (obs, s, jnp.zeros(()), jnp.zeros((), bool))
        (_, _, ret, _), _ = jax.lax.scan(body, init, jax.random.split(key, env.max_steps))
        return ret

    keys = jax.random.split(jax.random.PRNGKey(args.seed), EPISODES)
    ours = np.asarray(jax.jit(jax.vmap(episode))(keys))
    theirs = data["returns"]
    print(
        f"{args.exported} (episode {int(data['episode'])}): greedy, {EPISODES} episodes each: "
        f"their env {theirs.mean():.4f}, our env {ours.mean():.4f}, "
        f"KS p {ks_2samp(theirs, ours).pvalue:.3g}; "
        f"P(return = 1) {np.mean(theirs > 0.999):.3f} vs {np.mean(ours > 0.999):.3f}"
    )
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="their agent from a checkpoint, greedy in their env")
    e.add_argument("run")
    e.add_argument("--out", required=True)
    e.add_argument("--seed", type=int, default=12345, help="their evaluation env's seed")
    for name in ("mpdqn", "gym_platform"):
        e.add_argument("--" + name.replace("_", "-"), dest=name, metavar="DIR")
    c = sub.add_parser("compare", help="the exported weights in our agent, greedy in our env")
    c.add_argument("exported")
    c.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    return {"export": export, "compare": compare}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
