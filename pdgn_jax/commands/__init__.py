"""The `pdgn` subcommands; each module has add_arguments(parser) and run(args)."""


def algo_names() -> str:
    """Every algorithm `train` takes (pdgn_jax/algorithms.py): `pdgn | pdgn-r | …` for the help."""
    from pdgn_jax.algorithms import TRAINABLE

    return " | ".join(TRAINABLE)


def env_names() -> str:
    import envs_jax

    return " | ".join(envs_jax.names())


def preset_names() -> str:
    """The presets of experiments/<env>.py: those every env has, then each env's own extras."""
    import importlib

    import envs_jax

    by_env = {}
    for env in envs_jax.names():
        try:
            by_env[env] = list(importlib.import_module(f"experiments.{env}").PRESETS)
        except ModuleNotFoundError:
            continue
    common = [p for p in next(iter(by_env.values())) if all(p in v for v in by_env.values())]
    extra = [
        f"{env} also {', '.join(p for p in v if p not in common)}"
        for env, v in by_env.items()
        if any(p not in common for p in v)
    ]
    return " | ".join(common) + (f" ({'; '.join(extra)})" if extra else "")


def add_run_arguments(parser, what: str) -> None:
    """The options `train`, `experiment` and `sweep` share: seeds, overrides, progress, and
    devices and processes (distributed.py).

    --seeds and --first-seed default to None so that `train --resume` can tell that they were
    given (and refuse them) from their defaults, 5 and 0 (see `seed_list`)."""
    parser.add_argument("--seeds", type=int, help=f"seeds {what} (default 5)")
    parser.add_argument("--first-seed", type=int, help="seeds are first..first+n-1 (default 0)")
    parser.add_argument(
        "--set",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field (e.g. episodes=200) or an env setting (env.num_agents=3)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from pdgn_jax.driver.distributed import add_arguments as add_scale_out_arguments

    add_scale_out_arguments(parser)


def add_log_argument(parser) -> None:
    """`--log tensorboard|wandb …`: experiment loggers beside metrics.jsonl (loggers.py)."""
    parser.add_argument(
        "--log",
        nargs="+",
        choices=("tensorboard", "wandb"),
        default=[],
        metavar="tensorboard|wandb",
        help="also log each seed's rows to TensorBoard (RUN/tensorboard/) or Weights & Biases "
        "(offline unless WANDB_MODE is set; RUN/wandb/); extras [tensorboard] / [wandb]",
    )


def seed_list(args) -> list[int]:
    from pdgn_jax.errors import UserError

    count = 5 if args.seeds is None else args.seeds
    first = 0 if args.first_seed is None else args.first_seed
    if count < 1:
        raise UserError(f"--seeds {count}: need at least one seed")
    return list(range(first, first + count))


def exit_code(summary: dict) -> int:
    """0 for a finished run; an interrupted one exits as the shell reports the signal that
    stopped it (130 for SIGINT or a chunk budget, 143 for SIGTERM)."""
    if summary["status"] != "interrupted":
        return 0
    return 143 if summary.get("signal") == "SIGTERM" else 130
