"""`pdgn envs`: the registered environments, their sizes and their overridable settings."""

from __future__ import annotations

import dataclasses


def add_arguments(parser) -> None:
    parser.add_argument("name", nargs="?", help="show one environment only")


def run(args) -> int:
    import envs_jax

    for name in [args.name] if args.name else envs_jax.names():
        env = envs_jax.make(name)
        print(
            f"{name}: {env.num_agents} agents, obs_dim {env.obs_dim}, kinds "
            f"{', '.join(env.kind_names)}, {env.max_steps} steps"
        )
        for f in dataclasses.fields(env.config):
            print(f"  {f.name} = {getattr(env.config, f.name)!r}")
    return 0
