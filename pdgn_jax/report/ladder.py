"""The learnability ladder's report: each learner on each rung as the controller's share g.

A ladder directory (written by `pdgn ladder`) holds ladder.json (the rungs, in order, with their
env settings) and one experiment directory per rung, with a run per algorithm: the learners and
the two fixed references of experiments/spread_ladder.py. A seed's final number is its run's
`final_test_reward` (the mean of the last evaluation's `final_eval_episodes` greedy episodes). Per
rung and learner:

    g_s = (R_s − R_still) / (R_ctrl − R_still)        for each seed s,

with R_still and R_ctrl the references' means over all their seeds' episodes, then the mean of g
over seeds and its percentile-bootstrap 95 % CI (stats.bootstrap_ci with the mean, seeds
resampled). Reads only plain files (numpy, matplotlib; never jax), as the experiment report.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pdgn_jax.report import stats
from pdgn_jax.report.runs import ReportError, UnreadableSummary, display_name, read_summary

LADDER_FILE = "ladder.json"
STILL, CONTROLLER = "still", "nearest-landmark"


def is_ladder(root) -> bool:
    return (Path(root) / LADDER_FILE).is_file()


def read_ladder(root) -> dict:
    try:
        ladder = json.loads((Path(root) / LADDER_FILE).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ReportError(f"{Path(root) / LADDER_FILE} unreadable ({e})") from None
    if not isinstance(ladder, dict) or not isinstance(ladder.get("rungs"), list):
        raise ReportError(f"{Path(root) / LADDER_FILE} has no list of rungs")
    return ladder


def _final_episodes(run_dir: Path) -> int | None:
    """How many greedy episodes a seed's final number averages (config.json)."""
    try:
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return config.get("final_eval_episodes") or config.get("eval_episodes")


def _finals(run_dir: Path) -> tuple[list[float], str]:
    """(the seeds' final rewards, "" or why the run does not count)."""
    try:
        summary = read_summary(run_dir)
    except UnreadableSummary as e:
        return [], str(e)
    if not summary:
        return [], "not started or no summary.json"
    if not summary.get("complete"):
        return [], f"incomplete ({summary.get('status', 'running')})"
    finals = [float("nan") if v is None else float(v) for v in summary["final_test_reward"]]
    return finals, ""


def share(finals, still: float, controller: float) -> np.ndarray:
    """g per seed: 0 at standing still, 1 at the controller."""
    gap = controller - still
    if not np.isfinite(gap) or gap == 0:
        return np.full(len(finals), np.nan)
    return (np.asarray(finals, float) - still) / gap


def build_ladder_report(root) -> dict:
    """The ladder as a JSON-ready dict: per rung the references and, per learner, the final
    rewards, g per seed, its mean and bootstrap CI; `missing` lists the runs left out and why."""
    root = Path(root)
    ladder = read_ladder(root)
    rungs, missing = [], []
    for rung in ladder["rungs"]:
        name = rung["name"]
        refs = {}
        for ref in (STILL, CONTROLLER):
            finals, why = _finals(root / name / ref)
            if why:
                missing.append(f"{name}/{ref}: {why}")
            refs[ref] = float(np.mean(finals)) if finals else float("nan")
        learners = {}
        for algo in ladder["learners"]:
            finals, why = _finals(root / name / algo)
            if why:
                missing.append(f"{name}/{algo}: {why}")
                continue
            g = share(finals, refs[STILL], refs[CONTROLLER])
            finite = g[np.isfinite(g)]
            ci = (
                stats.bootstrap_ci(finite, np.mean, key=f"{name}/{algo}")
                if finite.size
                else (float("nan"),) * 2
            )
            learners[algo] = {
                "final": finals,
                "mean": float(np.mean(finals)),
                "std": float(np.std(finals)),
                "g": g.tolist(),
                "g_mean": float(np.mean(finite)) if finite.size else float("nan"),
                "g_ci": list(ci),
            }
        episodes = {a: _final_episodes(root / name / a) for a in (STILL, *ladder["learners"])}
        rungs.append({**rung, "references": refs, "learners": learners, "episodes": episodes})
    target = ladder.get("target")
    return {
        "preset": ladder.get("preset"),
        "seeds": ladder.get("seeds"),
        "sets": ladder.get("sets", []),
        "learners": list(ladder["learners"]),
        "target": target,
        "rungs": rungs,
        "verdict": _verdict(rungs, target),
        "missing": missing,
    }


def _verdict(rungs: list[dict], target: dict | None) -> str:
    if not target:
        return ""
    algo, bar = target["algo"], target["g_at_least"]
    below = [r["name"] for r in rungs if r["learners"].get(algo, {}).get("g_mean", -np.inf) < bar]
    if not below:
        return f"{display_name(algo)} reaches g >= {bar} on every rung: target met"
    return f"{display_name(algo)} is below g = {bar} on: {', '.join(below)}: target not met"


def render_markdown(report: dict, figure: str | None) -> str:
    learners = report["learners"]
    counts = {
        a: {r["episodes"].get(a) for r in report["rungs"]} - {None} for a in (STILL, *learners)
    }
    refs, runs = (", ".join(map(str, sorted(counts[a]))) or "?" for a in (STILL, learners[0]))
    lines = [
        "# Spread learnability ladder",
        "",
        f"Preset `{report['preset']}`, seeds {report['seeds']}"
        + (f", `--set {' '.join(report['sets'])}`" if report.get("sets") else "")
        + f". A seed's final number is the mean of {runs} greedy episodes after training (the "
        f"references: {refs} per seed). "
        "g = (R − R_still) / (R_ctrl − R_still): 0 is standing still, 1 the nearest-landmark "
        "controller; the mean over seeds with a percentile-bootstrap 95 % CI (seeds resampled).",
        "",
    ]
    if report["verdict"]:
        lines += [f"**Pre-declared target:** {report['verdict']}.", ""]
    head = "| rung | what it asks | stand still | controller | " + " | ".join(
        f"{display_name(a)}: reward, g [95 % CI]" for a in learners
    )
    lines += [head + " |", "|" + " --- |" * (4 + len(learners))]
    for r in report["rungs"]:
        cells = [
            f"`{r['name']}`",
            r["description"],
            f"{r['references'][STILL]:.2f}",
            f"{r['references'][CONTROLLER]:.2f}",
        ]
        for a in learners:
            row = r["learners"].get(a)
            if row is None:
                cells.append("—")
                continue
            lo, hi = row["g_ci"]
            g = f"**{row['g_mean']:.2f}** [{lo:.2f}, {hi:.2f}]"
            cells.append(f"{row['mean']:.2f} ± {row['std']:.2f}, {g}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Per seed (final reward → g):", ""]
    for r in report["rungs"]:
        for a, row in r["learners"].items():
            seeds = ", ".join(f"{f:.2f} → {g:.2f}" for f, g in zip(row["final"], row["g"]))
            lines.append(f"- `{r['name']}` {display_name(a)}: {seeds}")
    if figure:
        lines += ["", f"![g per rung and learner]({figure})"]
    if report["missing"]:
        lines += ["", "Left out:", ""] + [f"- {m}" for m in report["missing"]]
    return "\n".join(lines) + "\n"


def plot_ladder(report: dict, stem: Path) -> list[Path]:
    """Grouped bars: g per rung (x) and learner (bars), the CI as error bars, g = 0 and 1 lines."""
    from matplotlib.figure import Figure

    rungs, learners = report["rungs"], report["learners"]
    fig = Figure(figsize=(max(6.0, 1.6 * len(rungs)), 4.6), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(1, len(learners))
    x = np.arange(len(rungs))
    for i, algo in enumerate(learners):
        rows = [r["learners"].get(algo) for r in rungs]
        mean = np.array([row["g_mean"] if row else np.nan for row in rows])
        lo = np.array([row["g_ci"][0] if row else np.nan for row in rows])
        hi = np.array([row["g_ci"][1] if row else np.nan for row in rows])
        err = np.stack([mean - lo, hi - mean])
        pos = x - 0.4 + width * (i + 0.5)
        ax.bar(pos, mean, width, yerr=err, capsize=3, color=f"C{i}", label=display_name(algo))
    ax.axhline(0, color="k", lw=0.8)
    ax.axhline(1, color="k", lw=0.8, ls="--")
    target = report.get("target")
    if target:
        ax.axhline(target["g_at_least"], color="C3", lw=0.8, ls=":", label="target")
    ax.set_xticks(x, [r["name"] for r in rungs])
    ax.set_ylabel("g: 0 = stand still, 1 = controller")
    ax.set_title("Spread learnability ladder (mean over seeds, bootstrap 95 % CI)")
    fig.legend(loc="outside lower center", ncols=len(learners) + 1, fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    return paths


def make_ladder_report(root, out=None) -> int:
    """Write ladder_report.{md,json} and figures/ladder.{png,svg} into `out` (default: root)."""
    out = Path(out or root)
    report = build_ladder_report(root)
    out.mkdir(parents=True, exist_ok=True)
    plot_ladder(report, out / "figures" / "ladder")
    (out / "ladder_report.json").write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    (out / "ladder_report.md").write_text(render_markdown(report, "figures/ladder.png"))
    print(f"pdgn: ladder report: {out / 'ladder_report.md'}")
    for line in report["missing"]:
        print(f"pdgn: left out: {line}")
    return 0
