"""`pdgn envs`: the registered environments, their sizes and their overridable settings."""

from __future__ import annotations

import dataclasses


def add_arguments(parser) -> None:
    parser.add_argument("name", nargs="?", help="show one environment only")


def run(args) -> int:
    import envs_jax

    for name in [args.name] if args.name else envs_jax.names():
        env = envs_jax.make(name)
        # a kind that takes several numbers shows how many (Goal's kick_to: x and y)
        kinds = [
            k if n == 1 else f"{k} ({n} numbers)" for k, n in zip(env.kind_names, env.param_sizes)
        ]
        agents = f"{env.num_agents} agent{'s' if env.num_agents != 1 else ''}"
        print(
            f"{name}: {agents}, obs_dim {env.obs_dim}, kinds {', '.join(kinds)}, "
            f"{env.max_steps} steps"
        )
        for f in dataclasses.fields(env.config):
            print(f"  {f.name} = {getattr(env.config, f.name)!r}")
    return 0
