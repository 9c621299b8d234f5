"""The progress bar of a training run, with an ETA that knows warm-up is cheap.

Warm-up episodes only collect; learning episodes also run `epoch` gradient steps and can cost
100x more. tqdm's ETA extrapolates the mean rate so far, which during warm-up promised minutes
for hours. Here each kind of episode has its own measured cost; until a learning episode has
been timed, the bar says "ETA after warm-up" rather than guess.
"""

from __future__ import annotations


class Eta:
    """Seconds per warm-up and per learning episode, from timed chunks (compile chunks excluded:
    their time is the compiler's, not the episodes')."""

    def __init__(self, total: int, warmup: int):
        self.total, self.warmup = total, warmup
        self.seconds = {"warm": 0.0, "learn": 0.0}
        self.count = {"warm": 0, "learn": 0}
        self.provisional = None  # seconds per learning episode from a compile chunk, an upper bound

    def add(self, first: int, n: int, seconds: float, compiled: bool) -> None:
        """A chunk of episodes first..first+n-1 took `seconds`."""
        warm = max(0, min(first + n, self.warmup) - first)
        learn = n - warm
        if learn == 0:
            if not compiled:
                self.seconds["warm"] += seconds
                self.count["warm"] += warm
            return
        # a chunk that straddles the end of warm-up: its warm-up part at the warm-up rate
        per_warm = self.seconds["warm"] / self.count["warm"] if self.count["warm"] else 0.0
        learn_seconds = max(seconds - warm * per_warm, 0.0)
        # No warm-up rate measured (all warm-up fell in the compile chunk): the warm-up part's
        # time stays in, so like a compile chunk this is only an upper bound, used until a chunk
        # of learning alone is timed.
        if compiled or (warm and not self.count["warm"]):
            per = learn_seconds / learn
            self.provisional = per if self.provisional is None else min(self.provisional, per)
        else:
            self.seconds["learn"] += learn_seconds
            self.count["learn"] += learn

    def remaining(self, done: int) -> float | None:
        """Seconds left after `done` episodes; None while the learning cost is unknown."""
        warm_left = max(0, self.warmup - done)
        learn_left = max(0, self.total - max(done, self.warmup))
        per = {k: self.seconds[k] / self.count[k] if self.count[k] else 0.0 for k in self.count}
        if not self.count["learn"]:
            if learn_left > 0 and self.provisional is None:
                return None
            per["learn"] = self.provisional or 0.0
        return warm_left * per["warm"] + learn_left * per["learn"]


def format_eta(seconds: float | None) -> str:
    if seconds is None:
        return "ETA after warm-up"
    s = int(round(seconds))
    return f"ETA {s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def progress_bar(total: int, initial: int, desc: str, enabled: bool):
    from tqdm import tqdm

    # tqdm's own {remaining} is replaced by the postfix, which starts with our ETA
    return tqdm(
        total=total,
        initial=initial,
        unit="ep",
        desc=desc,
        disable=not enabled,
        dynamic_ncols=True,
        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]",
    )
