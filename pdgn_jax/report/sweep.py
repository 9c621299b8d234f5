"""`pdgn report DIR` for a sweep: DIR/sweep.json and one run directory per point.

An experiment report asks whether algorithms differ (rank tests); a sweep report asks which of
many settings of one algorithm to confirm, so it ranks the points by one statistic named in
advance (the mean over seeds of the final evaluation) and says why the winner is optimistic.
A point whose run is missing, unfinished, failed or lacks a finite final evaluation for any seed
is listed with the reason and never ranked: a half-trained point would be ranked on another
budget. Reads only the plain files of docs/run-format.md (numpy/matplotlib; never jax at import).
"""

from __future__ import annotations

import csv
import json
import math
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdgn_jax.report import plots_sweep, stats
from pdgn_jax.report.experiment import _clean, experiment_metric
from pdgn_jax.report.plots_sweep import as_given, is_number, value_key
from pdgn_jax.report.runs import ReportError, incomplete_reasons, load_run

SWEEP_FILE = "sweep.json"
TOP = 3  # the best points marked in the table and the figure


@dataclass
class Point:
    """One point of the sweep and what its run gave; finals/areas: seed -> value."""

    index: int
    dir: str
    settings: dict
    program: int | None
    seeds: list[int]
    finals: dict[int, float] = field(default_factory=dict)
    final_episodes: dict[int, list[int]] = field(default_factory=dict)
    areas: dict[int, float] = field(default_factory=dict)
    finished: int = 0  # seeds that ran every episode and have a finite final evaluation
    problems: list[str] = field(default_factory=list)  # why it is not ranked (empty: ranked)
    notes: list[str] = field(default_factory=list)  # warnings that do not unrank it


def read_sweep(root: Path) -> dict:
    """sweep.json, checked just enough that a torn or foreign file is one line, not a traceback."""
    path = root / SWEEP_FILE
    try:
        sweep = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ReportError(f"cannot read {path}: {e}") from None
    points = sweep.get("points") if isinstance(sweep, dict) else None
    if not isinstance(points, list) or not all(
        isinstance(p, dict)
        and isinstance(p.get("dir"), str)
        and isinstance(p.get("settings"), dict)
        for p in points
    ):
        raise ReportError(f"{path} has no list of points with a dir and settings each")
    if not points:
        raise ReportError(f"{path} lists no points")
    missing = [k for k in ("env", "algo", "preset", "seeds") if k not in sweep]
    if missing:
        raise ReportError(f"{path} lacks {', '.join(missing)}")
    return sweep


def _same(a, b) -> bool:
    """Equal settings; numbers to 1e-6 (a config may hold a value the sweep wrote as 1e-3)."""
    if is_number(a) and is_number(b):
        return math.isclose(a, b, rel_tol=1e-6)
    return json.loads(json.dumps(a)) == json.loads(json.dumps(b))


def _disagreements(config: dict, sweep: dict, settings: dict) -> list[str]:
    """Where a point's config.json contradicts sweep.json (a bug of whoever wrote them)."""
    out = [
        f"config.json has {key} {config.get(key)!r}, sweep.json {sweep[key]!r}"
        for key in ("env", "algo", "preset")
        if key in sweep and config.get(key) != sweep[key]
    ]
    if "seeds" in sweep and list(config.get("seeds", [])) != list(sweep["seeds"]):
        out.append(f"config.json has seeds {config.get('seeds')}, sweep.json {sweep['seeds']}")
    env = config.get("env_overrides") or {}
    for key, value in settings.items():
        have = config[key] if key in config else env.get(key, value)
        if not _same(have, value):
            out.append(
                f"config.json has {key} = {json.dumps(have)}, sweep.json {json.dumps(value)}"
            )
    return out


def load_point(root: Path, sweep: dict, index: int, metric: str, final_window: int) -> Point:
    entry = sweep["points"][index]
    point = Point(
        index, entry["dir"], entry["settings"], entry.get("program"), list(sweep.get("seeds", []))
    )
    path = root / entry["dir"]
    if not (path / "config.json").exists():
        point.problems.append("no run directory" if not path.is_dir() else "no config.json")
        return point
    try:
        run = load_run(path, metric)
    except ReportError as e:
        point.problems.append(str(e))
        return point
    point.seeds = run.seeds
    point.problems += incomplete_reasons(run)
    point.notes += run.notes + _disagreements(run.config, sweep, entry["settings"])
    total = (run.summary or {}).get("episodes_total", run.config.get("episodes"))
    for s in run.seeds:
        window = run.evals[s][-final_window:]  # fewer than K evaluations: all are averaged
        if not window or any(v is None for _, v in window):
            point.problems.append(f"seed {s} has no finite final evaluation")
            continue
        point.finals[s] = float(np.mean([v for _, v in window]))
        point.final_episodes[s] = [e for e, _ in window]
        point.areas[s] = float(np.mean(run.test[s][1]))
        if len(run.test[s][1]) < len(run.evals[s]):
            point.notes.append(f"seed {s}: a missing evaluation is left out of its area")
        if not run.failed and (not total or run.logged.get(s, 0) >= total):
            point.finished += 1
    return point


def _entry(p: Point) -> dict:
    """A point as report.json holds it; statistics only for a ranked point."""
    entry = {
        "index": p.index,
        "dir": p.dir,
        "settings": p.settings,
        "program": p.program,
        "ranked": not p.problems,
        "rank": None,
        "best": False,
        "state": "; ".join(p.problems) or "complete",
        "seeds": p.seeds,
        "seeds_finished": p.finished,
        "final": {str(s): v for s, v in sorted(p.finals.items())},
        "final_eval_episodes": {str(s): e for s, e in sorted(p.final_episodes.items())},
        "mean": None,
        "std": None,
        "iqm": None,
        "iqm_ci95": None,
        "area": None,
    }
    if p.problems:
        return entry
    x = np.array([p.finals[s] for s in p.seeds])
    row = stats.summary_row(x)
    return {
        **entry,
        "mean": row["mean"],
        "std": row["std"],
        "iqm": stats.iqm(x),
        "iqm_ci95": list(stats.bootstrap_ci(x, stats.iqm, key=p.dir)),
        "area": float(np.mean([p.areas[s] for s in p.seeds])),
    }


def _typed(value):
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def axis_values(sweep: dict, points: list[dict], name: str) -> list:
    """The values of one setting in the order a reader expects: a grid's list as written (then
    any value a point has beyond it), else the distinct values of the points, sorted if numeric."""
    given = (sweep.get("axes") or {}).get(name)
    if sweep.get("mode") == "grid" and isinstance(given, list):
        # sweep.json keeps a grid's values as typed on the command line ("1e-3"); the points
        # hold them parsed (0.001), as JSON where they are (config.parse_value, without its
        # import of jax)
        given = [_typed(v) for v in given]
    values = [p["settings"].get(name) for p in points]
    distinct = list(
        {value_key(v): v for v in (given if isinstance(given, list) else []) + values}.values()
    )
    if not isinstance(given, list) and all(is_number(v) for v in distinct):
        distinct.sort()
    return distinct


def figure_layout(sweep: dict, points: list[dict]) -> tuple[str, list[str]]:
    """("heatmap", [x, y]) for a grid with exactly two settings that take more than one value;
    else ("panels", the swept settings, or every axis when none varies)."""
    names = list(sweep.get("axes") or {}) or sorted({k for p in points for k in p["settings"]})
    swept = [n for n in names if len({value_key(p["settings"].get(n)) for p in points}) > 1]
    if sweep.get("mode") == "grid" and len(swept) == 2:
        return "heatmap", swept
    return "panels", swept or names


def build_sweep_report(directory, final_window: int = 1) -> dict:
    """The sweep's report as a JSON-ready dict: points ranked by mean final metric, the rest
    after them in sweep order, the figure's layout and the warnings."""
    root = Path(directory)
    if final_window < 1:
        raise ReportError("--final-window must be at least 1")
    sweep = read_sweep(root)
    metric, label = experiment_metric(sweep.get("env", ""))
    points = [load_point(root, sweep, i, metric, final_window) for i in range(len(sweep["points"]))]
    entries = [_entry(p) for p in points]
    ranked = sorted((e for e in entries if e["ranked"]), key=lambda e: (-e["mean"], e["index"]))
    if not ranked:
        raise ReportError(
            f"no point of the sweep in {root} is complete (first: {points[0].dir}: "
            f"{entries[0]['state']})"
        )
    for rank, e in enumerate(ranked, 1):
        e.update(rank=rank, best=rank <= TOP)
    warnings = [f"{p.dir}: {note}" for p in points for note in p.notes]
    warnings += [f"{e['dir']} is not ranked: {e['state']}" for e in entries if not e["ranked"]]
    layout, axes = figure_layout(sweep, entries)
    report = {
        "source_dir": str(root),
        **{k: sweep.get(k) for k in ("env", "algo", "preset", "seeds", "sets", "env_sets")},
        **{k: sweep.get(k) for k in ("mode", "axes", "random", "programs")},
        "metric": {"key": metric, "label": label},
        "final_window": final_window,
        "best_rule": f"highest mean over seeds of the final {label}",
        "bootstrap": {"resamples": stats.N_RESAMPLES, "seed": stats.BOOTSTRAP_SEED, "key": "dir"},
        "figure": {
            "layout": layout,
            "settings": axes,
            "values": {n: axis_values(sweep, entries, n) for n in axes},
        },
        "points": ranked + [e for e in entries if not e["ranked"]],
        "warnings": warnings,
    }
    return _clean(report)


def make_sweep_report(directory, out=None, final_window: int = 1) -> int:
    """Build the sweep's report, write it to OUT (default DIR), print the best point."""
    from pdgn_jax.errors import UserError

    try:
        report = build_sweep_report(directory, final_window)
    except ReportError as e:
        raise UserError(str(e)) from None
    paths = write_outputs(report, Path(out or directory))
    for w in report["warnings"]:
        print(f"pdgn: warning: {w}", file=sys.stderr)
    print(best_sentence(report))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def write_outputs(report: dict, out: Path) -> list[Path]:
    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "sweep_report.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    with open(out / "sweep_table.csv", "w", newline="") as f:
        writer = csv.writer(f)
        names = setting_names(report)
        header = ["rank", "best", "dir", *names, "mean", "std", "iqm", "iqm_ci95_lo"]
        writer.writerow([*header, "iqm_ci95_hi", "area", "seeds_finished", "seeds", "state"])
        for p in report["points"]:
            ci = p["iqm_ci95"] or ["", ""]
            numbers = [p[k] for k in ("mean", "std", "iqm")] + ci + [p["area"]]
            writer.writerow(
                [p["rank"] or "", "yes" if p["best"] else "", p["dir"]]
                + [as_given(p["settings"].get(n)) for n in names]
                + ["" if v in (None, "") else repr(v) for v in numbers]
                + [p["seeds_finished"], len(p["seeds"]), p["state"]]
            )
    figs = plots_sweep.plot_sweep(report, out / "figures" / "sweep")
    (out / "sweep_report.md").write_text(markdown(report))
    return [out / "sweep_report.md", out / "sweep_report.json", out / "sweep_table.csv", *figs]


def setting_names(report: dict) -> list[str]:
    names = list(report.get("axes") or {})
    return names + sorted({k for p in report["points"] for k in p["settings"]} - set(names))


def fmt(v, digits: int = 3) -> str:
    return "—" if v is None else f"{v:.{digits}f}".replace("-", "−")


def _settings(p: dict) -> str:
    return ", ".join(f"{k}={as_given(v)}" for k, v in p["settings"].items())


def best_sentence(report: dict) -> str:
    best, points = report["points"][0], report["points"]
    unranked = sum(not p["ranked"] for p in points)
    left = f"; {unranked} not ranked (incomplete)" if unranked else ""
    return (
        f"Best of {len(points) - unranked} ranked points{left}: {best['dir']} ({_settings(best)}), "
        f"mean final {report['metric']['label']} {fmt(best['mean'])} over {len(best['seeds'])} "
        "seeds."
    )


def confirm_command(report: dict) -> str:
    """`pdgn train` of the best point on seeds the sweep did not use."""
    best = report["points"][0]
    sets = {**(report.get("sets") or {}), **best["settings"]}
    sets.update({f"env.{k}": v for k, v in (report.get("env_sets") or {}).items()})
    compact = {k: json.dumps(v, separators=(",", ":")) for k, v in sets.items()}
    args = [f"--set {shlex.quote(f'{k}={v}')}" for k, v in compact.items()]
    seeds = report.get("seeds") or best["seeds"]
    return (
        f"pdgn train --env {report['env']} --algo {report['algo']} --preset {report['preset']} "
        f"{' '.join(args)} --seeds {len(seeds)} --first-seed {max(seeds) + 1}"
    )


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def markdown(report: dict) -> str:
    label, points, k = report["metric"]["label"], report["points"], report["final_window"]
    ranked = [p for p in points if p["ranked"]]
    what = "its last evaluation" if k == 1 else f"the mean of its last {k} evaluations"
    command = f"pdgn report {report['source_dir']}" + (f" --final-window {k}" if k > 1 else "")
    lines = [f"# Sweep: {report['env']}, {report['algo']} (preset {report['preset']})", ""]
    lines += [f"Regenerate with `{command}`.", ""]
    if report["warnings"]:
        lines += ["## Warnings (read before the numbers)", ""]
        lines += [f"- {w}" for w in report["warnings"]] + [""]
    lines += ["## Best point", "", best_sentence(report), ""]
    lines += [
        f'**How "best" is decided** (fixed before looking): the point with the highest mean over '
        f"seeds of the final {label}, where a seed's final {label} is {what}. Rewards are negative "
        f"costs, so higher is better. The top {TOP} are marked ★. Only complete points are ranked.",
        "",
        f"**The winner's curse:** the best of {len(ranked)} points is an optimistic estimate. "
        "Seed noise that helped a point win is part of its mean, so its true value is most likely "
        "lower, and more so the more points there are and the fewer the seeds. Confirm it on "
        "fresh seeds before quoting it, e.g.:",
        "",
        f"    {confirm_command(report)}",
        "",
    ]
    names = setting_names(report)
    rows = []
    for p in points:
        rank = "—" if p["rank"] is None else f"{p['rank']}{' ★' if p['best'] else ''}"
        ci = "—" if p["iqm_ci95"] is None else f"[{fmt(p['iqm_ci95'][0])}, {fmt(p['iqm_ci95'][1])}]"
        spread = "—" if p["mean"] is None else f"{fmt(p['mean'])} ± {fmt(p['std'])}"
        rows.append(
            [rank, *(as_given(p["settings"].get(n)) for n in names), spread, fmt(p["iqm"]), ci]
            + [fmt(p["area"]), f"{p['seeds_finished']}/{len(p['seeds'])}", p["state"], p["dir"]]
        )
    header = ["rank", *names, "mean ± std", "IQM", "IQM 95 % CI", "area", "seeds", "state"]
    lines += ["## Points", "", *_md_table([*header, "run"], rows), ""]
    lines += [
        f"Table 1. One row per point, best first; points that are not complete follow, unranked. "
        f"mean ± std: the final {label} over seeds (sample std, ddof = 1). IQM: interquartile "
        "mean over seeds (Agarwal et al. 2021), 95 % CI by percentile bootstrap over seeds "
        f"({report['bootstrap']['resamples']} resamples, RNG keyed by the point's directory, so "
        "reproducible); with few seeds it never reaches beyond the observed seeds, so read it as a "
        f"spread. area: the learning-curve area, the mean of the {label} over all of a seed's "
        "evaluations (not only the final one), averaged over seeds; of two points with equal "
        "final values, the higher area learned sooner. seeds: seeds that finished every episode.",
        "",
        "## Figure",
        "",
        "![Sweep](figures/sweep.png)",
        "",
        _caption(report),
        "",
    ]
    return "\n".join(lines + _sweep_section(report))


def _caption(report: dict) -> str:
    label, fig = report["metric"]["label"], report["figure"]
    if fig["layout"] == "heatmap":
        x, y = fig["settings"]
        return (
            f"Figure 1. Mean final {label} over seeds of each grid point, {x} across and {y} up; "
            f"the values as the sweep gave them, evenly spaced. #n: rank; outlined: the top {TOP}; "
            "grey: a point that is not complete (not ranked)."
        )
    return (
        f"Figure 1. Final {label} against each swept setting (one panel each): small dots, one per "
        f"seed; diamonds, the mean over seeds; stars, the top {TOP}. A numeric axis is "
        "logarithmic when all its values are positive and span at least 10×. Points that are not "
        "complete are not drawn."
    )


def _sweep_section(report: dict) -> list[str]:
    axes = report.get("axes") or {}
    lines = ["## The sweep", ""]
    lines += [f"- mode: {report.get('mode')}"]
    if report.get("random"):
        lines += [f"- random: {json.dumps(report['random'])}"]
    lines += [f"- axis {name}: {json.dumps(spec)}" for name, spec in axes.items()]
    lines += [f"- fixed settings: {json.dumps(report.get('sets') or {})}"]
    lines += [f"- fixed env settings: {json.dumps(report.get('env_sets') or {})}"]
    lines += [f"- seeds: {json.dumps(report.get('seeds'))}"]
    for i, prog in enumerate(report.get("programs") or []):
        traced = ", ".join(prog.get("traced") or []) or "none"
        n = len(prog.get("points") or [])
        lines += [f"- program {i} ({prog.get('dir')}): {n} points, traced settings: {traced}"]
    return [*lines, ""]
