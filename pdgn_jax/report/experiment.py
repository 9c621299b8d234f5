"""Build an experiment's report: the statistics, the paper's table beside ours, the curves.

Reads only the plain files of docs/run-format.md (numpy/scipy/matplotlib; never jax), so a report
is regenerated in about a second on any machine. `build_report` returns the report as a JSON-ready
dict plus the learning curves; `pdgn_jax.commands.report` renders and writes them. Loading the
runs, checking they are comparable and choosing what is left out is `pdgn_jax.report.runs`.
"""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path

import numpy as np

from pdgn_jax.report import plots, stats
from pdgn_jax.report.runs import (  # noqa: F401  (re-exported: the report's public names)
    ALGO_ORDER,
    DISPLAY_NAMES,
    Algo,
    ReportError,
    Run,
    UnreadableSummary,
    algo_sort_key,
    collect,
    display_name,
    find_runs,
    incomplete_reasons,
    load_run,
    read_summary,
)

STAT_ROWS = {  # the metric (reward, return, P(goal)) is named in the table's heading
    "mean": "mean",
    "std": "standard deviation",
    "best": "best",
    "median": "median",
    "worst": "worst",
}
# The published table an experiment is compared with lives with the experiment:
# experiments/<env>.py's PAPER_TABLE (this paper's numbers, copied so a fresh clone has them).
# A table without its own "source" is this paper's.
PAPER_SOURCE = "P-DGN, Biomimetics 2026, 11(4), 232"
# What a seed's final number is, unless experiments/<env>.py declares METRIC = (column, label):
# the metrics.jsonl column of the evaluations and how the report names it (Goal: P(goal)).
DEFAULT_METRIC = ("test_reward", "test reward")


def _declared(env: str, name: str, default):
    """experiments/<env>.py's `name`, or `default` where the file or the name is missing."""
    try:
        module = importlib.import_module(f"experiments.{env}")
    except ModuleNotFoundError:
        return default
    return getattr(module, name, default)


def experiment_metric(env: str) -> tuple[str, str]:
    """(metrics.jsonl column, label) of the final number experiments/<env>.py reports."""
    return tuple(_declared(env, "METRIC", DEFAULT_METRIC))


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
    env = load_run(paths[0]).config["env"]  # mixed envs are refused below (collect)
    metric, label = experiment_metric(env)
    runs = [load_run(p, metric) for p in paths]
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
        "metric": {"key": metric, "label": label},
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
    verdicts = _verdicts(paper, algos)
    overrides = {json.dumps(r.config.get("env_overrides") or {}) for a in algos for r in a.runs}
    env_differs = sorted(overrides - {json.dumps(_paper_env_overrides(algos[0].runs[0]))})
    differs = [json.loads(o) for o in env_differs]  # our env settings unlike the paper's
    seen = observation_settings(algos[0].runs[0].config["env"])
    return {
        **paper,
        "results": results,
        "source": paper.get("source", PAPER_SOURCE),
        "verdicts": verdicts,
        "env_differs": [d for d in differs if not set(d) <= seen],
        # only what the agents observe differs: the rewards are on the paper's scale
        "observation_differs": [d for d in differs if d and set(d) <= seen],
    }


def observation_settings(env: str) -> set[str]:
    """The env settings that change only what the agents observe, never the reward or the
    dynamics (experiments/<env>.py's OBSERVATION_SETTINGS; none by default)."""
    return set(_declared(env, "OBSERVATION_SETTINGS", ()))


def _verdicts(paper: dict, algos: list[Algo]) -> list[dict]:
    """The table's targets (chosen before looking, in experiments/<env>.py): for each algorithm,
    does the mean over seeds of the final number reach `mean_at_least` with at least `seeds`
    seeds? One entry per target, with what was measured."""
    ours = {a.algo: np.array(list(a.finals.values())) for a in algos}
    out = []
    for algo, target in (paper.get("targets") or {}).items():
        finals = ours.get(algo)
        entry = {"algo": algo, "name": display_name(algo), **target}
        if finals is None:
            out.append({**entry, "measured": None, "n": 0, "met": None, "why": "not run"})
            continue
        mean, n = float(np.mean(finals)), len(finals)
        enough = n >= target.get("seeds", 1)
        met = bool(mean >= target["mean_at_least"]) if enough else None
        why = "" if enough else f"only {n} seeds, the target needs {target['seeds']}"
        out.append({**entry, "measured": mean, "n": n, "met": met, "why": why})
    return out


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
