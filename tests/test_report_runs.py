"""Which runs and seeds the report loads, merges and leaves out, and what it warns about
(pdgn_jax/report/runs.py), on synthetic run directories (tests/fixtures_runs.py)."""

import json
import math

import numpy as np
import pytest
from fixtures_runs import write_run
from report_helpers import DQN, PDGN, PDQN, experiment, warnings_of
from scipy import stats as sps

from pdgn_jax.cli import main
from pdgn_jax.report import experiment as report


def test_final_window_averages_last_k(tmp_path):
    evals = {0: [-9.0, -5.0, -4.0, -3.0], 1: [-9.0, -8.0, -6.0, -1.0]}  # episodes 4, 9, 14, 19
    write_run(tmp_path / "pdgn", "pdgn", [-3.0, -1.0], evals=evals)
    write_run(tmp_path / "dqn", "dqn", [-9.0, -8.0])
    rep, _ = report.build_report(tmp_path, final_window=3)
    pdgn = rep["algorithms"][0]
    assert pdgn["final_test_reward"] == {"0": -4.0, "1": -5.0}
    assert pdgn["final_eval_episodes"]["0"] == [9, 14, 19]
    assert report.build_report(tmp_path)[0]["algorithms"][0]["final_test_reward"]["1"] == -1.0
    too_many = warnings_of(tmp_path, final_window=9)
    assert any("fewer than --final-window 9" in w for w in too_many)


def test_mixed_env_is_an_error_unless_allowed(tmp_path):
    write_run(tmp_path / "pdgn", "pdgn", PDGN)
    write_run(tmp_path / "dqn", "dqn", DQN, env="engagement")
    with pytest.raises(report.ReportError, match="different environments.*--allow-mixed"):
        report.build_report(tmp_path)
    assert any("different environments" in w for w in warnings_of(tmp_path, allow_mixed=True))


def test_env_overrides_count_as_another_env(tmp_path):
    write_run(tmp_path / "pdgn", "pdgn", PDGN)
    write_run(tmp_path / "dqn", "dqn", DQN, env_overrides={"num_agents": 3})
    with pytest.raises(report.ReportError, match="num_agents"):
        report.build_report(tmp_path)


def test_missing_seeds_warn(tmp_path):
    write_run(tmp_path / "pdgn", "pdgn", PDGN)
    write_run(tmp_path / "dqn", "dqn", DQN[:3])
    assert any("DQN has 3 seeds, others up to 5" in w for w in warnings_of(tmp_path))


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        ({"summary": False}, "no summary.json"),
        ({"status": "interrupted", "episodes_done": 12}, "status 'interrupted'"),
        ({"episodes_done": 15}, "metrics.jsonl holds 15 of 20 episodes"),  # summary claims done
    ],
)
def test_unfinished_runs_warn(tmp_path, kwargs, expected):
    write_run(tmp_path / "pdgn", "pdgn", PDGN)
    write_run(tmp_path / "dqn", "dqn", DQN, **kwargs)
    rep, _ = report.build_report(tmp_path)
    assert any("DQN) is incomplete" in w and expected in w for w in rep["warnings"])
    pdgn, dqn = (a["runs"][0]["incomplete"] for a in rep["algorithms"])
    assert pdgn == [] and any(expected in r for r in dqn)


def test_different_budgets_and_presets_warn(tmp_path):
    write_run(tmp_path / "pdgn", "pdgn", PDGN, episodes=20)
    write_run(tmp_path / "dqn", "dqn", DQN, episodes=30, preset="paper")
    found = warnings_of(tmp_path)
    assert any("differ in episode budgets: P-DGN 20, DQN 30" in w for w in found)
    assert any("differ in presets: P-DGN quick, DQN paper" in w for w in found)
    assert any("final evaluations are at different episodes" in w for w in found)


def test_summary_disagreeing_with_metrics_warns(tmp_path):
    run = write_run(tmp_path / "pdgn", "pdgn", PDGN)
    summary = json.loads((run / "summary.json").read_text())
    assert warnings_of(tmp_path) == []
    summary["final_test_reward"][2] = 0.0
    (run / "summary.json").write_text(json.dumps(summary))
    assert any("summary.json final_test_reward differs" in w for w in warnings_of(tmp_path))


def test_run_without_evaluations_is_skipped(tmp_path):
    experiment(tmp_path)
    write_run(tmp_path / "pdgn-r", "pdgn-r", PDGN, episodes_done=3, status="interrupted")
    rep, _ = report.build_report(tmp_path)
    assert any("(P-DGN-R): no evaluation rows yet; skipped" in w for w in rep["warnings"])
    assert "P-DGN-R" not in rep["table"]["values"]


def test_same_algorithm_twice(tmp_path):
    write_run(tmp_path / "a", "pdgn", PDGN[:3])
    write_run(tmp_path / "b", "pdgn", PDGN[3:], seeds=[3, 4])
    rep, _ = report.build_report(tmp_path)  # disjoint seeds, equal configs: merged
    assert rep["table"]["values"]["P-DGN"]["mean"] == -3.0
    assert any("merged 2 runs" in w for w in rep["warnings"])
    write_run(tmp_path / "c", "pdgn", PDGN[:2])
    with pytest.raises(
        report.ReportError, match=r"two runs of P-DGN: .*a and .*c \(seeds \[0, 1\]"
    ):
        report.build_report(tmp_path)
    (tmp_path / "c" / "config.json").unlink()
    write_run(tmp_path / "d", "pdgn", [0.0], seeds=[7], extra_config={"gamma": 0.99})
    with pytest.raises(report.ReportError, match=r"configs differ in \['gamma'\]"):
        report.build_report(tmp_path)


def test_runs_found_below_hidden_root_but_not_in_checkpoints(tmp_path):
    root = experiment(tmp_path / ".cache" / "exp")
    write_run(root / "pdgn" / "checkpoints" / "5", "pdqn", PDQN)  # not a run
    write_run(root / ".trash" / "old", "dqn", DQN)
    assert report.find_runs(root) == [root / n for n in ("dqn", "pdgn", "pdqn")]


def test_missing_or_empty_dir(tmp_path):
    with pytest.raises(report.ReportError, match="not a directory"):
        report.build_report(tmp_path / "nope")
    with pytest.raises(report.ReportError, match="no run directories"):
        report.build_report(tmp_path)


def test_torn_last_line_and_relogged_episodes(tmp_path):
    run = write_run(tmp_path / "pdgn", "pdgn", PDGN)
    metrics = run / "metrics.jsonl"
    last = json.loads(metrics.read_text().splitlines()[-1])  # episode 19 of the last seed
    relogged = {**last, "test_reward": 42.0}  # a resumed run logs episode 19 again
    metrics.write_text(metrics.read_text() + json.dumps(relogged) + '\n{"episode": 2')
    rep, _ = report.build_report(tmp_path)
    assert rep["algorithms"][0]["final_test_reward"]["4"] == 42.0
    assert any("torn last line of metrics.jsonl dropped" in w for w in rep["warnings"])
    assert rep["left_out_runs"] == []


def test_corrupt_metrics_line_leaves_the_run_out(tmp_path, capsys):
    """A bad line before the last cannot come from a kill (rundir.read_jsonl): the run's rows are
    not trusted, so it is left out whole and named, not half-counted and not a crash."""
    experiment(tmp_path)
    metrics = tmp_path / "dqn" / "metrics.jsonl"
    lines = metrics.read_text().splitlines(keepends=True)
    metrics.write_text("".join([*lines[:3], '{"seed": 0, "epis\n', *lines[3:]]))
    rep, _ = report.build_report(tmp_path)
    assert list(rep["table"]["values"]) == ["P-DGN", "P-DQN"]
    assert [r["name"] for r in rep["left_out_runs"]] == ["DQN"]
    assert rep["left_out_runs"][0]["incomplete"] == [
        f"{metrics} line 4 is not valid JSON: the file is corrupt (a kill can only tear its last "
        "line)"
    ]
    assert any("(DQN) LEFT OUT: " in w and "line 4 is not valid JSON" in w for w in rep["warnings"])
    assert main(["report", str(tmp_path), "--include-failed"]) == 0  # not counted even so
    assert "| **left out** (" in (tmp_path / "report.md").read_text()


def rising(finals: list[float]) -> dict[int, list[float]]:
    """The fixture's default evaluations (episodes 4, 9, 14, 19), ending at `finals`."""
    return {s: [f - 7.5, f - 5.0, f - 2.5, f] for s, f in enumerate(finals)}


@pytest.mark.parametrize("bad", [math.nan, math.inf, None])  # None: the runner's null for NaN
def test_non_finite_final_reward_is_left_out_not_a_tie(tmp_path, bad):
    experiment(tmp_path)
    evals = rising(PDGN)
    evals[2][-1] = bad  # seed 2's final evaluation
    evals[4][1] = bad  # seed 4's second one: not final, so seed 4 counts
    write_run(tmp_path / "pdgn", "pdgn", PDGN, evals=evals)
    rep, curves = report.build_report(tmp_path)
    kept = [v for s, v in enumerate(PDGN) if s != 2]
    assert rep["table"]["values"]["P-DGN"]["n"] == 4
    assert rep["algorithms"][0]["final_test_reward"] == {
        str(s): v for s, v in enumerate(PDGN) if s != 2
    }
    assert rep["algorithms"][0]["left_out_seeds"] == {
        "2": "non-finite final test reward (episode 19)"
    }
    h, p = sps.kruskal(kept, PDQN, DQN)
    assert (rep["kruskal_wallis"]["H"], rep["kruskal_wallis"]["p"]) == (
        pytest.approx(h),
        pytest.approx(p),
    )
    found = rep["warnings"]
    assert any(
        "seed 2 has a missing or non-finite test reward at episode(s) 19" in w for w in found
    )
    assert any(
        "seed 4 has a missing or non-finite test reward at episode(s) 9 (not a final" in w
        for w in found
    )
    assert all(np.all(np.isfinite(c.test.mean)) for c in curves)
    if bad is not None:
        return  # the rendering is the same for every kind of bad value: drawn once
    assert main(["report", str(tmp_path)]) == 0
    assert (
        "**seed 2 left out**: non-finite final test reward" in (tmp_path / "report.md").read_text()
    )


def test_torn_summary_does_not_stop_the_report(tmp_path):
    experiment(tmp_path)
    (tmp_path / "dqn" / "summary.json").write_text('{"env": "spread", "status": "fini')
    rep, _ = report.build_report(tmp_path)
    assert rep["table"]["values"]["DQN"]["n"] == 5  # its metrics.jsonl is whole
    assert any("(DQN) is incomplete: summary.json unreadable" in w for w in rep["warnings"])
    dqn = rep["algorithms"][2]["runs"][0]
    assert dqn["status"] == "unreadable summary.json"
    assert dqn["incomplete"][0].startswith("summary.json unreadable (")
    with pytest.raises(report.UnreadableSummary, match="summary.json unreadable"):
        report.read_summary(tmp_path / "dqn")
    assert report.read_summary(tmp_path / "pdgn")["status"] == "finished"
    assert report.read_summary(tmp_path / "nowhere") == {}
    (tmp_path / "dqn" / "summary.json").write_text("[1, 2]")
    assert report.build_report(tmp_path)[0]["algorithms"][2]["runs"][0]["incomplete"] == [
        "summary.json unreadable (not a JSON object)"
    ]


def test_failed_run_is_shown_as_failed_and_left_out(tmp_path, capsys):
    experiment(tmp_path)
    run = write_run(tmp_path / "dqn", "dqn", DQN, status="failed", episodes_done=12)
    summary = json.loads((run / "summary.json").read_text())
    message = "non-finite critic_loss at episode 12 (seed 3); the run stopped"
    (run / "summary.json").write_text(json.dumps({**summary, "message": message}))
    rep, _ = report.build_report(tmp_path)
    assert list(rep["table"]["values"]) == ["P-DGN", "P-DQN"]
    assert rep["left_out_runs"][0]["name"] == "DQN"
    assert any(f"(DQN) FAILED (failed: {message}" in w for w in rep["warnings"])
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert f"| 20 | **left out** (failed: {message}" in md
    assert main(["report", str(tmp_path), "--include-failed"]) == 0
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["table"]["values"]["DQN"]["n"] == 5 and rep["left_out_runs"] == []
    assert any(f"(DQN) is incomplete: failed: {message}" in w for w in rep["warnings"])
