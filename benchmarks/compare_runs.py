"""Test-reward curves of several runs in one figure, with a table of their final numbers.

    .venv/bin/python benchmarks/compare_runs.py paper=runs/diag-pdgn-paper \
        multipass=runs/diag-pdgn-multipass --out docs/results/diagnosis-spread/curves.png

Each argument is LABEL=RUN_DIR (a usual run directory, e.g. a sweep point; the label ends at
the first "=", so it holds none, while a sweep point's path may). The figure shows,
per run, the mean over seeds of each evaluation's test reward (thin) and its moving average over
`--window` evaluations (thick). The table gives the final evaluation (mean ± std over seeds, the
report's statistic) and the mean of each seed's last 10 evaluations (less evaluation noise;
descriptive only). Used by docs/diagnosis-spread.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def evaluations(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(episodes i[E], test rewards f[E, seeds]) of the episodes every seed was evaluated at."""
    seeds = json.loads((run_dir / "config.json").read_text())["seeds"]
    by_episode: dict[int, dict[int, float]] = {}
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row.get("test_reward") is not None:
            by_episode.setdefault(row["episode"], {})[row["seed"]] = row["test_reward"]
    episodes = sorted(e for e, got in by_episode.items() if len(got) == len(seeds))
    rewards = np.array([[by_episode[e][s] for s in seeds] for e in episodes], float)
    return np.asarray(episodes), rewards.reshape(len(episodes), len(seeds))


def row(label: str, run_dir: Path) -> str:
    _, rewards = evaluations(run_dir)
    final, last10 = rewards[-1], rewards[-10:].mean(axis=0)
    std = f"{final.std(ddof=1):.2f}" if final.size > 1 else "-"
    return (
        f"| {label} | {final.size} | {final.mean():.2f} ± {std} | {last10.mean():.2f} | "
        f"{', '.join(f'{v:.2f}' for v in final)} |"
    )


def plot(runs: list[tuple[str, Path]], out: Path, window: int) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for i, (label, run_dir) in enumerate(runs):
        episodes, rewards = evaluations(run_dir)
        mean = rewards.mean(axis=1)
        ax.plot(episodes, mean, color=f"C{i}", alpha=0.25, linewidth=0.8)
        w = min(window, len(mean))
        smooth = np.convolve(mean, np.ones(w) / w, mode="valid")
        ax.plot(episodes[w - 1 :], smooth, color=f"C{i}", linewidth=2, label=label)
    ax.set_xlabel("episode")
    ax.set_ylabel("test reward (mean over seeds)")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, help="figure file (.png or .svg)")
    parser.add_argument("--window", type=int, default=5, help="moving average, in evaluations")
    args = parser.parse_args()
    runs = []
    for item in args.runs:
        label, sep, path = item.partition("=")
        if not sep or not (Path(path) / "metrics.jsonl").exists():
            parser.error(f"{item!r}: expected LABEL=RUN_DIR with a metrics.jsonl")
        runs.append((label, Path(path)))
    print("| run | seeds | final test reward | mean of the last 10 evaluations | per seed |")
    print("|---|---|---|---|---|")
    for label, run_dir in runs:
        print(row(label, run_dir))
    if args.out:
        plot(runs, args.out, args.window)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
