"""Load the run directories of an experiment, check they are comparable, and build the report.

Reads only the plain files of docs/run-format.md (numpy/scipy/matplotlib; never jax), so a report
is regenerated in about a second on any machine. `build_report` returns the report as a JSON-ready
dict plus the learning curves; `pdgn_jax.commands.report` renders and writes them.
Problems that make a comparison wrong (different envs, one algorithm twice with clashing seeds) are
`ReportError`s; problems a reader must know about (missing seeds, unfinished runs, other budgets)
are warnings, printed and put at the top of report.md.

What never reaches the statistics (each named in the warnings and the runs table):
- a seed whose final evaluation(s) are missing or non-finite (a literal NaN/Infinity in
  metrics.jsonl, or null on a scheduled evaluation episode: the runner writes NaN as null);
- the seeds of a run whose summary.json says status "failed" (it diverged: its last good
  evaluation is not a final reward), unless `include_failed` counts them as an interrupted run's.
A summary.json that is not valid JSON makes its run incomplete ("unreadable"), not the report fail.
"""

from __future__ import annotations

import importlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdgn_jax import plots, stats

DISPLAY_NAMES = {
    "pdgn": "P-DGN",
    "pdgn-r": "P-DGN-R",
    "pdqn": "P-DQN",
    "dqn": "DQN",
    "os-scripted": "OS-scripted",
    "random": "Random",
}
ALGO_ORDER = list(DISPLAY_NAMES)  # the paper's column order; unknown algorithms follow, sorted
STAT_ROWS = {
    "mean": "mean reward",
    "std": "standard deviation",
    "best": "best reward",
    "median": "median reward",
    "worst": "worst reward",
}
# The published table an experiment is compared with lives with the experiment:
# experiments/<env>.py's PAPER_TABLE (this paper's numbers, copied so a fresh clone has them).
PAPER_SOURCE = "P-DGN, Biomimetics 2026, 11(4), 232"
# keys that legitimately differ between two runs of one algorithm that are merged
RUN_SPECIFIC_KEYS = ("seeds", "out", "resume")


class ReportError(Exception):
    """The runs cannot be reported as asked; one line, shown by the CLI as a user error."""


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


def _read_summary(path: Path) -> tuple[dict | None, str | None]:
    """(summary, None), (None, None) when there is none, or (None, why) when it is torn."""
    if not path.exists():
        return None, None
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        return None, f"summary.json unreadable ({e})"
    if not isinstance(summary, dict):
        return None, "summary.json unreadable (not a JSON object)"
    return summary, None


def _is_eval_episode(config: dict, episode: int) -> bool:
    """docs/run-format.md's evaluation schedule, when config.json states it."""
    every, total = config.get("eval_every"), config.get("episodes")
    if not (isinstance(every, int) and isinstance(total, int) and every >= 1):
        return False
    return episode % every == every - 1 or episode == total - 1


def load_run(path: Path) -> Run:
    config = _read_json(path / "config.json")
    missing = [k for k in ("env", "algo", "seeds") if k not in config]
    if missing:
        raise ReportError(f"{path / 'config.json'} lacks {', '.join(missing)}")
    summary, summary_error = _read_summary(path / "summary.json")
    rows, notes, bad = {}, [], 0
    metrics = path / "metrics.jsonl"
    for line in metrics.read_text().splitlines() if metrics.exists() else []:
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            # last row wins: a resumed run re-logs the episodes after its last checkpoint
            rows[(int(row["seed"]), int(row["episode"]))] = row
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            bad += 1  # typically a half-written last line of a run that is still going
    if bad:
        notes.append(f"{bad} unreadable line(s) in metrics.jsonl skipped")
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
            (e, _finite(r.get("test_reward")))
            for e, r in mine
            if r.get("test_reward") is not None or _is_eval_episode(config, e)
        ]
        test[seed] = _series(evals[seed])
    if bad_train:
        notes.append(f"{bad_train} non-finite train reward(s) left out of the curves")
    logged = {seed: sum(1 for s, _ in rows if s == seed) for seed in config["seeds"]}
    return Run(path, config, summary, train, test, notes, logged, evals, summary_error)


def _series(pairs) -> tuple[np.ndarray, np.ndarray]:
    """(episodes, values) of the pairs whose value is a finite number."""
    pairs = [(e, _finite(v)) for e, v in pairs]
    pairs = [(e, v) for e, v in pairs if v is not None]
    return np.array([e for e, _ in pairs], dtype=np.int64), np.array([v for _, v in pairs], float)


def incomplete_reasons(run: Run) -> list[str]:
    """Why a run is not a finished run of its full budget (empty when it is)."""
    summary, reasons = run.summary, []
    total = (summary or {}).get("episodes_total", run.config.get("episodes"))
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
    if total and min(logged.values(), default=0) < total:
        reasons.append(f"metrics.jsonl holds {min(logged.values())} of {total} episodes")
    return reasons


def _summary_disagrees(run: Run) -> bool:
    """A finished run's summary must restate its last evaluations (a trainer bug otherwise)."""
    finals = (run.summary or {}).get("final_test_reward")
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
    Returns the algorithms, the warnings and the runs left out whole (failed ones)."""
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


def build_report(
    root,
    *,
    final_window: int = 1,
    allow_mixed: bool = False,
    smooth: int = plots.SMOOTH,
    algos: list[str] | None = None,
    include_failed: bool = False,
) -> tuple[dict, list]:
    """The report as a JSON-ready dict, and the learning curves (plots.AlgoCurves) to draw.
    `algos` keeps only those algorithms' runs (e.g. the paper table's, leaving out references);
    `include_failed` counts a failed run's seeds by their last finite evaluations."""
    root = Path(root)
    if not root.is_dir():
        raise ReportError(f"{root} is not a directory")
    if final_window < 1:
        raise ReportError("--final-window must be at least 1")
    paths = find_runs(root)
    if not paths:
        raise ReportError(f"no run directories (folders with a config.json) below {root}")
    runs = [load_run(p) for p in paths]
    if algos is not None:
        missing = sorted(set(algos) - {r.algo for r in runs})
        if missing:
            raise ReportError(f"no runs of {', '.join(missing)} below {root}")
        runs = [r for r in runs if r.algo in algos]
    algos, warnings, failed = collect(runs, final_window, allow_mixed, include_failed)
    if not algos:
        raise ReportError(f"no run below {root} has a final reward: {'; '.join(warnings)}")
    groups = [np.array(list(a.finals.values())) for a in algos]
    names = [a.name for a in algos]
    report = {
        "source_dir": str(root),
        "env": sorted({r.config["env"] for a in algos for r in a.runs}),
        "env_overrides": algos[0].runs[0].config.get("env_overrides") or {},
        "presets": sorted({str(r.config.get("preset")) for a in algos for r in a.runs}),
        "final_window": final_window,
        "algorithms": [_algo_entry(a, root) for a in algos],
        "left_out_runs": [
            {**_run_entry(r, root), "algo": r.algo, "name": display_name(r.algo)} for r in failed
        ],
        "table": {
            "rows": list(STAT_ROWS),
            "std": "sample standard deviation (ddof = 1)",
            "values": {a.name: stats.summary_row(g) for a, g in zip(algos, groups)},
        },
        "alpha": stats.ALPHA,
        **_tests(names, groups),
        "iqm": _iqm(algos, groups),
        "paper": _paper(algos),
        "warnings": warnings,
    }
    longest = max(len(e) for a in algos for e, _ in a.series("train"))
    window = plots.smooth_window(smooth, longest)
    curves = [
        plots.algo_curves(
            a.name, _colour(a.algo, algos), a.series("train"), a.series("test"), window
        )
        for a in algos
    ]
    report["figure"] = {"smooth_window": window, "requested_window": smooth, "band": "min–max"}
    for c in curves:
        if not len(c.test.episodes):
            warnings.append(f"{c.label}: its seeds share no evaluation episode; no test curve")
    return _clean(report), curves


def _algo_entry(a: Algo, root: Path) -> dict:
    return {
        "algo": a.algo,
        "name": a.name,
        "seeds": sorted(a.finals),
        "final_test_reward": {str(s): v for s, v in sorted(a.finals.items())},
        "final_eval_episodes": {str(s): e for s, e in sorted(a.final_episodes.items())},
        "left_out_seeds": {str(s): why for s, why in sorted(a.left_out.items())},
        "runs": [_run_entry(r, root) for r in a.runs],
    }


def _run_entry(r: Run, root: Path) -> dict:
    status = "unreadable summary.json" if r.summary_error else "no summary.json"
    return {
        "path": r.path.relative_to(root).as_posix() or ".",
        "seeds": r.seeds,
        "preset": r.config.get("preset"),
        "episodes": r.config.get("episodes"),
        "changed": preset_changes(r),
        "status": (r.summary or {}).get("status", status),
        "incomplete": incomplete_reasons(r),
    }


def _tests(names: list[str], groups: list[np.ndarray]) -> dict:
    if len(groups) < 2:
        return {"kruskal_wallis": None, "posthoc": None}
    kw = stats.kruskal_wallis(groups)
    sizes = [len(g) for g in groups]
    dunn_z, dunn_p = stats.dunn(groups)
    mwu_u, mwu_p = stats.pairwise_mann_whitney(groups)
    m = len(groups) * (len(groups) - 1) // 2
    mwu_floor = min(
        stats.mann_whitney_min_p(a, b) for i, a in enumerate(sizes) for b in sizes[i + 1 :]
    )

    def matrix(x: np.ndarray) -> dict:
        return {a: {b: x[i, j] for j, b in enumerate(names) if i != j} for i, a in enumerate(names)}

    return {
        "kruskal_wallis": {
            **kw._asdict(),
            "significant": bool(kw.p < stats.ALPHA),
            "n_per_algorithm": dict(zip(names, sizes)),
            "min_attainable_p": stats.kruskal_min_p(sizes),
        },
        "posthoc": {
            "correction": "holm",
            "pairs": m,
            "dunn": {
                "role": "primary: Dunn's test on the pooled Kruskal–Wallis ranks, tie-corrected",
                "z": matrix(dunn_z),
                "p": matrix(dunn_p),
                "p_holm": matrix(stats.holm_matrix(dunn_p)),
            },
            "mann_whitney": {
                "role": "secondary: two-sided Mann–Whitney U per pair (exact when n ≤ 8, no ties)",
                "U": matrix(mwu_u),
                "p": matrix(mwu_p),
                "p_holm": matrix(stats.holm_matrix(mwu_p)),
                "min_attainable_p_holm": min(1.0, m * mwu_floor),
            },
        },
    }


def _iqm(algos: list[Algo], groups: list[np.ndarray]) -> dict:
    out = {
        "resamples": stats.N_RESAMPLES,
        "seed": stats.BOOTSTRAP_SEED,
        "method": "percentile bootstrap over seeds, resampled within each algorithm",
        "values": {},
    }
    for a, g in zip(algos, groups):
        out["values"][a.name] = {
            "iqm": stats.iqm(g),
            "iqm_ci95": stats.bootstrap_ci(g, stats.iqm, key=a.algo),
            "mean": float(np.mean(g)),
            "mean_ci95": stats.bootstrap_ci(g, np.mean, key=a.algo),
        }
    return out


def paper_table(env: str) -> dict | None:
    """experiments/<env>.py's PAPER_TABLE (table, episodes, results by algo), None if none."""
    try:
        return getattr(importlib.import_module(f"experiments.{env}"), "PAPER_TABLE", None)
    except ModuleNotFoundError:
        return None


def _paper(algos: list[Algo]) -> dict | None:
    envs = {r.config["env"] for a in algos for r in a.runs}
    paper = paper_table(envs.pop()) if len(envs) == 1 else None
    if paper is None:
        return None
    results = {display_name(k): v for k, v in paper["results"].items()}
    overrides = {json.dumps(r.config.get("env_overrides") or {}) for a in algos for r in a.runs}
    env_differs = sorted(overrides - {json.dumps(_paper_env_overrides(algos[0].runs[0]))})
    return {
        **paper,
        "results": results,
        "source": PAPER_SOURCE,
        "env_differs": [json.loads(o) for o in env_differs],  # our env settings unlike the paper's
    }


def _preset(run, preset: str) -> dict | None:
    """What experiments/<env>.py sets for the run's algo under `preset`, None if nothing."""
    from experiments import preset_settings

    try:
        return preset_settings(run.config["env"], preset, run.config["algo"])
    except (ModuleNotFoundError, AttributeError, KeyError, TypeError):
        return None


def _paper_env_overrides(run) -> dict:
    """The env overrides of the env's `paper` preset (experiments/<env>.py), {} if it has none."""
    return dict((_preset(run, "paper") or {}).get("env_overrides") or {})


def _same(a, b) -> bool:
    """Equal as JSON (a preset's tuples are a config.json's lists)."""
    return json.loads(json.dumps(a)) == json.loads(json.dumps(b))


def preset_changes(run) -> dict:
    """The settings of a run's config.json that differ from what its preset in
    experiments/<env>.py sets for its algo (e.g. `--set lr_critic=1e-3`), as {key: value}; env
    settings as "env.<key>"."""
    preset = _preset(run, run.config.get("preset"))
    if preset is None:
        return {}
    changes = {
        k: run.config[k]
        for k, v in preset.items()
        if k != "env_overrides" and k in run.config and not _same(run.config[k], v)
    }
    ours, theirs = run.config.get("env_overrides") or {}, preset.get("env_overrides") or {}
    for k in sorted(set(ours) | set(theirs)):
        if not _same(ours.get(k), theirs.get(k)):
            changes[f"env.{k}"] = ours.get(k)
    return changes


def _colour(algo: str, algos: list[Algo]) -> int:
    """A fixed colour per known algorithm, so figures of different experiments agree."""
    if algo in ALGO_ORDER:
        return ALGO_ORDER.index(algo)
    unknown = [a.algo for a in algos if a.algo not in ALGO_ORDER]
    return len(ALGO_ORDER) + unknown.index(algo)


def _clean(x):
    """JSON-safe copy: numpy scalars to Python, nan/inf to null."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
