"""Replay memory per seed before and after the replay kept each observation once
(pdgn_jax/learner/replay.py): engagement paper and spread paper, field by field, from the shapes
alone (`jax.eval_shape`: nothing is allocated).

"Before" is the layout up to commit 55c6185: every Transition field in every slot, o′ beside o.
"After" is `Trainer.buffer_bytes_per_seed()`: the frame ring, the per-slot fields (neighbour
indices narrowed) and the counters, at the preset's `replay_min_run`.

    python benchmarks/replay_memory.py [--measure] [--out docs/benchmarks/replay_memory.md]

--measure also allocates the 5-seed engagement paper runner state (`Trainer.init`, all buffers
zeroed) in a child process under /usr/bin/time -v and reports its peak resident memory (needs
~11 GiB free; about a minute).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import jax
from gendoc import command_line, write_generated

from pdgn_jax.config import resolve
from pdgn_jax.learner.replay import init_buffer
from pdgn_jax.learner.trainer import Trainer

SEEDS = 5
GIB, MIB = 2**30, 2**20
MEASURE = (
    "import jax; from pdgn_jax.config import resolve; "
    "from pdgn_jax.learner.trainer import Trainer; "
    f"s = Trainer(resolve('engagement', 'pdgn', 'paper')).init(list(range({SEEDS}))); "
    "jax.block_until_ready(s)"
)


def before(trainer: Trainer) -> dict[str, int]:
    cap = trainer.buffer_capacity
    return {k: cap * x.nbytes for k, x in vars(trainer.example_transition()).items()}


def after(trainer: Trainer, min_run: int | None = None) -> dict[str, int]:
    min_run = trainer.config.replay_min_run if min_run is None else min_run
    example, cap = trainer.example_transition(), trainer.buffer_capacity
    shapes = jax.eval_shape(lambda: init_buffer(example, cap, min_run))
    leaves = jax.tree_util.tree_flatten_with_path(shapes)[0]
    return {
        jax.tree_util.keystr(path).lstrip(".").replace("slots['", "").replace("']", ""): x.size
        * x.dtype.itemsize
        for path, x in leaves
    }


COUNTERS = ("position", "size", "written", "overflowed")


def size(n: int) -> str:
    if n < 2**10:
        return f"{n} B"
    return f"{n / GIB:.3f} GiB" if n >= GIB / 4 else f"{n / MIB:.2f} MiB"


def table(name: str, trainer: Trainer) -> list[str]:
    old, new = before(trainer), after(trainer)
    assert sum(new.values()) == trainer.buffer_bytes_per_seed()
    e, c = trainer.env, trainer.config
    lines = [
        f"### {name} (N {e.num_agents}, obs {e.obs_dim}, {c.buffer_size} transitions, "
        f"replay_min_run {c.replay_min_run})",
        "",
        "| field | before | after |",
        "|---|---|---|",
    ]
    for k in old:
        lines.append(f"| {k} | {size(old[k])} | {size(new[k]) if k in new else '→ frames'} |")
    lines.append(f"| frames (o and o′, once) | — | {size(new['frames'])} |")
    lines.append(f"| obs_frame | — | {size(new['obs_frame'])} |")
    lines.append(f"| {', '.join(COUNTERS)} | — | {size(sum(new[k] for k in COUNTERS))} |")
    o, n = sum(old.values()), sum(new.values())
    lines += [
        f"| **per seed** | **{size(o)}** | **{size(n)}** ({n / o:.0%}) |",
        f"| **{SEEDS} seeds** | **{size(SEEDS * o)}** | **{size(SEEDS * n)}** |",
        "",
    ]
    return lines


def min_runs(trainer: Trainer) -> list[str]:
    lines = [
        "### engagement paper: what `replay_min_run` buys",
        "",
        "| replay_min_run | frames per transition | per seed | 5 seeds |",
        "|---|---|---|---|",
    ]
    for k in (1, 2, 4, 8, 16):
        n = sum(after(trainer, k).values())
        frames = 1 + -(-trainer.buffer_capacity // k) / trainer.buffer_capacity
        lines.append(f"| {k} | {frames:.4g} | {size(n)} | {size(SEEDS * n)} |")
    return lines + [""]


def measure() -> list[str]:
    run = subprocess.run(
        ["/usr/bin/time", "-v", sys.executable, "-c", MEASURE],
        capture_output=True,
        text=True,
        timeout=180,
    )
    if run.returncode:
        raise SystemExit(f"the measurement failed:\n{run.stderr[-2000:]}")
    kib = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr).group(1))
    wall = re.search(r"Elapsed \(wall clock\) time.*: (\S+)", run.stderr).group(1)
    return [
        "### measured",
        "",
        f"Peak resident memory of a process that builds the {SEEDS}-seed engagement paper runner "
        f"state (`Trainer.init`, buffers zeroed) under `/usr/bin/time -v`: **{kib / 2**20:.2f} "
        f"GiB** (wall {wall}; the analytic replay total is "
        f"{size(SEEDS * Trainer(resolve('engagement', 'pdgn', 'paper')).buffer_bytes_per_seed())}"
        ", the rest is the networks, optimiser states and the Python/XLA runtime).",
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the report here (markdown)")
    parser.add_argument("--measure", action="store_true", help="also measure peak RSS")
    args = parser.parse_args()
    engagement = Trainer(resolve("engagement", "pdgn", "paper"))
    lines = [
        "From the shapes (`jax.eval_shape`). Before: every Transition field per slot (up to "
        "commit 55c6185). After: "
        "`Trainer.buffer_bytes_per_seed()`, observations once in a ring of buffer_size + "
        "⌈buffer_size/`replay_min_run`⌉ + 1 frames (`pdgn_jax/learner/replay.py`), "
        "neighbour indices in int8. The sampled transitions, hence every result, are bitwise "
        "those of before (tests/test_replay.py, tests/test_replay_bitwise.py).",
        "",
        "The ring holds any episodes at `replay_min_run` 1, and runs (an episode's stored "
        "steps, or its part between mission rallies) of at least `replay_min_run` steps "
        "otherwise; past that a run stops with a one-line error. The engagement presets take 4: "
        "a paper episode stores at least 15 steps (900 target HP, at most 60 hits per step) "
        "in at most 3 runs, so the stored steps meet at most buffer_size/5 + 6 runs: fewer "
        "than the ring's ⌈buffer_size/4⌉ + 1 spare frames.",
        "",
        *table("engagement paper", engagement),
        *table("spread paper", Trainer(resolve("spread", "pdgn", "paper"))),
        *min_runs(engagement),
    ]
    if args.measure:
        lines += measure()
    text = "\n".join(lines)
    print(text)
    if args.out:
        command = command_line(__file__)
        write_generated(args.out, "replay_memory", text, command, "Replay memory per seed")


if __name__ == "__main__":
    main()
