"""The `pdgn` subcommands; each module has add_arguments(parser) and run(args)."""


def add_run_arguments(parser, what: str) -> None:
    """The options `train` and `experiment` share: seeds, overrides, progress."""
    parser.add_argument("--seeds", type=int, default=5, help=f"seeds {what} (default 5)")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are first..first+n-1")
    parser.add_argument(
        "--set",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field (e.g. episodes=200) or an env setting (env.num_agents=3)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
