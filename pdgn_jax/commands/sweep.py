"""`pdgn sweep`: a grid or random search over settings, points × seeds in as few programs as the
settings allow (pdgn_jax/driver/sweep.py), then the sweep report. Rerunning the same command
resumes."""

from __future__ import annotations

from pathlib import Path

from pdgn_jax.commands import add_run_arguments, algo_names, env_names, seed_list


def add_arguments(parser) -> None:
    parser.add_argument(
        "--env", default="spread", help=f"{env_names()} (default spread); see `pdgn envs`"
    )
    parser.add_argument("--algo", default="pdgn", help=f"{algo_names()} (default pdgn)")
    parser.add_argument(
        "--preset", default="quick", help="a preset of experiments/<env>.py (default quick)"
    )
    add_run_arguments(parser, "per point")
    parser.add_argument(
        "--grid",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME=V1,V2",
        required=True,
        help="swept settings (env settings as env.NAME); with --random also NAME=LO:HI ranges "
        "(log-uniform when LO > 0)",
    )
    parser.add_argument(
        "--random", type=int, metavar="N", help="N random points instead of the full grid"
    )
    parser.add_argument("--seed", type=int, default=0, help="the random search's seed (default 0)")
    parser.add_argument(
        "--out", type=Path, help="sweep directory (default runs/sweep-<env>-<algo>-<preset>)"
    )
    parser.add_argument("--no-report", action="store_true", help="train only")


def run(args) -> int:
    from pdgn_jax.config import parse_sets
    from pdgn_jax.driver import sweep
    from pdgn_jax.driver.distributed import initialize, primary
    from pdgn_jax.report.sweep import make_sweep_report

    initialize(args)  # a multi-process run: before anything touches a device
    seeds = seed_list(args)
    axes = sweep.parse_axes(args.grid)
    if args.random is None:
        points = sweep.grid_points(axes)
        header = {"mode": "grid", "axes": axes, "random": None}
    else:
        points = sweep.random_points(axes, args.random, args.seed)
        header = {"mode": "random", "axes": axes, "random": {"n": args.random, "seed": args.seed}}
    train_sets, env_sets = parse_sets(args.set)
    header = {**header, "sets": train_sets, "env_sets": env_sets}
    plan = sweep.plan(args.env, args.algo, args.preset, seeds, points, train_sets, env_sets, header)
    out = args.out or Path("runs") / f"sweep-{args.env}-{args.algo}-{args.preset}"
    print(
        f"pdgn: sweep of {len(plan.points)} point(s) × {len(seeds)} seed(s) in "
        f"{len(plan.programs)} program(s) -> {out}"
    )
    status = sweep.run_sweep(plan, out, progress=not args.no_progress, devices=args.devices)
    if status == "interrupted":
        return 130
    if not primary():  # process 0 reports for a multi-process run
        return 0
    return 0 if args.no_report else make_sweep_report(out)
