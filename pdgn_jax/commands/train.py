"""`pdgn train`: one algorithm on one env, several seeds vmapped in one program."""

from __future__ import annotations

import time
from pathlib import Path

from pdgn_jax.commands import add_run_arguments
from pdgn_jax.errors import UserError


def add_arguments(parser) -> None:
    parser.add_argument("--env", help="environment (default spread); see `pdgn envs`")
    parser.add_argument(
        "--algo", help="pdgn | pdgn-r | pdqn | dqn | os-scripted | random (default pdgn)"
    )
    parser.add_argument(
        "--preset", help="paper | quick | smoke (default paper): experiments/<env>.py"
    )
    add_run_arguments(parser, "in one program")
    parser.add_argument(
        "--out", type=Path, help="run directory (default runs/<env>-<algo>-<preset>-<time>)"
    )
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")


def run(args) -> int:
    from pdgn_jax.config import parse_sets, resolve
    from pdgn_jax.runner import load_run_config, prepare_run_dir, run_training

    if args.resume is not None:
        given = [f"--{k}" for k in ("env", "algo", "preset", "out") if getattr(args, k) is not None]
        if given or args.set:
            raise UserError(
                f"--resume takes the run's own config; drop {' '.join(given) or '--set'}"
            )
        config, seeds = load_run_config(args.resume)
        run_dir = args.resume
    else:
        if args.seeds < 1:
            raise UserError(f"--seeds {args.seeds}: need at least one seed")
        train_sets, env_sets = parse_sets(args.set)
        config = resolve(
            args.env or "spread", args.algo or "pdgn", args.preset or "paper", train_sets, env_sets
        )
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run_dir = args.out or Path("runs") / f"{config.env}-{config.algo}-{config.preset}-{stamp}"
        prepare_run_dir(run_dir, config, seeds)
    summary = run_training(
        config, seeds, run_dir, resume=args.resume is not None, progress=not args.no_progress
    )
    if summary["status"] == "interrupted":
        return 130
    finals = ", ".join("-" if v is None else f"{v:.2f}" for v in summary["final_test_reward"])
    print(f"pdgn: done: {run_dir} (final test reward per seed: {finals})")
    return 0
