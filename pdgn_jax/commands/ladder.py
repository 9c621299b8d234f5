"""`pdgn ladder`: the learnability ladder of experiments/spread_ladder.py, then its report.

Every rung is an experiment directory DIR/<rung>/ with a run per algorithm (the learners and the
two references), trained as `pdgn experiment` trains them: rerunning the same command skips the
finished runs and resumes the others. DIR/ladder.json records the rungs; `pdgn report DIR`
writes the ladder's report (g per learner and rung), `pdgn report DIR/<rung>` a rung's usual one.
"""

from __future__ import annotations

import json
from pathlib import Path

from pdgn_jax.commands import add_log_argument, add_run_arguments, exit_code, seed_list
from pdgn_jax.errors import UserError


def add_arguments(parser) -> None:
    parser.add_argument("--preset", default=None, help="default: the ladder's own (ladder)")
    add_run_arguments(parser, "per run")
    add_log_argument(parser)
    parser.add_argument("--rungs", nargs="+", metavar="RUNG", help="a subset of the rungs")
    parser.add_argument("--algos", nargs="+", metavar="ALGO", help="a subset of the learners")
    parser.add_argument("--out", type=Path, help="ladder directory (default runs/spread-ladder)")
    parser.add_argument("--no-report", action="store_true", help="train only")


def _choose(given, valid, what: str) -> list[str]:
    unknown = [v for v in given or () if v not in valid]
    if unknown:
        raise UserError(f"unknown {what} {', '.join(unknown)}; valid: {', '.join(valid)}")
    return [v for v in valid if v in given] if given else list(valid)


def ladder_plan(preset: str, rungs=None, learners=None, sets=()) -> dict:
    """{rung: {algo: config}} for the chosen rungs and learners (default: all), the references
    first: each rung's env settings under the user's `sets` (KEY=VALUE strings, as --set)."""
    from experiments import spread_ladder as ladder
    from pdgn_jax.config import parse_sets, resolve

    rungs = _choose(rungs, list(ladder.RUNGS), "rung")
    learners = _choose(learners, list(ladder.LEARNERS), "learner")
    train_sets, env_sets = parse_sets(list(sets))
    return {
        rung: {
            a: resolve(ladder.ENV, a, preset, train_sets, {**ladder.RUNGS[rung][0], **env_sets})
            for a in (*ladder.REFERENCES, *learners)
        }
        for rung in rungs
    }


def run(args) -> int:
    from experiments import spread_ladder as ladder
    from pdgn_jax.commands.experiment import report_failed, train_each
    from pdgn_jax.driver.distributed import initialize, primary
    from pdgn_jax.report.ladder import make_ladder_report

    initialize(args)
    seeds = seed_list(args)
    preset = args.preset or ladder.PRESET
    plan = ladder_plan(preset, args.rungs, args.algos, args.set)
    rungs = list(plan)
    learners = [a for a in next(iter(plan.values())) if a not in ladder.REFERENCES]
    out = args.out or Path("runs") / "spread-ladder"
    if primary():
        _record(out, preset, seeds, list(args.set), rungs, learners)
    failed = []
    for rung, configs in plan.items():
        print(f"pdgn: ladder rung {rung}: {ladder.RUNGS[rung][1]}")
        rung_failed, interrupted = train_each(configs, out / rung, seeds, args)
        failed += [f"{rung}/{a}" for a in rung_failed]
        if interrupted:
            print("pdgn: ladder interrupted; rerun the same command to continue")
            return exit_code(interrupted)
    if not primary():
        return 1 if failed else 0
    code = 0 if args.no_report else make_ladder_report(out)
    return report_failed(failed) or code


def _record(out: Path, preset: str, seeds, sets, rungs, learners) -> None:
    """Write DIR/ladder.json: this call's rungs and learners joined to those already recorded
    (a ladder grows rung by rung), in the ladder's order; another preset, seeds or --set than
    the recorded ones is refused, so one ladder never mixes recipes."""
    from experiments import spread_ladder as ladder
    from pdgn_jax.report.ladder import LADDER_FILE, is_ladder, read_ladder

    same = {"preset": preset, "seeds": seeds, "sets": sets}
    if is_ladder(out):
        old = read_ladder(out)
        for key, value in same.items():
            if old.get(key) != value:
                raise UserError(
                    f"{out} holds a ladder with {key} {old.get(key)!r}, not {value!r}; "
                    "use another --out"
                )
        rungs = {*rungs, *(r["name"] for r in old["rungs"])}
        learners = {*learners, *old["learners"]}
    out.mkdir(parents=True, exist_ok=True)
    record = {
        **same,
        "learners": [a for a in ladder.LEARNERS if a in learners],
        "target": ladder.TARGET,
        "rungs": [
            {"name": r, "env": env, "description": text}
            for r, (env, text) in ladder.RUNGS.items()
            if r in rungs
        ],
    }
    (out / LADDER_FILE).write_text(json.dumps(record, indent=1) + "\n")
