"""A ladder's report (written by `pdgn ladder`): every learner on every rung, and what each
rung's change costs against the rung it comes from.

A ladder directory holds ladder.json (the rungs, in order, with their settings, the learners,
the references and the env's metric) and one experiment directory per rung, with a run per
algorithm. A seed's final number is its run's `final_<metric>` in summary.json (the mean of the
last evaluation's `final_eval_episodes` greedy episodes). Each seed's value is

    g_s = (R_s − R_floor) / (R_ceiling − R_floor)   with references (spread: still, controller),

R_floor and R_ceiling the references' means over all their seeds' episodes, or the final number
itself on a ladder without references (Platform's learner ladder: the return). Per rung and
learner: the mean over seeds and its percentile-bootstrap 95 % CI (stats.bootstrap_ci with the
mean, seeds resampled). A rung that comes `from` another is read against it: the difference of
the means, its bootstrap CI (each rung's seeds resampled on their own) and a two-sided
Mann–Whitney p; the change *costs* when p < 0.05 and the mean falls. Reads only plain files
(numpy, scipy, matplotlib; never jax), as the experiment report.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pdgn_jax.report import stats
from pdgn_jax.report.runs import ReportError, UnreadableSummary, display_name, read_summary

LADDER_FILE = "ladder.json"
STILL, CONTROLLER = "still", "nearest-landmark"
# what a ladder.json from before these fields meant
LEGACY = {"env": "spread", "references": [STILL, CONTROLLER], "metric": ["test_reward", "reward"]}


def is_ladder(root) -> bool:
    return (Path(root) / LADDER_FILE).is_file()


def read_ladder(root) -> dict:
    try:
        ladder = json.loads((Path(root) / LADDER_FILE).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ReportError(f"{Path(root) / LADDER_FILE} unreadable ({e})") from None
    if not isinstance(ladder, dict) or not isinstance(ladder.get("rungs"), list):
        raise ReportError(f"{Path(root) / LADDER_FILE} has no list of rungs")
    # written before Platform's ladder: spread's, with its two references and the reward
    return {**LEGACY, **ladder}


def _final_episodes(run_dir: Path) -> int | None:
    """How many greedy episodes a seed's final number averages (config.json)."""
    try:
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return config.get("final_eval_episodes") or config.get("eval_episodes")


def _finals(run_dir: Path, column: str) -> tuple[list[float], str]:
    """(the seeds' final numbers of `column`, "" or why the run does not count)."""
    try:
        summary = read_summary(run_dir)
    except UnreadableSummary as e:
        return [], str(e)
    if not summary:
        return [], "not started or no summary.json"
    if not summary.get("complete"):
        return [], f"incomplete ({summary.get('status', 'running')})"
    values = summary.get(f"final_{column}")
    if values is None:
        return [], f"no final_{column} in summary.json"
    return [float("nan") if v is None else float(v) for v in values], ""


def share(finals, still: float, controller: float) -> np.ndarray:
    """g per seed: 0 at standing still (the floor), 1 at the controller (the ceiling)."""
    gap = controller - still
    if not np.isfinite(gap) or gap == 0:
        return np.full(len(finals), np.nan)
    return (np.asarray(finals, float) - still) / gap


def _row(finals: list[float], values: np.ndarray, key: str) -> dict:
    finite = values[np.isfinite(values)]
    ci = stats.bootstrap_ci(finite, np.mean, key=key) if finite.size else (float("nan"),) * 2
    return {
        "final": finals,
        "mean": float(np.mean(finals)),
        "std": float(np.std(finals)),
        "value": values.tolist(),
        "value_mean": float(np.mean(finite)) if finite.size else float("nan"),
        "value_ci": list(ci),
    }


def _rung_algos(rung: dict, learners: list[str]) -> list[str]:
    return [rung["algo"]] if rung.get("algo") else list(learners)


def build_ladder_report(root) -> dict:
    """The ladder as a JSON-ready dict: per rung the references and, per learner, the final
    numbers, each seed's value, its mean and bootstrap CI; each rung against the one it comes
    from (`comparisons`); `missing` lists the runs left out and why."""
    root = Path(root)
    ladder = read_ladder(root)
    references = ladder["references"]
    column, label = ladder["metric"]
    rungs, missing = [], []
    for rung in ladder["rungs"]:
        name = rung["name"]
        refs = {}
        for ref in references:
            finals, why = _finals(root / name / ref, column)
            if why:
                missing.append(f"{name}/{ref}: {why}")
            refs[ref] = float(np.mean(finals)) if finals else float("nan")
        learners = {}
        for algo in _rung_algos(rung, ladder["learners"]):
            finals, why = _finals(root / name / algo, column)
            if why:
                missing.append(f"{name}/{algo}: {why}")
                continue
            values = share(finals, *refs.values()) if refs else np.asarray(finals, float)
            learners[algo] = _row(finals, values, f"{name}/{algo}")
        runs = (*references, *_rung_algos(rung, ladder["learners"]))
        episodes = {a: _final_episodes(root / name / a) for a in runs}
        rungs.append({**rung, "references": refs, "learners": learners, "episodes": episodes})
    target = ladder.get("target")
    return {
        "env": ladder["env"],
        "preset": ladder.get("preset"),
        "seeds": ladder.get("seeds"),
        "sets": ladder.get("sets", []),
        "learners": list(ladder["learners"]),
        "reference_names": list(references),
        "measure": "g" if references else label,
        "metric": column,
        "metric_label": label,
        "target": target,
        "rungs": rungs,
        "comparisons": _comparisons(rungs),
        "verdict": _verdict(rungs, target, ladder["learners"]),
        "missing": missing,
    }


def _comparisons(rungs: list[dict]) -> list[dict]:
    """Each rung that comes `from` another against it, learner by learner (the same algorithm on
    both; a rung of one learner against a parent of one learner whatever their algorithms)."""
    by_name = {r["name"]: r for r in rungs}
    out = []
    for rung in rungs:
        parent = by_name.get(rung.get("from") or "")
        if parent is None:
            continue
        mine, theirs = rung["learners"], parent["learners"]
        pairs = [(a, a) for a in mine if a in theirs]
        if not pairs and len(mine) == 1 and len(theirs) == 1:
            pairs = [(next(iter(mine)), next(iter(theirs)))]
        for algo, parent_algo in pairs:
            x = np.asarray(mine[algo]["value"], float)
            y = np.asarray(theirs[parent_algo]["value"], float)
            x, y = x[np.isfinite(x)], y[np.isfinite(y)]
            if not (x.size and y.size):
                continue
            key = f"{rung['name']}/{algo}-{parent['name']}/{parent_algo}"
            delta = float(x.mean() - y.mean())
            p = float(stats.pairwise_mann_whitney([x, y])[1][0, 1])
            out.append(
                {
                    "rung": rung["name"],
                    "algo": algo,
                    "from": parent["name"],
                    "from_algo": parent_algo,
                    "delta": delta,
                    "delta_ci": list(stats.bootstrap_diff_ci(x, y, key=key)),
                    "p": p,
                    "costs": bool(p < stats.ALPHA and delta < 0),
                }
            )
    return out


def _verdict(rungs: list[dict], target: dict | None, learners) -> str:
    """The pre-declared target on every rung: met, not met (below it, or its run unfinished
    there), or not judged when the target's learner is not among this ladder's learners
    (`pdgn ladder --algos` without it)."""
    if not target:
        return ""
    algo, bar = target["algo"], target["g_at_least"]
    name = display_name(algo)
    if algo not in learners:
        return f"{name} is not among this ladder's learners: not judged"
    runs = [(r["name"], r["learners"].get(algo)) for r in rungs]
    below = [rung for rung, row in runs if row is not None and row["value_mean"] < bar]
    unfinished = [rung for rung, row in runs if row is None]
    if not below and not unfinished:
        return f"{name} reaches g >= {bar} on every rung: target met"
    parts = [f"below g = {bar} on: {', '.join(below)}"] if below else []
    parts += [f"not finished on: {', '.join(unfinished)}"] if unfinished else []
    return f"{name} is {'; '.join(parts)}: target not met"


def _title(report: dict) -> str:
    kind = "learnability ladder" if report["reference_names"] else "learner ladder"
    return f"{report['env'].capitalize()} {kind}"


def _intro(report: dict) -> str:
    learners, refs = report["learners"], report["reference_names"]
    counts = {
        a: {r["episodes"].get(a) for r in report["rungs"]} - {None} for a in (*refs, *learners)
    }

    def episodes(algos):
        return ", ".join(map(str, sorted(set().union(*(counts[a] for a in algos))))) or "?"

    text = (
        f"Preset `{report['preset']}`, seeds {report['seeds']}"
        + (f", `--set {' '.join(report['sets'])}`" if report.get("sets") else "")
        + f". A seed's final number is the mean of {episodes(learners)} greedy episodes after "
        "training"
    )
    if not refs:
        return (
            text + f"; the measure is that final {report['measure']}: the mean over seeds with "
            "a percentile-bootstrap 95 % CI (seeds resampled)."
        )
    floor, ceiling = (display_name(a) for a in refs)
    return (
        text + f" (the references: {episodes(refs)} per seed). "
        f"g = (R − R_floor) / (R_ceiling − R_floor): 0 is {floor.lower()}, 1 the {ceiling}; "
        "the mean over seeds with a percentile-bootstrap 95 % CI (seeds resampled)."
    )


def _comparison_lines(report: dict) -> list[str]:
    rows = report["comparisons"]
    if not rows:
        return []
    m = report["measure"]
    lines = [
        "",
        f"Each rung against the rung it comes from: the change of the mean {m}, its bootstrap "
        "95 % CI (each rung's seeds resampled on their own) and a two-sided Mann–Whitney p. "
        "The rule, fixed before the runs: a change **costs** when p < 0.05 and the mean falls.",
        "",
        f"| rung | from | Δ mean {m} [95 % CI] | Mann–Whitney p | costs? |",
        "| --- | --- | --- | --- | --- |",
    ]
    for c in rows:
        lo, hi = c["delta_ci"]
        lines.append(
            f"| `{c['rung']}` | `{c['from']}` | {c['delta']:+.2f} [{lo:+.2f}, {hi:+.2f}] | "
            f"{c['p']:.3f} | {'**yes**' if c['costs'] else 'no'} |"
        )
    return lines


def render_markdown(report: dict, figure: str | None, curves: str | None = None) -> str:
    learners, refs = report["learners"], report["reference_names"]
    lines = [f"# {_title(report)}", "", _intro(report), ""]
    if report["verdict"]:
        lines += [f"**Pre-declared target:** {report['verdict']}.", ""]
    m = report["measure"]
    cell = f"reward, {m} [95 % CI]" if refs else f"{m} [95 % CI]"
    head = ["rung", "what it is", *(display_name(a) for a in refs)]
    head += [f"{display_name(a)}: {cell}" for a in learners]
    lines += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in report["rungs"]:
        cells = [f"`{r['name']}`", r["description"]]
        cells += [f"{r['references'][a]:.2f}" for a in refs]
        for a in learners:
            row = r["learners"].get(a)
            if row is None:
                cells.append("—")
                continue
            lo, hi = row["value_ci"]
            value = f"**{row['value_mean']:.2f}** [{lo:.2f}, {hi:.2f}]"
            cells.append(f"{row['mean']:.2f} ± {row['std']:.2f}, {value}" if refs else value)
        lines.append("| " + " | ".join(cells) + " |")
    lines += _comparison_lines(report)
    lines += ["", f"Per seed (final {'reward → g' if refs else m}):", ""]
    for r in report["rungs"]:
        for a, row in r["learners"].items():
            if refs:
                seeds = ", ".join(f"{f:.2f} → {g:.2f}" for f, g in zip(row["final"], row["value"]))
            else:
                seeds = ", ".join(f"{f:.3f}" for f in row["final"])
            lines.append(f"- `{r['name']}` {display_name(a)}: {seeds}")
    if figure:
        lines += ["", f"![{m} per rung and learner]({figure})"]
    if curves:
        lines += ["", f"![learning curves]({curves})"]
    if report["missing"]:
        lines += ["", "Left out:", ""] + [f"- {m}" for m in report["missing"]]
    return "\n".join(lines) + "\n"


def plot_ladder(report: dict, stem: Path) -> list[Path]:
    """Grouped bars: the mean value per rung (x) and learner (bars), written over its bar, the CI
    as error bars, lines at 0 and 1 (g's floor and ceiling; Platform's return from nothing to
    the goal)."""
    from matplotlib.figure import Figure

    from pdgn_jax.report.plots import save_figure

    rungs, learners = report["rungs"], report["learners"]
    fig = Figure(figsize=(max(6.0, 1.6 * len(rungs)), 4.6), layout="constrained")
    ax = fig.subplots()
    labelled = set()
    for x, rung in enumerate(rungs):  # each rung's bars side by side, centred on its tick
        present = [a for a in learners if a in rung["learners"]]
        width = 0.8 / max(1, len(present))
        for i, algo in enumerate(present):
            row = rung["learners"][algo]
            mean, (lo, hi) = row["value_mean"], row["value_ci"]
            centre = x - 0.4 + width * (i + 0.5)
            # the mean written over its bar, so that a bar of 0 reads as 0, not as "not run"
            ax.text(centre, max(mean, hi), f"{mean:.2f}", ha="center", va="bottom", fontsize=7)
            ax.bar(
                centre,
                mean,
                width,
                yerr=[[mean - lo], [hi - mean]],
                capsize=3,
                color=f"C{learners.index(algo)}",
                label=None if algo in labelled else display_name(algo),
            )
            labelled.add(algo)
    ax.axhline(0, color="k", lw=0.8)
    ax.axhline(1, color="k", lw=0.8, ls="--")
    target = report.get("target")
    if target:
        ax.axhline(target["g_at_least"], color="C3", lw=0.8, ls=":", label="target")
    ax.set_xticks(
        range(len(rungs)), [r["name"] for r in rungs], rotation=20 if len(rungs) > 6 else 0
    )
    refs = report["reference_names"]
    if refs:
        floor, ceiling = (display_name(a).lower() for a in refs)
        ax.set_ylabel(f"g: 0 = {floor}, 1 = {ceiling}")
    else:
        ax.set_ylabel(f"final {report['measure']}")
    ax.set_title(f"{_title(report)} (mean over seeds, bootstrap 95 % CI)")
    fig.legend(loc="outside lower center", ncols=len(learners) + 1, fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, stem)


def curves_ylabel(report: dict) -> str:
    """The curves are the runs' own evaluations (the metric, e.g. reward), not the share g that
    the final numbers are turned into."""
    label = report.get("metric_label") or report["metric"]
    return f"greedy {label}, mean over seeds"


def plot_ladder_curves(root, report: dict, stem: Path) -> list[Path]:
    """The greedy evaluations of every rung's learner(s) over training: one line per rung and
    learner, the mean over seeds (bands would hide each other; each rung's own report,
    `pdgn report DIR/<rung>`, draws them)."""
    from matplotlib.figure import Figure

    from pdgn_jax.report.plots import curve_band, save_figure
    from pdgn_jax.report.runs import load_run

    fig = Figure(figsize=(10, 5.6), layout="constrained")
    ax = fig.subplots()
    styles = ("-", "--", ":", "-.")
    i = 0
    for rung in report["rungs"]:
        for algo in rung["learners"]:
            run = load_run(Path(root) / rung["name"] / algo, report["metric"])
            band = curve_band(list(run.test.values()))
            ax.plot(
                band.episodes,
                band.mean,
                color=f"C{i % 10}",
                ls=styles[(i // 10) % len(styles)],
                lw=1.5,
                label=f"{rung['name']}: {display_name(algo)}",
            )
            i += 1
    ax.set_xlabel("Episode")
    ax.set_ylabel(curves_ylabel(report))
    ax.set_title(f"{_title(report)}: evaluations during training")
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    return save_figure(fig, stem)


def make_ladder_report(root, out=None) -> int:
    """Write ladder_report.{md,json}, figures/ladder.{png,svg} and the learning curves
    figures/ladder_curves.{png,svg} into `out` (default: root)."""
    out = Path(out or root)
    report = build_ladder_report(root)
    out.mkdir(parents=True, exist_ok=True)
    plot_ladder(report, out / "figures" / "ladder")
    plot_ladder_curves(root, report, out / "figures" / "ladder_curves")
    (out / "ladder_report.json").write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    (out / "ladder_report.md").write_text(
        render_markdown(report, "figures/ladder.png", "figures/ladder_curves.png")
    )
    print(f"pdgn: ladder report: {out / 'ladder_report.md'}")
    for line in report["missing"]:
        print(f"pdgn: left out: {line}")
    return 0
