"""`pdgn train`: one algorithm on one env, several seeds vmapped in one program."""

from __future__ import annotations

import time
from pathlib import Path

from pdgn_jax.commands import (
    add_log_argument,
    add_run_arguments,
    algo_names,
    env_names,
    exit_code,
    preset_names,
    seed_list,
)
from pdgn_jax.errors import UserError

# what --resume refuses: the run directory's config.json already fixes each of these
_FIXED_BY_RUN = ("env", "algo", "preset", "out", "seeds", "first_seed")


def add_arguments(parser) -> None:
    parser.add_argument("--env", help=f"{env_names()} (default spread); see `pdgn envs`")
    parser.add_argument("--algo", help=f"{algo_names()} (default pdgn)")
    parser.add_argument(
        "--preset",
        help=f"{preset_names()}; default paper: experiments/<env>.py",
    )
    add_run_arguments(parser, "in one program")
    add_log_argument(parser)
    parser.add_argument(
        "--out", type=Path, help="run directory (default runs/<env>-<algo>-<preset>-<time>)"
    )
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")


def run(args) -> int:
    from pdgn_jax.config import parse_sets, resolve
    from pdgn_jax.driver.distributed import initialize, primary
    from pdgn_jax.driver.rundir import hold
    from pdgn_jax.driver.runner import load_run_config, prepare_run_dir, run_training

    initialize(args)  # a multi-process run: before anything touches a device
    if args.resume is not None:
        given = [f"--{k.replace('_', '-')}" for k in _FIXED_BY_RUN if getattr(args, k) is not None]
        given += ["--set"] if args.set else []
        if given:
            raise UserError(
                f"--resume continues the run with its own config.json; drop {' '.join(given)} "
                "(to change them, start a new run with --out)"
            )
        config, seeds = load_run_config(args.resume)
        run_dir = args.resume
    else:
        seeds = seed_list(args)
        train_sets, env_sets = parse_sets(args.set)
        config = resolve(
            args.env or "spread", args.algo or "pdgn", args.preset or "paper", train_sets, env_sets
        )
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run_dir = args.out or Path("runs") / f"{config.env}-{config.algo}-{config.preset}-{stamp}"
    # one lock from config.json to summary.json: no second process can slip in between
    with hold(run_dir):
        if args.resume is None:
            prepare_run_dir(run_dir, config, seeds)
        summary = run_training(
            config,
            seeds,
            run_dir,
            resume=args.resume is not None,
            progress=not args.no_progress,
            devices=args.devices,
            log_to=args.log,
        )
    if summary["status"] == "interrupted":
        return exit_code(summary)
    if not primary():  # process 0 speaks for a multi-process run
        return 0
    finals = ", ".join("-" if v is None else f"{v:.2f}" for v in summary["final_test_reward"])
    success = summary.get("final_test_success")
    if success is not None:
        finals += "; success rate: " + ", ".join("-" if v is None else f"{v:.3f}" for v in success)
    print(f"pdgn: done: {run_dir} (final test reward per seed: {finals})")
    return 0
