"""The real entry points with tiny budgets: engagement training, a whole experiment, and (slow)
learning on spread's quick preset."""

import json

import numpy as np
import pytest

from pdgn_jax.cli import main


def rows(run_dir):
    return [json.loads(r) for r in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_pdgn_trains_on_engagement_smoke(tmp_path):
    out = tmp_path / "engagement"
    code = main(
        [
            "train",
            "--env",
            "engagement",
            "--preset",
            "smoke",
            "--seeds",
            "2",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and all(np.isfinite(summary["final_test_reward"]))
    config = json.loads((out / "config.json").read_text())
    learning = [r for r in rows(out) if r["episode"] >= config["warmup_episodes"]]
    assert learning and all(
        np.isfinite(r[k]) for r in learning for k in ("critic_loss", "actor_loss", "trr_loss")
    )


def test_experiment_trains_every_algorithm_then_reports_and_resumes(tmp_path, capsys):
    out = tmp_path / "exp"
    argv = [
        "experiment",
        "--env",
        "spread",
        "--preset",
        "smoke",
        "--seeds",
        "2",
        "--algos",
        "pdgn",
        "random",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    for name in ("report.md", "report.json", "table.csv", "figures/learning_curves.png"):
        assert (out / name).exists(), name
    report = (out / "report.md").read_text()
    assert "Kruskal–Wallis H test" in report and "P-DGN" in report and "Random" in report
    capsys.readouterr()
    before = (out / "pdgn" / "metrics.jsonl").read_text()
    assert main(argv) == 0  # the second time nothing is retrained
    printed = capsys.readouterr().out
    assert "pdgn: already finished" in printed and "random: already finished" in printed
    assert (out / "pdgn" / "metrics.jsonl").read_text() == before


@pytest.mark.slow
def test_pdgn_beats_a_random_policy_on_spread_quick(tmp_path):
    """~20 min on 2 cores: P-DGN's final greedy test reward (seed 0) is clearly above a random
    policy's on the same env and evaluation protocol."""
    out = tmp_path / "quick"
    for algo in ("pdgn", "random"):
        assert (
            main(
                [
                    "train",
                    "--env",
                    "spread",
                    "--algo",
                    algo,
                    "--preset",
                    "quick",
                    "--seeds",
                    "1",
                    "--no-progress",
                    "--out",
                    str(out / algo),
                ]
            )
            == 0
        )
    final = {
        a: json.loads((out / a / "summary.json").read_text())["final_test_reward"][0]
        for a in ("pdgn", "random")
    }
    assert final["pdgn"] > final["random"] + 5.0, final
