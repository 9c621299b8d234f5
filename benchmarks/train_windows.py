"""Mean training return per seed over windows of episodes, for groups of runs, and a
Mann–Whitney test of the first group against each other one, window by window.

    .venv/bin/python benchmarks/train_windows.py \
        ours=runs/platform-paper/bester-mpdqn \
        original=docs/results/pamdp-original/platform-3000.npz \
        --windows 0:100 0:1000 1000:2000 2000:3000

Each argument is LABEL=SOURCE[,SOURCE...]: a run directory of ours (metrics.jsonl with a
`seed` column), one of the original's seed directories or their parent (seed-*/metrics.jsonl,
benchmarks/pamdp_original.py), or a pack of them (`pamdp_original.py pack`, .npz). Sources
joined by commas are pooled as one group; each run of a seed counts once (the same seed run
from two sources, e.g. on two machines, counts twice).
The training return is the ε-greedy episode's return as the run logged it. A window A:B is
episodes A..B-1; a seed that has not reached B is left out of that window (the table says how
many seeds each cell has). The statistic for docs/pamdp-original.md's windows table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _from_metrics(path: Path, tag: str) -> dict[str, np.ndarray]:
    by_seed: dict[int, dict[int, float]] = {}
    for line in path.read_text().splitlines():
        row = json.loads(line)
        if row.get("train_reward") is not None:
            by_seed.setdefault(int(row["seed"]), {})[int(row["episode"])] = row["train_reward"]
    out = {}
    for seed, rows in by_seed.items():
        n = 0
        while n in rows:
            n += 1
        out[f"{tag}seed {seed}"] = np.array([rows[e] for e in range(n)], float)
    return out


def load(source: str) -> dict[str, np.ndarray]:
    """{seed name: training returns of episodes 0..n-1} of one source."""
    path = Path(source)
    if path.suffix == ".npz":
        pack = np.load(path)
        return {
            f"{path.stem}:seed {s}": pack["train_reward"][i].astype(float)
            for i, s in enumerate(pack["seeds"])
        }
    if (path / "metrics.jsonl").exists():
        return _from_metrics(path / "metrics.jsonl", f"{path}:")
    seeds = sorted(path.glob("seed-*/metrics.jsonl"))
    if not seeds:
        raise SystemExit(f"train_windows: {source}: no metrics.jsonl, seed-*/ or .npz")
    out: dict[str, np.ndarray] = {}
    for metrics in seeds:
        out.update(_from_metrics(metrics, f"{metrics.parent}:"))
    return out


def window_means(group: dict[str, np.ndarray], a: int, b: int) -> np.ndarray:
    return np.array([r[a:b].mean() for r in group.values() if len(r) >= b])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("groups", nargs="+", metavar="LABEL=SOURCE[,SOURCE...]")
    parser.add_argument(
        "--windows", nargs="+", default=["0:100", "0:1000", "1000:2000", "2000:3000"]
    )
    args = parser.parse_args()
    from scipy.stats import mannwhitneyu

    groups = {}
    for arg in args.groups:
        label, _, sources = arg.partition("=")
        if not sources:
            raise SystemExit(f"train_windows: {arg!r} is not LABEL=SOURCE")
        groups[label] = {k: v for s in sources.split(",") for k, v in load(s).items()}
    windows = [tuple(int(x) for x in w.split(":")) for w in args.windows]
    labels = list(groups)
    head = "| episodes | " + " | ".join(f"{g} (seeds: mean)" for g in labels)
    head += "".join(f" | MW p, {labels[0]} vs {g}" for g in labels[1:]) + " |"
    print(head)
    print("|" + "---|" * (1 + 2 * len(labels) - 1))
    for a, b in windows:
        means = [window_means(groups[g], a, b) for g in labels]
        cells = [f"{m.size}: {m.mean():.3f}" if m.size else "0: -" for m in means]
        tests = []
        for m in means[1:]:
            ok = means[0].size and m.size
            tests.append(f"{mannwhitneyu(means[0], m).pvalue:.3f}" if ok else "-")
        print(f"| {a}–{b - 1} | " + " | ".join(cells + tests) + " |")
    for g in labels:
        for a, b in windows:
            m = window_means(groups[g], a, b)
            print(f"{g} {a}–{b - 1}: " + ", ".join(f"{v:.2f}" for v in m))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
