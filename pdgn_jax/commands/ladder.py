"""`pdgn ladder`: a ladder of experiments/<env>_ladder.py, then its report.

Three ladders exist: spread's learnability ladder (smaller versions of the task, every learner
on each, read as g against two fixed references) and Platform's and Goal's learner ladders (one
ingredient of the learner per rung, from Bester et al.'s P-DQN to the paper's). A ladder module
declares ENV, LEARNERS, REFERENCES (fixed policies trained on every rung beside the learners; may
be empty), PRESET, TARGET and RUNGS: name -> {"does": text, "env": env settings, "set": train
settings, "algo": the rung's only learner (default: every learner), "from": the rung it
changes}.

Every rung is an experiment directory DIR/<rung>/ with a run per algorithm, trained as
`pdgn experiment` trains them: rerunning the same command skips the finished runs and resumes
the others. DIR/ladder.json records the rungs; `pdgn report DIR` writes the ladder's report,
`pdgn report DIR/<rung>` a rung's usual one.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from pdgn_jax.commands import add_log_argument, add_run_arguments, exit_code, seed_list
from pdgn_jax.errors import UserError

LADDERS = ("spread", "platform", "goal")  # the envs with an experiments/<env>_ladder.py


def add_arguments(parser) -> None:
    parser.add_argument(
        "--env", default="spread", help=f"{', '.join(LADDERS)}: experiments/<env>_ladder.py"
    )
    parser.add_argument("--preset", default=None, help="default: the ladder's own (ladder)")
    add_run_arguments(parser, "per run")
    add_log_argument(parser)
    parser.add_argument("--rungs", nargs="+", metavar="RUNG", help="a subset of the rungs")
    parser.add_argument("--algos", nargs="+", metavar="ALGO", help="a subset of the learners")
    parser.add_argument("--out", type=Path, help="ladder directory (default runs/<env>-ladder)")
    parser.add_argument("--no-report", action="store_true", help="train only")


def ladder_module(env: str):
    if env not in LADDERS:
        raise UserError(f"no ladder for env {env!r}; valid: {', '.join(LADDERS)}")
    return importlib.import_module(f"experiments.{env}_ladder")


def _choose(given, valid, what: str) -> list[str]:
    unknown = [v for v in given or () if v not in valid]
    if unknown:
        raise UserError(f"unknown {what} {', '.join(unknown)}; valid: {', '.join(valid)}")
    return [v for v in valid if v in given] if given else list(valid)


def ladder_plan(env: str, preset: str, rungs=None, learners=None, sets=()) -> dict:
    """{rung: {algo: config}} for the chosen rungs and learners (default: all), the references
    first; a rung with its own `algo` trains only that one (and is left out when it is not
    chosen). Each rung's settings come under the user's `sets` (KEY=VALUE strings, as --set)."""
    from pdgn_jax.config import parse_sets, resolve

    ladder = ladder_module(env)
    rungs = _choose(rungs, list(ladder.RUNGS), "rung")
    learners = _choose(learners, list(ladder.LEARNERS), "learner")
    train_sets, env_sets = parse_sets(list(sets))
    plan = {}
    for name in rungs:
        rung = ladder.RUNGS[name]
        algos = [a for a in learners if rung.get("algo", a) == a]
        if not algos:
            continue
        train = {**rung.get("set", {}), **train_sets}
        env_settings = {**rung.get("env", {}), **env_sets}
        plan[name] = {
            a: resolve(ladder.ENV, a, preset, train, env_settings)
            for a in (*ladder.REFERENCES, *algos)
        }
    if not plan:
        raise UserError(f"no rung of the {env} ladder trains {', '.join(learners)}")
    return plan


def run(args) -> int:
    from pdgn_jax.commands.experiment import report_failed, train_each
    from pdgn_jax.driver.distributed import initialize, primary
    from pdgn_jax.report.ladder import make_ladder_report

    ladder = ladder_module(args.env)
    initialize(args)
    seeds = seed_list(args)
    preset = args.preset or ladder.PRESET
    plan = ladder_plan(args.env, preset, args.rungs, args.algos, args.set)
    learners = {a for configs in plan.values() for a in configs if a not in ladder.REFERENCES}
    out = args.out or Path("runs") / f"{args.env}-ladder"
    if primary():
        _record(args.env, out, preset, seeds, list(args.set), list(plan), learners)
    failed = []
    for rung, configs in plan.items():
        print(f"pdgn: ladder rung {rung}: {ladder.RUNGS[rung]['does']}")
        rung_failed, interrupted = train_each(configs, out / rung, seeds, args)
        failed += [f"{rung}/{a}" for a in rung_failed]
        if interrupted:
            print("pdgn: ladder interrupted; rerun the same command to continue")
            return exit_code(interrupted)
    if not primary():
        return 1 if failed else 0
    code = 0 if args.no_report else make_ladder_report(out)
    return report_failed(failed) or code


def _record(env: str, out: Path, preset: str, seeds, sets, rungs, learners) -> None:
    """Write DIR/ladder.json: this call's rungs and learners joined to those already recorded
    (a ladder grows rung by rung), in the ladder's order; another env, preset, seeds or --set
    than the recorded ones is refused, so one ladder never mixes recipes."""
    from pdgn_jax.report.experiment import experiment_metric
    from pdgn_jax.report.ladder import LADDER_FILE, is_ladder, read_ladder

    ladder = ladder_module(env)
    same = {"env": ladder.ENV, "preset": preset, "seeds": seeds, "sets": sets}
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
        "metric": list(experiment_metric(ladder.ENV)),
        "references": list(ladder.REFERENCES),
        "learners": [a for a in ladder.LEARNERS if a in learners],
        "target": ladder.TARGET,
        "rungs": [
            {
                "name": name,
                "description": rung["does"],
                "env": rung.get("env", {}),
                "set": rung.get("set", {}),
                "algo": rung.get("algo"),
                "from": rung.get("from"),
            }
            for name, rung in ladder.RUNGS.items()
            if name in rungs
        ],
    }
    (out / LADDER_FILE).write_text(json.dumps(record, indent=1) + "\n")
