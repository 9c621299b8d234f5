"""`pdgn experiment`: every algorithm of an env's paper table, then the report.

Each algorithm trains (seeds vmapped) into DIR/<algo>/; rerunning the same command skips the
finished runs and resumes the unfinished ones, so an experiment survives interruptions. A run
that fails on non-finite values does not stop the others: it is reported, skipped on reruns (it
would fail the same way: training is deterministic), and the experiment exits 1 after the report.
A run that stopped on a failed write (a full disk) is resumed on the rerun, once space is freed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pdgn_jax.commands import (
    add_log_argument,
    add_run_arguments,
    env_names,
    exit_code,
    preset_names,
    seed_list,
)
from pdgn_jax.errors import TrainingFailed, UserError


def add_arguments(parser) -> None:
    parser.add_argument(
        "--env", default="spread", help=f"{env_names()} (default spread); see `pdgn envs`"
    )
    parser.add_argument(
        "--preset",
        default="paper",
        help=f"{preset_names()}; default paper: experiments/<env>.py",
    )
    add_run_arguments(parser, "per algorithm")
    add_log_argument(parser)
    parser.add_argument(
        "--algos", nargs="+", metavar="ALGO", help="a subset of the table's algorithms"
    )
    parser.add_argument(
        "--out", type=Path, help="experiment directory (default runs/<env>-<preset>)"
    )
    parser.add_argument("--no-report", action="store_true", help="train only")


def table_algorithms(env: str) -> tuple[str, ...]:
    import importlib

    try:
        return tuple(importlib.import_module(f"experiments.{env}").ALGORITHMS)
    except (ModuleNotFoundError, AttributeError):
        raise UserError(f"env {env!r} has no experiments/{env}.py with ALGORITHMS") from None


def run(args) -> int:
    from pdgn_jax.commands import report
    from pdgn_jax.config import parse_sets, resolve
    from pdgn_jax.driver.distributed import initialize, primary

    initialize(args)  # a multi-process run: before anything touches a device
    seeds = seed_list(args)
    algos = args.algos or table_algorithms(args.env)
    train_sets, env_sets = parse_sets(args.set)
    configs = {a: resolve(args.env, a, args.preset, train_sets, env_sets) for a in algos}
    out = args.out or Path("runs") / f"{args.env}-{args.preset}"
    failed, interrupted = train_each(configs, out, seeds, args)
    if interrupted:
        print("pdgn: experiment interrupted; rerun the same command to continue")
        return exit_code(interrupted)
    if not primary():  # process 0 reports for a multi-process run
        return 1 if failed else 0
    code = 0 if args.no_report else report.make_report(out)
    return report_failed(failed) or code


def report_failed(failed: list[str]) -> int:
    """1 (and a line on stderr) when some runs failed, else 0."""
    if not failed:
        return 0
    print(
        f"pdgn: error: {len(failed)} run(s) failed: {', '.join(failed)} (see their "
        "summary.json; the report marks them incomplete)",
        file=sys.stderr,
    )
    return 1


def train_each(configs: dict, out: Path, seeds: list[int], args) -> tuple[list[str], dict | None]:
    """Train every (algo -> config) into out/<algo>/, skipping the finished runs and resuming the
    unfinished ones -> (the algorithms whose runs failed, the summary of an interrupted run or
    None). A failed run does not stop the others; an interrupted one stops them all, and so
    does a signal that came during a run's last chunk (that run finishes, no other starts)."""
    from pdgn_jax.config import same_run
    from pdgn_jax.driver.distributed import barrier
    from pdgn_jax.driver.rundir import hold
    from pdgn_jax.driver.runner import load_run_config, prepare_run_dir, run_training

    failed = []
    for algo, config in configs.items():
        run_dir = out / algo
        # every process decides from the same files: process 0 writes only after all have read
        barrier(f"pdgn-experiment-{out}-{algo}")
        with hold(run_dir):
            resume = (run_dir / "config.json").exists()
            barrier(f"pdgn-experiment-{out}-{algo}-read")
            if resume:
                stored, stored_seeds = load_run_config(run_dir)
                if not same_run(stored, config) or stored_seeds != seeds:
                    raise UserError(
                        f"{run_dir} holds a run with another config or seeds; "
                        "use another --out, or delete it to start over"
                    )
                config = stored  # its own seed_axis, as `pdgn train --resume` keeps it
                summary = _summary(run_dir)
                if summary.get("complete"):
                    print(f"pdgn: {algo}: already finished in {run_dir}, skipped")
                    continue
                # only a divergence is final; a failed write (reason "write-error") resumes
                if summary.get("status") == "failed" and summary.get("reason") == "non-finite":
                    print(
                        f"pdgn: {algo}: failed earlier ({summary.get('message', 'no message')}),"
                        f" skipped; delete {run_dir} to train it again"
                    )
                    failed.append(algo)
                    continue
            else:
                prepare_run_dir(run_dir, config, seeds)
            try:
                summary = run_training(
                    config,
                    seeds,
                    run_dir,
                    resume=resume,
                    progress=not args.no_progress,
                    devices=args.devices,
                    log_to=args.log,
                )
            except TrainingFailed as e:
                print(f"pdgn: {algo}: failed: {e}; going on with the other algorithms")
                failed.append(algo)
                continue
        if summary["status"] == "interrupted":
            return failed, summary
        if summary.get("signal"):  # it came during the run's last chunk: the run is finished,
            # the user's stop still holds for the runs after it
            return failed, {**summary, "status": "interrupted"}
    return failed, None


def _summary(run_dir: Path) -> dict:
    """The run's summary; a missing or torn one ({}) means "not finished": resume it."""
    from pdgn_jax.report.runs import UnreadableSummary, read_summary

    try:
        return read_summary(run_dir)
    except UnreadableSummary:
        return {}
