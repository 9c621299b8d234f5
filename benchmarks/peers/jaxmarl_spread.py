"""JaxMARL's MPE_simple_spread_v3 throughput, timed exactly like ours (bench_env.measure_scan).

Runs in the peers' venv (`make install-peers`), which has JaxMARL but not this project; prints one
JSON line {"versions": str, "results": {B: bench_env.Timing fields}}. N = 5 agents and 5
landmarks like our paper config, continuous actions (Box(0, 1, (5,)) per agent) with only
component `kind` set, drawn like ours (bench_env.one_draw_sampler); JaxMARL's `step` auto-resets.
"""

from __future__ import annotations

import argparse
import json
import sys
from importlib.metadata import version
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench_env import measure_scan, scan_length  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--num-agents", type=int, default=5)
    parser.add_argument("--min-seconds", type=float, default=1.0)
    args = parser.parse_args()

    import jaxmarl

    n = args.num_agents
    env = jaxmarl.make(
        "MPE_simple_spread_v3", num_agents=n, num_landmarks=n, action_type="Continuous"
    )
    agents = env.agents

    def sample_action(key):  # one number per agent, as bench_env.one_draw_sampler
        u = jax.random.uniform(key, (n,)) * 5
        kind = jnp.minimum(u.astype(jnp.int32), 4)
        vectors = jax.nn.one_hot(kind, 5) * (u - kind)[:, None]  # only component `kind` set
        return {a: vectors[i] for i, a in enumerate(agents)}

    results = {}
    for b in args.batches:
        steps = scan_length(b, n)
        timing = measure_scan(env.reset, env.step, sample_action, b, steps, args.min_seconds)
        results[str(b)] = timing.to_json()
    versions = f"{version('jaxmarl')} (jax {jax.__version__}, gymnax {version('gymnax')})"
    print(json.dumps({"versions": versions, "results": results}))


if __name__ == "__main__":
    main()
