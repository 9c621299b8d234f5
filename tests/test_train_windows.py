"""benchmarks/train_windows.py: per-seed window means of the training return, read from each of
the three layouts (our run directory, the original's seed directories, a pack of them)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "train_windows.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("train_windows", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(path: Path, returns: dict[int, list[float]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed, rs in returns.items():
        for episode, r in enumerate(rs):
            rows.append({"episode": episode, "seed": seed, "train_reward": r, "test_reward": None})
            if episode % 2:  # an evaluation row, as the runs write them: no training return
                rows.append({"episode": episode, "seed": seed, "train_reward": None})
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_window_means_per_seed_from_every_layout(script, tmp_path):
    ours = {0: [0.0, 1.0, 2.0, 3.0], 1: [4.0, 4.0, 0.0, 0.0]}
    _rows(tmp_path / "ours" / "metrics.jsonl", ours)
    _rows(tmp_path / "orig" / "seed-3" / "metrics.jsonl", {3: [1.0, 1.0, 1.0]})  # 3 episodes
    _rows(tmp_path / "orig" / "seed-4" / "metrics.jsonl", {4: [0.0, 2.0, 4.0, 6.0]})
    np.savez(tmp_path / "pack.npz", seeds=np.array([7]), train_reward=np.array([[5.0, 7.0]]))

    group = script.load(str(tmp_path / "ours"))
    np.testing.assert_array_equal(script.window_means(group, 0, 2), [0.5, 4.0])
    np.testing.assert_array_equal(script.window_means(group, 1, 4), [2.0, 4 / 3])
    orig = script.load(str(tmp_path / "orig"))
    # seed 3 has not reached episode 3: left out of the window 2..3, kept in 0..2
    np.testing.assert_array_equal(script.window_means(orig, 2, 4), [5.0])
    np.testing.assert_array_equal(script.window_means(orig, 0, 2), [1.0, 1.0])
    np.testing.assert_array_equal(
        script.window_means(script.load(str(tmp_path / "pack.npz")), 0, 2), [6.0]
    )


def test_a_source_that_holds_no_runs_is_a_one_line_error(script, tmp_path):
    with pytest.raises(
        SystemExit, match=r"^train_windows: .*: no metrics.jsonl, seed-\*/ or .npz$"
    ):
        script.load(str(tmp_path))
