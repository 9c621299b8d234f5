"""`pdgn report DIR`: the statistical report of every run below DIR, as a reviewer reads it.

pdgn_jax.report.experiment computes (a JSON-ready dict); this module renders it: report.md
(warnings first,
the paper-style table, Kruskal–Wallis, post-hoc matrices, IQM + bootstrap CIs, the figure, the run
list), report.json, table.csv and figures/learning_curves.{png,svg}.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument(
        "dir",
        help="experiment directory (every folder below with a config.json), or a sweep "
        "directory (one with a sweep.json: its points are ranked instead)",
    )
    parser.add_argument(
        "--final-window",
        type=int,
        default=1,
        metavar="K",
        help="final reward of a seed = mean of its last K evaluations (default 1: the last one)",
    )
    parser.add_argument("--out", metavar="OUTDIR", help="write the report here (default: DIR)")
    parser.add_argument(
        "--algos", nargs="+", metavar="ALGO", help="report only these algorithms (default: all)"
    )
    parser.add_argument(
        "--allow-mixed", action="store_true", help="report runs of different envs together"
    )
    parser.add_argument(
        "--include-failed",
        action="store_true",
        help="count a failed run's seeds by their last finite evaluations (default: left out)",
    )
    parser.add_argument(
        "--smooth",
        type=int,
        default=50,
        metavar="W",
        help="train-curve moving-average window in episodes (default 50, at most a tenth of a run)",
    )


def run(args) -> int:
    from pdgn_jax.report.ladder import is_ladder, make_ladder_report

    if is_ladder(args.dir):  # a ladder reads g per rung and learner
        return make_ladder_report(args.dir, out=args.out)
    if (Path(args.dir) / "sweep.json").is_file():  # a sweep ranks points, not algorithms
        from pdgn_jax.report.sweep import make_sweep_report

        return make_sweep_report(args.dir, out=args.out, final_window=args.final_window)
    return make_report(
        args.dir,
        out=args.out,
        final_window=args.final_window,
        allow_mixed=args.allow_mixed,
        smooth=args.smooth,
        algos=args.algos,
        include_failed=args.include_failed,
    )


def make_report(directory, out=None, algos=None, **options) -> int:
    """Build the report of the runs below `directory`, write it, print the KW sentence."""
    from pdgn_jax.errors import UserError
    from pdgn_jax.report import experiment as rep

    try:
        report, curves = rep.build_report(directory, algos=algos, **options)
        paths = write_outputs(report, curves, Path(out or directory))
    except rep.ReportError as e:
        raise UserError(str(e)) from None
    for w in report["warnings"]:
        print(f"pdgn: warning: {w}", file=sys.stderr)
    print(kw_sentence(report))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def write_outputs(report: dict, curves: list, out: Path) -> list[Path]:
    from pdgn_jax.report import plots
    from pdgn_jax.report.experiment import STAT_ROWS

    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    values = report["table"]["values"]
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["statistic", *values])
        for key in [*STAT_ROWS, "n"]:
            writer.writerow(
                [key, *("" if v[key] is None else repr(v[key]) for v in values.values())]
            )
    figs = plots.plot_learning_curves(
        curves, out / "figures" / "learning_curves", title(report), _label(report)
    )
    (out / "report.md").write_text(markdown(report))
    return [out / "report.md", out / "report.json", out / "table.csv", *figs]


def fmt_p(p) -> str:
    if p is None:
        return "n/a"
    return f"{p:.1e}" if p < 0.001 else f"{p:.3f}"


def fmt(v, digits: int = 2) -> str:
    return "—" if v is None else f"{v:.{digits}f}".replace("-", "−")


def _runs_phrase(sizes: dict, noun: str = "runs") -> str:
    """ "5 runs per algorithm", or "5 runs per algorithm (DQN: 3)" when some have other counts."""
    counts = list(sizes.values())
    usual = max(set(counts), key=lambda n: (counts.count(n), n))
    others = ", ".join(f"{name}: {n}" for name, n in sizes.items() if n != usual)
    return f"{usual} {noun} per algorithm" + (f" ({others})" if others else "")


def kw_sentence(report: dict) -> str:
    kw = report["kruskal_wallis"]
    if kw is None:
        return "Only one algorithm was found, so there is no test between algorithms."
    runs = _runs_phrase(kw["n_per_algorithm"])
    if kw["H"] is None:
        return f"A Kruskal–Wallis H test on {runs} could not be computed: all final rewards tie."
    found = "a" if kw["significant"] else "no"
    return (
        f"A Kruskal–Wallis H test on the final {_label(report)} of {runs} found {found} "
        "statistically "
        f"significant difference between the algorithms (H = {kw['H']:.2f}, df = {kw['df']}, "
        f"p = {fmt_p(kw['p'])}; α = {report['alpha']})."
    )


def power_note(report: dict) -> str:
    kw, post = report["kruskal_wallis"], report["posthoc"]
    floor = post["mann_whitney"]["min_attainable_p_holm"]
    note = (
        f"With these sample sizes the smallest p the Kruskal–Wallis test can give (every "
        f"algorithm's runs fully separated) is {fmt_p(kw['min_attainable_p'])}; the smallest "
        f"Holm-adjusted Mann–Whitney p over the {post['pairs']} pairs is {fmt_p(floor)}"
    )
    if floor >= report["alpha"]:
        note += f", so no pairwise Mann–Whitney comparison can reach α = {report['alpha']} here"
    return note + "."


def final_definition(report: dict) -> str:
    k = report["final_window"]
    what = "its last evaluation" if k == 1 else f"the mean of its last {k} evaluations"
    eps = sorted(
        {e for a in report["algorithms"] for v in a["final_eval_episodes"].values() for e in v}
    )
    at = f"episode {eps[0]}" if len(eps) == 1 else f"episodes {eps[0]}–{eps[-1]}"
    return (
        f"The final {_label(report)} of a seed is {what} ({at}; greedy kind, mean parameters, "
        "no ε; mean over the evaluation episodes)."
    )


def _label(report: dict) -> str:
    return (report.get("metric") or {}).get("label", "test reward")


def title(report: dict) -> str:
    return f"Learning curves — {setting(report)}"


def setting(report: dict) -> str:
    """ "spread (quick)", plus the settings every run changed from its preset, if any."""
    changes = {json.dumps(r["changed"]) for a in report["algorithms"] for r in a["runs"]}
    shared = json.loads(changes.pop()) if len(changes) == 1 else {}
    extra = "".join(f", {k}={v}" for k, v in shared.items())
    return f"{', '.join(report['env'])} ({', '.join(report['presets'])}{extra})"


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _matrix(names, cell) -> list[str]:
    rows = [[f"**{a}**", *("—" if a == b else cell(a, b) for b in names)] for a in names]
    return _md_table(["", *names], rows)


def markdown(report: dict) -> str:
    from pdgn_jax.report.experiment import STAT_ROWS

    values = report["table"]["values"]
    names = list(values)
    alpha = report["alpha"]
    lines = [f"# Report: {setting(report)}", ""]
    if report["warnings"]:
        lines += ["## Warnings (read before the numbers)", ""]
        lines += [f"- {w}" for w in report["warnings"]] + [""]
    seeds = {n: v["n"] for n, v in values.items()}
    lines += [f"## Final {_label(report)}", ""]
    lines += _md_table(
        ["", *names],
        [[label, *(fmt(values[n][k]) for n in names)] for k, label in STAT_ROWS.items()]
        + [["seeds", *(str(values[n]["n"]) for n in names)]],
    )
    lines += [
        "",
        f"Table 1. Final {_label(report)} over {_runs_phrase(seeds, 'seeds')}: mean, "
        "standard deviation (sample, ddof = 1), best (max), median, worst (min). "
        + final_definition(report),
        "",
    ]
    if report["paper"]:
        lines += _paper_section(report, names)
    lines += ["## Kruskal–Wallis test", "", kw_sentence(report), ""]
    if report["posthoc"]:
        post = report["posthoc"]
        dunn, mwu = post["dunn"], post["mann_whitney"]

        def cell(p, extra):
            s = fmt_p(p)
            return (f"**{s}**" if p is not None and p < alpha else s) + f" ({extra})"

        lines += [power_note(report), "", "## Post-hoc pairwise comparisons (Holm-adjusted p)", ""]
        lines += [
            f"Primary: Dunn's test on the pooled ranks of the Kruskal–Wallis test, tie-corrected, "
            f"Holm correction over the {post['pairs']} pairs; z > 0 means the row algorithm ranks "
            f"higher (larger reward). Bold: adjusted p < {alpha}.",
            "",
        ]
        lines += _matrix(
            names, lambda a, b: cell(dunn["p_holm"][a][b], f"z = {fmt(dunn['z'][a][b])}")
        )
        lines += [
            "",
            "Secondary: two-sided Mann–Whitney U test per pair (exact when a group has ≤ 8 runs "
            "and there are no ties, else normal approximation), Holm correction; U of the row "
            "algorithm against the column one.",
            "",
        ]
        lines += _matrix(names, lambda a, b: cell(mwu["p_holm"][a][b], f"U = {mwu['U'][a][b]:g}"))
        lines += [""]
    lines += _iqm_section(report, names)
    fig = report["figure"]
    lines += [
        "## Learning curves",
        "",
        "![Learning curves](figures/learning_curves.png)",
        "",
        "Figure 1. Learning curves. Solid lines: mean over seeds; shaded: minimum to maximum over "
        "seeds (as in the paper's Figures 6 and 9). Left: training episodes (ε-greedy), each seed "
        f"smoothed by a trailing moving average over {fig['smooth_window']} episodes before the "
        "band. Right: test evaluations (greedy, no ε), not smoothed. Fixed policies (Random, "
        "OS-scripted) are never trained, so they appear in the right panel only.",
        "",
    ]
    return "\n".join(lines + _runs_section(report))


def _paper_section(report: dict, names: list[str]) -> list[str]:
    from pdgn_jax.report.experiment import STAT_ROWS

    paper, ours = report["paper"], report["table"]["values"]
    both = [n for n in names if n in paper["results"]]
    if not both:  # e.g. only the P-DGN paper's learners on Platform: nothing to set beside
        return [
            f"None of these algorithms is in the published {paper['table']} ({paper['source']}).",
            "",
            *_verdict_lines(report, paper),
        ]
    header = [""] + [f"{n} {who}" for n in both for who in ("(ours)", "(published)")]
    digits = paper.get("digits", 2)
    rows = [
        [label, *(fmt(src[n].get(k), digits) for n in both for src in (ours, paper["results"]))]
        for k, label in STAT_ROWS.items()
    ]
    runs = paper.get("runs", 5)
    runs = f"{runs} runs" if runs else "runs (number not found in the stored text)"
    return [
        f"### Beside the published {paper['table']}",
        "",
        *_md_table(header, rows),
        "",
        f"Published: {paper['source']}, {paper['table']}, {runs} of {paper['episodes']} "
        f"episodes per algorithm; ours: preset {', '.join(report['presets'])}, "
        f"{_episodes(report)} episodes. Algorithms the published table lacks appear in Table 1 "
        "only; — marks a number the published table does not give."
        + (f" {paper['note']}" if paper.get("note") else ""),
        *_env_caveat(paper),
        "",
        *_verdict_lines(report, paper),
    ]


def _verdict_lines(report: dict, paper: dict) -> list[str]:
    """What reproduces: each target of the experiment (fixed before any run) against ours."""
    if not paper.get("verdicts"):
        return []
    lines = ["#### What reproduces", ""]
    for v in paper["verdicts"]:
        target = f"mean final {_label(report)} ≥ {v['mean_at_least']} over ≥ {v.get('seeds', 1)}"
        if v["met"] is None:
            got = f"not decided ({v['why']})"
            if v["measured"] is not None:
                got += f"; mean {fmt(v['measured'], 3)} over {v['n']} seeds"
        else:
            word = "**reproduces**" if v["met"] else "**does not reproduce**"
            got = f"{word}: mean {fmt(v['measured'], 3)} over {v['n']} seeds"
        published = v.get("published")
        pub = f" (published {published})" if published is not None else ""
        lines.append(f"- {v['name']}: target {target} seeds{pub}: {got}.")
    return [*lines, ""]


def _env_caveat(paper: dict) -> list[str]:
    def listed(key):
        return "; ".join(", ".join(f"{k}={v}" for k, v in o.items()) for o in paper.get(key, []))

    if paper.get("env_differs"):
        return [
            f"**Not the paper's environment:** these runs override the env "
            f"({listed('env_differs')}), so their rewards are on another scale than the paper's; "
            "compare the ordering, not the magnitudes."
        ]
    if paper.get("observation_differs"):
        return [
            f"**The paper's environment, another observation:** these runs change only what the "
            f"agents observe ({listed('observation_differs')}); the reward and the dynamics are "
            "the paper's, so the numbers are on its scale."
        ]
    return []


def _episodes(report: dict) -> str:
    budgets = sorted({r["episodes"] for a in report["algorithms"] for r in a["runs"]})
    return "/".join(str(b) for b in budgets)


def _iqm_section(report: dict, names: list[str]) -> list[str]:
    iqm = report["iqm"]

    def ci(c):
        return f"[{fmt(c[0])}, {fmt(c[1])}]"

    rows = []
    for n in names:
        v = iqm["values"][n]
        rows.append([n, fmt(v["iqm"]), ci(v["iqm_ci95"]), fmt(v["mean"]), ci(v["mean_ci95"])])
    return [
        "## Interquartile mean and bootstrap confidence intervals",
        "",
        *_md_table(["", "IQM", "95 % CI", "mean", "95 % CI"], rows),
        "",
        "IQM: mean of the middle 50 % of seeds, the seeds at the quartiles weighted by the "
        "fraction inside (Agarwal et al. 2021; with 5 seeds the weights are 0, .3, .4, .3, 0). "
        "95 % CIs: "
        f"{iqm['method']}, {iqm['resamples']} resamples, RNG seed {iqm['seed']} (deterministic). "
        "A percentile-bootstrap CI never reaches beyond the observed seeds, so with 5 seeds it "
        "understates the uncertainty: read it as a spread, not as a precise interval.",
        "",
    ]


def _runs_section(report: dict) -> list[str]:
    rows = []
    listed = [(a, r, False) for a in report["algorithms"] for r in a["runs"]]
    listed += [(r, r, True) for r in report.get("left_out_runs", [])]
    for a, r, whole in listed:
        seeds = ", ".join(str(s) for s in r["seeds"])
        problems = "; ".join(r["incomplete"]) or "complete"
        if whole:
            problems = f"**left out** ({problems})"
        left = a.get("left_out_seeds", {})
        problems += "".join(
            f"; **seed {s} left out**: {left[str(s)]}" for s in r["seeds"] if str(s) in left
        )
        changed = ", ".join(f"{k}={v}" for k, v in r["changed"].items()) or "–"
        rows.append(
            [a["name"], r["path"], seeds, str(r["preset"]), changed, str(r["episodes"])]
            + [problems]
        )
    header = ["algorithm", "run", "seeds", "preset", "changed from the preset", "episodes"]
    return ["## Runs", "", *_md_table([*header, "state"], rows), ""]
