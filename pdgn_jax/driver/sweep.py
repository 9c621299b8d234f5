"""A hyper-parameter sweep: points × seeds, as few compiled programs as the settings allow.

Points that differ only in traced settings (hparams.TRACED: step sizes, τ, γ, ε, λ, …) are
lanes of one program next to the seeds; a setting that changes shapes or structure (a width,
the batch size, `multipass`, `dqn_bins`, …) starts another program. Each program trains in
DIR/.programs/<n>/ (a usual run directory whose "seeds" are its lanes), resumable like any run;
when it finishes, each of its points gets its own run directory DIR/<point>/ in the usual format
(config.json with the point's full config, metrics.jsonl, summary.json, its final checkpoint),
so `pdgn report`, `render` and benchmarks/*.py work on any point, and DIR/sweep.json lists them.
A point trains exactly as `pdgn train` with its settings would (tests/test_sweep.py: bitwise).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import shutil
from pathlib import Path
from typing import Any

import jax
import numpy as np

from envs_jax.core import ConfigError
from pdgn_jax.config import TrainConfig, parse_value, resolve, same_run
from pdgn_jax.errors import UserError
from pdgn_jax.learner.hparams import structure, traced_names

SWEEP_FILE = "sweep.json"
PROGRAMS = ".programs"


@dataclasses.dataclass
class Point:
    settings: dict[str, Any]  # the swept settings (env settings as "env.<name>")
    config: TrainConfig
    dir: str
    program: int = 0


@dataclasses.dataclass
class Program:
    index: int
    points: list[int]  # indices into Sweep.points
    traced: tuple[str, ...]  # the settings its lanes take as arguments

    @property
    def dir(self) -> str:
        return f"{PROGRAMS}/{self.index}"


@dataclasses.dataclass
class Sweep:
    header: dict  # env, algo, preset, seeds, sets, env_sets, mode, axes, random
    points: list[Point]
    programs: list[Program]

    def to_json(self) -> dict:
        return {
            **self.header,
            "points": [
                {"dir": p.dir, "settings": p.settings, "program": p.program} for p in self.points
            ],
            "programs": [
                {"dir": g.dir, "traced": list(g.traced), "points": g.points} for g in self.programs
            ],
        }


# AXES
def split_values(text: str) -> list[str]:
    """`1e-3,1e-4` -> ["1e-3", "1e-4"]; commas inside brackets stay: `[64,64],[128]` is two."""
    out, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(text[start:i])
            start = i + 1
    out.append(text[start:])
    return [v.strip() for v in out if v.strip()]


def parse_axes(items: list[str]) -> dict[str, list[str]]:
    """`--grid` items `name=v1,v2,…` -> {name: [raw values]}, in the order given."""
    axes: dict[str, list[str]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise UserError(f"malformed --grid {item!r}; expected name=value[,value…]")
        if name in axes:
            raise UserError(f"--grid names {name} twice")
        axes[name] = split_values(values)
    if not axes:
        raise UserError("--grid needs at least one name=value[,value…]")
    return axes


def _range(raw: str) -> tuple[float, float] | None:
    """`lo:hi` -> (lo, hi) for random search; None for a plain value."""
    lo, sep, hi = raw.partition(":")
    if not sep:
        return None
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        raise UserError(f"--grid range {raw!r}: expected two numbers lo:hi") from None
    if not low < high:
        raise UserError(f"--grid range {raw!r}: need lo < hi")
    return low, high


def grid_points(axes: dict[str, list[str]]) -> list[dict[str, Any]]:
    """Every combination of the axes' values (the last axis varies fastest)."""
    for name, values in axes.items():
        if any(_range(v) for v in values):
            raise UserError(f"--grid {name}: a range lo:hi needs --random N")
    parsed = [[parse_value(v) for v in values] for values in axes.values()]
    return [dict(zip(axes, combo)) for combo in itertools.product(*parsed)]


def random_points(axes: dict[str, list[str]], n: int, seed: int) -> list[dict[str, Any]]:
    """`n` points drawn with numpy's generator seeded by `seed`: an axis of values draws one
    uniformly; an axis `lo:hi` draws log-uniformly when 0 < lo (step sizes span decades), else
    uniformly."""
    if n < 1:
        raise UserError(f"--random {n}: need at least one point")
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(n):
        point = {}
        for name, values in axes.items():
            span = _range(values[0]) if len(values) == 1 else None
            if span is None:
                point[name] = parse_value(values[int(rng.integers(len(values)))])
            elif span[0] > 0:
                point[name] = float(math.exp(rng.uniform(math.log(span[0]), math.log(span[1]))))
            else:
                point[name] = float(rng.uniform(*span))
        points.append(point)
    return points


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, (list, tuple)):
        return "x".join(_label(v) for v in value) or "none"
    return str(value).replace("/", "_")


def point_dir(index: int, settings: dict[str, Any]) -> str:
    return f"{index:03d}-" + "-".join(f"{k}={_label(v)}" for k, v in settings.items())


# PLAN
def plan(
    env: str,
    algo: str,
    preset: str,
    seeds: list[int],
    points: list[dict[str, Any]],
    sets: dict,
    env_sets: dict,
    header: dict,
) -> Sweep:
    """Each point's full config (validated), grouped into programs by hparams.structure."""
    built, programs, by_structure = [], [], {}
    for i, settings in enumerate(points):
        train = {k: v for k, v in settings.items() if not k.startswith("env.")}
        env_point = {k.removeprefix("env."): v for k, v in settings.items() if k.startswith("env.")}
        try:
            config = resolve(env, algo, preset, {**sets, **train}, {**env_sets, **env_point})
            config.validate()
        except ConfigError as e:
            raise UserError(f"sweep point {point_dir(i, settings)}: {e}") from None
        key = structure(config)
        if key not in by_structure:
            by_structure[key] = len(programs)
            programs.append(Program(len(programs), [], traced_names(config)))
        program = programs[by_structure[key]]
        program.points.append(i)
        built.append(Point(settings, config, point_dir(i, settings), program.index))
    head = {"env": env, "algo": algo, "preset": preset, "seeds": list(seeds), **header}
    return Sweep(head, built, programs)


# RUN
def run_sweep(sweep: Sweep, out: Path, progress: bool = True, log=print, devices=None) -> str:
    """Train every program not yet done into `out`, splitting each into its points' run
    directories -> "finished" or "interrupted". Rerunning resumes where it stopped. `devices`:
    `--devices N|all` (devices.py)."""
    from pdgn_jax.driver.distributed import barrier
    from pdgn_jax.driver.rundir import hold, write_atomic

    out = Path(out)
    with hold(out):
        _check_or_write(sweep, out, write_atomic)
    for program in sweep.programs:
        # every process decides from the same files: process 0 writes only after all have read
        barrier(f"pdgn-sweep-{program.index}")
        with hold(out / program.dir):
            done = all(_point_done(out / sweep.points[i].dir) for i in program.points)
            resume = (out / program.dir / "config.json").exists()
        barrier(f"pdgn-sweep-{program.index}-read")
        if done:
            log(f"pdgn: sweep program {program.index}: already finished, skipped")
            continue
        status = _train_program(sweep, program, out, progress, log, resume, devices)
        if status == "interrupted":
            return status
        _split_program(sweep, program, out, log)
    return "finished"


def _check_or_write(sweep: Sweep, out: Path, write_atomic) -> None:
    path = out / SWEEP_FILE
    payload = sweep.to_json()
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            message = f"{path} is not valid JSON ({e.msg}); delete it to start over"
            raise UserError(message) from None
        if stored != json.loads(json.dumps(payload)):
            raise UserError(
                f"{out} holds another sweep (other points, seeds or settings); use another "
                "--out, or delete it to start over"
            )
        return
    write_atomic(path, json.dumps(payload, indent=2) + "\n")


def _point_done(point: Path) -> bool:
    """Finished, or failed on non-finite values (it would fail the same way); a missing or torn
    summary means "not done": the program trains (or splits) again."""
    from pdgn_jax.report.runs import UnreadableSummary, read_summary

    try:
        summary = read_summary(point)
    except UnreadableSummary:
        return False
    return bool(summary.get("complete")) or summary.get("reason") == "non-finite"


def _lanes(sweep: Sweep, program: Program) -> tuple[list[int], list[TrainConfig]]:
    """Each lane's (seed, config): every seed of the first point, then of the second, …"""
    seeds = sweep.header["seeds"]
    configs = [sweep.points[i].config for i in program.points for _ in seeds]
    return [s for _ in program.points for s in seeds], configs


def _train_program(sweep: Sweep, program: Program, out: Path, progress, log, resume, devices):
    from pdgn_jax.driver.rundir import hold, load_run_config, prepare_run_dir
    from pdgn_jax.driver.runner import run_training

    directory = out / program.dir
    config = sweep.points[program.points[0]].config
    lane_seeds, lane_configs = _lanes(sweep, program)
    lane_ids = list(range(len(lane_seeds)))
    swept = [n for n in sweep.header["axes"] if n in program.traced]
    log(
        f"pdgn: sweep program {program.index + 1}/{len(sweep.programs)}: "
        f"{len(program.points)} point(s) × {len(sweep.header['seeds'])} seed(s) in one program"
        + (f" (in-program axes: {', '.join(swept)})" if swept else "")
    )
    with hold(directory):
        if resume:
            stored, stored_ids = load_run_config(directory)
            if not same_run(stored, config) or stored_ids != lane_ids:
                raise UserError(f"{directory} holds another program; delete {out} to start over")
            config = stored  # its own seed_axis, as `pdgn train --resume` keeps it
        else:
            prepare_run_dir(directory, config, lane_ids)
        summary = run_training(
            config,
            lane_ids,
            directory,
            resume=resume,
            progress=progress,
            log=log,
            lanes=(lane_seeds, lane_configs),
            devices=devices,
        )
    if summary["status"] == "interrupted":
        log("pdgn: sweep interrupted; rerun the same command to continue")
    return summary["status"]


def _split_program(sweep: Sweep, program: Program, out: Path, log) -> None:
    """The finished program's lanes -> one usual run directory per point; then the program's
    checkpoints (the same arrays as the points') are removed."""
    from pdgn_jax.driver.checkpoint import Checkpoints
    from pdgn_jax.driver.chunk_metrics import read_lane_failures
    from pdgn_jax.driver.rundir import hold, read_rows
    from pdgn_jax.learner.trainer import Trainer

    directory = out / program.dir
    seeds = sweep.header["seeds"]
    lane_seeds, lane_configs = _lanes(sweep, program)
    trainer = Trainer(sweep.points[program.points[0]].config)
    with hold(directory):
        programs_ckpt = Checkpoints(directory, trainer.config.ckpt_keep)
        try:
            state = programs_ckpt.restore(trainer.init(lane_seeds, lane_configs))
        finally:
            programs_ckpt.close()
        rows = read_rows(directory / "metrics.jsonl")
        timing = (directory / "timing.jsonl").read_text()
        failures = read_lane_failures(directory)
        for j, index in enumerate(program.points):
            point = sweep.points[index]
            lanes = list(range(j * len(seeds), (j + 1) * len(seeds)))
            _write_point(out / point.dir, point, seeds, lanes, state, rows, timing, failures)
            log(f"pdgn: sweep point {point.dir}: written")
        shutil.rmtree(directory / "checkpoints", ignore_errors=True)


def _write_point(point_path, point, seeds, lanes, state, rows, timing, failures) -> None:
    from pdgn_jax.driver.checkpoint import Checkpoints
    from pdgn_jax.driver.rundir import hold, prepare_run_dir, summarise, write_atomic

    if point_path.exists():
        shutil.rmtree(point_path)  # a split cut short: its files are rewritten whole
    with hold(point_path):
        prepare_run_dir(point_path, point.config, seeds)
        lane_seed = dict(zip(lanes, seeds))
        mine = [{**r, "seed": lane_seed[r["seed"]]} for r in rows if r["seed"] in lane_seed]
        write_atomic(point_path / "metrics.jsonl", "".join(json.dumps(r) + "\n" for r in mine))
        # the timing of the whole program (all its points), as its chunks ran
        write_atomic(point_path / "timing.jsonl", timing)
        index = np.asarray(lanes)
        sliced = state.replace(seeds=jax.tree.map(lambda x: x[index], state.seeds), hparams={})
        checkpoints = Checkpoints(point_path, point.config.ckpt_keep)
        try:
            checkpoints.save(int(state.episode), sliced)
        finally:
            checkpoints.close()
        failed = [(lane_seed[lane], failures[lane]) for lane in lanes if lane in failures]
        if failed:
            seed, first = failed[0]
            message = (
                f"non-finite {first['key']} at episode {first['episode']} (seed {seed}) in the "
                "sweep; the other lanes trained on"
            )
            summarise(point_path, point.config, seeds, "failed", message, reason="non-finite")
        else:
            summarise(point_path, point.config, seeds, "finished")
