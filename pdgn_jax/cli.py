"""The `pdgn` command line (also `python -m pdgn_jax`).

Each subcommand lives in its own module and is imported only when it runs, so `pdgn --help` is
instant. Errors a user can cause (bad env, bad override, missing run directory, …) are raised as
`UserError`/`ConfigError` and printed as one line with a non-zero exit, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from envs_jax.core import ConfigError
from pdgn_jax.errors import UserError

__all__ = ["UserError", "build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of usage + message
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


# name -> (module, help); each module defines add_arguments(parser) and run(args)
SUBCOMMANDS = {
    "train": ("pdgn_jax.commands.train", "train an algorithm on an env, seeds vmapped"),
    "experiment": ("pdgn_jax.commands.experiment", "train every algorithm of a paper table"),
    "ladder": (
        "pdgn_jax.commands.ladder",
        "a ladder: spread's learnability ladder, Platform's learner ladder (every rung)",
    ),
    "sweep": ("pdgn_jax.commands.sweep", "a grid or random search over settings, points vmapped"),
    "report": ("pdgn_jax.commands.report", "statistical report of an experiment directory"),
    "render": ("pdgn_jax.commands.render", "animate one greedy evaluation episode of a run"),
    "envs": ("pdgn_jax.commands.envs", "list the environments and their settings"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pdgn", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return importlib.import_module(args._module).run(args) or 0
    except (UserError, ConfigError) as e:
        print(f"pdgn: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        # a second SIGINT/SIGTERM during training (Aborted) carries 128 + its signal number
        print("pdgn: aborted without saving", file=sys.stderr)
        return getattr(e, "exit_code", 130)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
