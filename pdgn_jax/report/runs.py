"""The run directories below an experiment: load them, check they are comparable, pick each
seed's final reward, and say which runs and seeds are left out and why.

Reads only the plain files of docs/run-format.md (numpy only; never jax at import). Problems that
make a comparison wrong (different envs, one algorithm twice with clashing seeds) are
`ReportError`s; problems a reader must know about (missing seeds, unfinished runs, other budgets)
are warnings, printed and put at the top of report.md.

What never reaches the statistics (each named in the warnings and the runs table):
- a seed whose final evaluation(s) are missing or non-finite (a literal NaN/Infinity in
  metrics.jsonl, or null on a scheduled evaluation episode: the runner writes NaN as null);
- the seeds of a run whose summary.json says status "failed" (it diverged: its last good
  evaluation is not a final reward), unless `include_failed` counts them as an interrupted run's;
- the seeds of a run whose metrics.jsonl is corrupt (a bad line before its last: a kill can only
  tear the last line, which is dropped as rundir.read_jsonl does for a resume).
A summary.json that is not valid JSON makes its run incomplete ("unreadable"), not the report fail.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdgn_jax.algorithms import ALGORITHMS
from pdgn_jax.errors import UserError

# the report's names, in the paper's column order (pdgn_jax/algorithms.py); unknown algorithms
# follow, sorted
DISPLAY_NAMES = {name: a.display for name, a in ALGORITHMS.items()}
ALGO_ORDER = list(DISPLAY_NAMES)
# keys that legitimately differ between two runs of one algorithm that are merged
RUN_SPECIFIC_KEYS = ("seeds", "out", "resume")


class ReportError(UserError):
    """The runs cannot be reported as asked; one line, shown by the CLI as a user error (every
    command that reads a report's files, `pdgn ladder` among them, gets that for free)."""


def display_name(algo: str) -> str:
    return DISPLAY_NAMES.get(algo, algo)


def algo_sort_key(algo: str) -> tuple:
    return (ALGO_ORDER.index(algo), "") if algo in ALGO_ORDER else (len(ALGO_ORDER), algo)


@dataclass
class Run:
    """One run directory. train/test: seed -> (episodes i64[T], rewards f64[T]), episode-sorted."""

    path: Path
    config: dict
    summary: dict | None
    train: dict[int, tuple[np.ndarray, np.ndarray]]
    test: dict[int, tuple[np.ndarray, np.ndarray]]
    notes: list[str] = field(default_factory=list)  # load-time problems, become warnings
    logged: dict[int, int] = field(default_factory=dict)  # seed -> episodes with a row
    # seed -> its evaluations in episode order, (episode, reward or None when missing/non-finite)
    evals: dict[int, list[tuple[int, float | None]]] = field(default_factory=dict)
    summary_error: str | None = None  # why summary.json could not be read
    metrics_error: str | None = None  # why metrics.jsonl is corrupt: the run is left out whole
    metric: str = "test_reward"  # the metrics.jsonl column read as the evaluations

    @property
    def failed(self) -> bool:
        return (self.summary or {}).get("status") == "failed"

    @property
    def algo(self) -> str:
        return self.config["algo"]

    @property
    def seeds(self) -> list[int]:
        return list(self.config["seeds"])

    @property
    def env_key(self) -> str:
        return f"{self.config['env']} {json.dumps(self.config.get('env_overrides') or {})}"


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ReportError(f"cannot read {path}: {e}") from None


def find_runs(root: Path) -> list[Path]:
    """Every folder below root (root included) holding a config.json, outside checkpoints/ and
    hidden folders (judged below root only, so a root under ~/.cache still works)."""
    found = []
    for p in root.rglob("config.json"):
        inner = p.relative_to(root).parts[:-1]
        if "checkpoints" not in inner and not any(part.startswith(".") for part in inner):
            found.append(p.parent)
    return sorted(found)


def _finite(x) -> float | None:
    """x as a float when it is a finite number, else None (NaN, ±Infinity, null, a string)."""
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        return None
    return float(x)


class UnreadableSummary(ValueError):
    """A summary.json that exists but is not a JSON object (torn, or not JSON); str() says why."""


def read_summary(run_dir) -> dict:
    """A run directory's summary.json as a dict; {} when it has none (still running, or killed).
    Raises UnreadableSummary when the file is torn or not a JSON object (one line saying why)."""
    path = Path(run_dir) / "summary.json"
    if not path.exists():
        return {}
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise UnreadableSummary(f"summary.json unreadable ({e})") from None
    if not isinstance(summary, dict):
        raise UnreadableSummary("summary.json unreadable (not a JSON object)")
    return summary


def _is_eval_episode(config: dict, episode: int) -> bool:
    """docs/run-format.md's evaluation schedule, when config.json states it."""
    every, total = config.get("eval_every"), config.get("episodes")
    if not (isinstance(every, int) and isinstance(total, int) and every >= 1):
        return False
    return episode % every == every - 1 or episode == total - 1


def _read_rows(path: Path) -> tuple[dict, list[str], str | None]:
    """metrics.jsonl as {(seed, episode): row}, the notes, and why the file is corrupt (or None).
    rundir.read_jsonl drops a torn last line (a run still going, or killed) and refuses a bad
    earlier line, which no kill can make; here that refusal flags the run instead of failing."""
    # imported here: rundir imports jax (via pdgn_jax.config), which the report must not import
    # just to be loaded (test_report_does_not_import_jax)
    from pdgn_jax.errors import UserError
    from pdgn_jax.report.files import read_jsonl

    try:
        lines, torn = read_jsonl(path / "metrics.jsonl")
    except UserError as e:
        return {}, [], str(e)
    except OSError as e:
        return {}, [], f"metrics.jsonl unreadable ({e})"
    rows, notes, bad = {}, [], 0
    for row in lines:
        try:
            # last row wins: a resumed run re-logs the episodes after its last checkpoint
            rows[(int(row["seed"]), int(row["episode"]))] = row
        except (KeyError, TypeError, ValueError):
            bad += 1  # valid JSON but not a row (no seed or episode)
    if torn:
        notes.append("a torn last line of metrics.jsonl dropped (a run still going, or killed)")
    if bad:
        notes.append(f"{bad} line(s) of metrics.jsonl without a seed and episode skipped")
    return rows, notes, None


def load_run(path: Path, metric: str = "test_reward") -> Run:
    """One run directory; its evaluations are the `metric` column of metrics.jsonl (the final
    metric an experiment declares: test_reward, or e.g. test_success for Goal's P(goal))."""
    config = _read_json(path / "config.json")
    missing = [k for k in ("env", "algo", "seeds") if k not in config]
    if missing:
        raise ReportError(f"{path / 'config.json'} lacks {', '.join(missing)}")
    summary, summary_error = None, None
    if (path / "summary.json").exists():
        try:
            summary = read_summary(path)
        except UnreadableSummary as e:
            summary_error = str(e)
    rows, notes, metrics_error = _read_rows(path)
    seeds = set(config["seeds"])
    stray = sorted({s for s, _ in rows} - seeds)
    if stray:
        notes.append(f"rows for seeds {stray} not in config.json ignored")
    train, test, evals, bad_train = {}, {}, {}, 0
    for seed in config["seeds"]:
        mine = sorted((e, r) for (s, e), r in rows.items() if s == seed)
        rewards = [(e, r.get("train_reward")) for e, r in mine]
        bad_train += sum(v is not None and _finite(v) is None for _, v in rewards)
        train[seed] = _series(rewards)
        # an evaluation row: a scheduled evaluation episode, or any row with a test reward
        evals[seed] = [
            (e, _finite(r.get(metric)))
            for e, r in mine
            if r.get(metric) is not None or _is_eval_episode(config, e)
        ]
        test[seed] = _series(evals[seed])
    if bad_train:
        notes.append(f"{bad_train} non-finite train reward(s) left out of the curves")
    logged = {seed: sum(1 for s, _ in rows if s == seed) for seed in config["seeds"]}
    return Run(
        path,
        config,
        summary,
        train,
        test,
        notes,
        logged,
        evals,
        summary_error,
        metrics_error,
        metric,
    )


def _series(pairs) -> tuple[np.ndarray, np.ndarray]:
    """(episodes, values) of the pairs whose value is a finite number."""
    pairs = [(e, _finite(v)) for e, v in pairs]
    pairs = [(e, v) for e, v in pairs if v is not None]
    return np.array([e for e, _ in pairs], dtype=np.int64), np.array([v for _, v in pairs], float)


def incomplete_reasons(run: Run) -> list[str]:
    """Why a run is not a finished run of its full budget (empty when it is)."""
    summary, reasons = run.summary, []
    total = (summary or {}).get("episodes_total", run.config.get("episodes"))
    if run.metrics_error:
        reasons.append(run.metrics_error)
    if run.summary_error:
        reasons.append(run.summary_error)
    elif summary is None:
        reasons.append("no summary.json (still running, or killed)")
    elif run.failed:
        reasons.append(f"failed: {summary.get('message') or 'status failed'}")
    elif summary.get("status") != "finished":
        reasons.append(f"status {summary.get('status')!r}")
    elif summary.get("complete") is False:
        reasons.append("summary says complete: false")
    # rows, not train rewards: a fixed controller (os-scripted) logs no training reward
    logged = {s: run.logged.get(s, 0) for s in run.seeds}
    if total and not run.metrics_error and min(logged.values(), default=0) < total:
        reasons.append(f"metrics.jsonl holds {min(logged.values())} of {total} episodes")
    return reasons


def _summary_disagrees(run: Run) -> bool:
    """A finished run's summary must restate its last evaluations (a trainer bug otherwise)."""
    finals = (run.summary or {}).get(f"final_{run.metric}")
    if not isinstance(finals, list) or len(finals) != len(run.seeds):
        return False
    last = [run.test[s][1][-1] if len(run.test[s][1]) else None for s in run.seeds]
    return any(
        (a is None) != (b is None) or (a is not None and not math.isclose(a, b, rel_tol=1e-6))
        for a, b in zip(map(_finite, finals), last)
    )


@dataclass
class Algo:
    """All seeds of one algorithm (one run, or several merged runs with disjoint seeds)."""

    algo: str
    runs: list[Run]
    finals: dict[int, float] = field(default_factory=dict)  # seed -> final test reward
    final_episodes: dict[int, list[int]] = field(default_factory=dict)  # the evals averaged
    left_out: dict[int, str] = field(default_factory=dict)  # seed -> why it has no final reward

    @property
    def name(self) -> str:
        return display_name(self.algo)

    def series(self, kind: str) -> list[tuple[np.ndarray, np.ndarray]]:
        return [getattr(r, kind)[s] for r in self.runs for s in r.seeds if s in self.finals]


def _merge(runs: list[Run]) -> list[Run]:
    """Runs of one algorithm merge when their seeds are disjoint and their configs equal."""
    first = runs[0]
    for other in runs[1:]:
        overlap = sorted(set(first.seeds) & set(other.seeds))
        keys = set(first.config) | set(other.config)
        differ = sorted(
            k for k in keys - set(RUN_SPECIFIC_KEYS) if first.config.get(k) != other.config.get(k)
        )
        if overlap or differ:
            why = f"seeds {overlap} overlap" if overlap else f"configs differ in {differ[:5]}"
            raise ReportError(
                f"two runs of {display_name(first.algo)}: {first.path} and {other.path} "
                f"({why}); move one out of the directory"
            )
    return runs


def collect(
    runs: list[Run], final_window: int, allow_mixed: bool, include_failed: bool = False
) -> tuple[list[Algo], list, list[Run]]:
    """Group runs by algorithm, check comparability, and pick each seed's final reward.
    Returns the algorithms, the warnings and the runs left out whole (failed or corrupt ones)."""
    warnings: list[str] = []
    failed: list[Run] = []
    envs = {}
    for r in runs:
        envs.setdefault(r.env_key, []).append(str(r.path))
    if len(envs) > 1:
        listing = "; ".join(f"{k} ({', '.join(v)})" for k, v in envs.items())
        if not allow_mixed:
            raise ReportError(
                f"runs use different environments: {listing}; pass --allow-mixed to mix them"
            )
        warnings.append(f"runs use different environments (--allow-mixed): {listing}")
    usable = []
    for r in runs:
        warnings += [f"{r.path}: {note}" for note in r.notes]
        if r.metrics_error:
            # no row of a corrupt file is trusted, so not even --include-failed counts it
            warnings.append(
                f"{r.path} ({display_name(r.algo)}) LEFT OUT: {r.metrics_error}; its seeds are "
                "left out of the statistics"
            )
            failed.append(r)
            continue
        if r.failed and not include_failed:
            warnings.append(
                f"{r.path} ({display_name(r.algo)}) FAILED ({'; '.join(incomplete_reasons(r))}); "
                "its seeds are left out of the statistics (--include-failed counts their last "
                "evaluations)"
            )
            failed.append(r)
            continue
        if not any(r.evals[s] for s in r.seeds):
            warnings.append(f"{r.path} ({display_name(r.algo)}): no evaluation rows yet; skipped")
            continue
        if _summary_disagrees(r):
            warnings.append(
                f"{r.path}: summary.json final_test_reward differs from the last evaluation in "
                "metrics.jsonl; the report uses metrics.jsonl"
            )
        reasons = incomplete_reasons(r)
        if reasons:
            warnings.append(
                f"{r.path} ({display_name(r.algo)}) is incomplete: {'; '.join(reasons)}; "
                "its final reward is its last evaluation so far"
            )
        usable.append(r)
    by_algo: dict[str, list[Run]] = {}
    for r in usable:
        by_algo.setdefault(r.algo, []).append(r)
    algos = []
    for name in sorted(by_algo, key=algo_sort_key):
        group = _merge(by_algo[name])
        if len(group) > 1:
            warnings.append(
                f"{display_name(name)}: merged {len(group)} runs with disjoint seeds "
                f"({', '.join(str(r.path) for r in group)})"
            )
        algo = Algo(name, group)
        for r in group:
            for s in r.seeds:
                warnings += _final_reward(algo, r, s, final_window)
        if algo.finals:
            algos.append(algo)
        else:
            warnings.append(f"{algo.name}: no seed has a finite final reward; left out")
    warnings += _cross_checks(algos)
    return algos, warnings, failed


def _final_reward(algo: Algo, r: Run, s: int, final_window: int) -> list[str]:
    """Put seed s's final reward into algo.finals (or why not into algo.left_out); warnings."""
    evals = r.evals[s]
    if not evals:
        algo.left_out[s] = "no evaluation"
        return [f"{r.path}: seed {s} has no evaluation; dropped"]
    out = []
    if len(evals) < final_window:
        out.append(
            f"{r.path}: seed {s} has {len(evals)} evaluations, fewer than "
            f"--final-window {final_window}; all are averaged"
        )
    window = evals[-final_window:]
    bad = [e for e, v in evals if v is None]
    if any(v is None for _, v in window):
        algo.left_out[s] = f"non-finite final test reward (episode {', '.join(map(str, bad))})"
        return [
            *out,
            f"{r.path}: seed {s} has a missing or non-finite test reward at episode(s) "
            f"{', '.join(map(str, bad))}, among its final evaluations; left out of the statistics",
        ]
    if bad:
        out.append(
            f"{r.path}: seed {s} has a missing or non-finite test reward at episode(s) "
            f"{', '.join(map(str, bad))} (not a final one); left out of its curve"
        )
    algo.finals[s] = float(np.mean([v for _, v in window]))
    algo.final_episodes[s] = [e for e, _ in window]
    return out


def _cross_checks(algos: list[Algo]) -> list[str]:
    """Differences between algorithms that make their numbers less comparable."""
    out = []
    most = max((len(a.finals) for a in algos), default=0)
    for a in algos:
        if len(a.finals) < most:
            out.append(
                f"{a.name} has {len(a.finals)} seeds, others up to {most}: "
                "its statistics are less certain and the tests have less power"
            )
    for label, get in (
        ("episode budgets", lambda r: r.config.get("episodes")),
        ("presets", lambda r: r.config.get("preset")),
    ):
        values = {a.name: sorted({str(get(r)) for r in a.runs}) for a in algos}
        if len({tuple(v) for v in values.values()}) > 1:
            listing = ", ".join(f"{n} {'/'.join(v)}" for n, v in values.items())
            out.append(f"algorithms differ in {label}: {listing}")
    last = {a.name: max(e[-1] for e in a.final_episodes.values()) for a in algos}
    if len(set(last.values())) > 1:
        listing = ", ".join(f"{n} {e}" for n, e in last.items())
        out.append(f"final evaluations are at different episodes: {listing}")
    seed_sets = {tuple(sorted(a.finals)) for a in algos}
    if len(seed_sets) > 1 and len({len(s) for s in seed_sets}) == 1:
        out.append("algorithms were run on different seed lists")
    return out
