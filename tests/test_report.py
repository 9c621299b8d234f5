"""`pdgn report` on synthetic run directories whose answers are known (tests/fixtures_runs.py)."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from pdgn_jax import plots, report, stats
from pdgn_jax.cli import main

try:  # `python -m pytest` (make test) puts the repo root on sys.path, bare `pytest` tests/
    from tests.fixtures_runs import write_run
except ModuleNotFoundError:
    from fixtures_runs import write_run

PDGN = [-1.0, -2.0, -3.0, -4.0, -5.0]
PDQN = [-4.0, -5.5, -6.0, -7.0, -6.5]
DQN = [-9.0, -8.0, -12.0, -10.0, -11.0]


def experiment(root: Path, **kwargs) -> Path:
    write_run(root / "pdgn", "pdgn", PDGN, **kwargs)
    write_run(root / "pdqn", "pdqn", PDQN, **kwargs)
    write_run(root / "dqn", "dqn", DQN, **kwargs)
    return root


def warnings_of(root: Path, **kwargs) -> list[str]:
    return report.build_report(root, **kwargs)[0]["warnings"]


def test_table_by_hand(tmp_path):
    rep, _ = report.build_report(experiment(tmp_path))
    assert list(rep["table"]["values"]) == ["P-DGN", "P-DQN", "DQN"]
    # mean −3, Σ(x − mean)² = 10 → sample variance 10/4
    assert rep["table"]["values"]["P-DGN"] == {
        "mean": -3.0,
        "std": pytest.approx(np.sqrt(2.5)),
        "best": -1.0,
        "median": -3.0,
        "worst": -5.0,
        "n": 5,
    }
    # DQN: mean −10, deviations (1, 2, −2, 0, −1) → Σd² = 10 as well
    dqn = rep["table"]["values"]["DQN"]
    assert (dqn["mean"], dqn["std"], dqn["best"], dqn["worst"]) == (
        -10.0,
        pytest.approx(np.sqrt(2.5)),
        -8.0,
        -12.0,
    )
    assert rep["algorithms"][0]["final_test_reward"] == {str(i): v for i, v in enumerate(PDGN)}


def test_tests_match_scipy_and_stats(tmp_path):
    rep, _ = report.build_report(experiment(tmp_path))
    h, p = sps.kruskal(PDGN, PDQN, DQN)
    kw = rep["kruskal_wallis"]
    assert (kw["H"], kw["df"], kw["p"]) == (pytest.approx(h), 2, pytest.approx(p))
    assert kw["significant"] == (p < 0.05)
    z, p_dunn = stats.dunn([PDGN, PDQN, DQN])
    dunn = rep["posthoc"]["dunn"]
    assert dunn["z"]["P-DGN"]["DQN"] == pytest.approx(z[0, 2])
    assert dunn["p_holm"]["P-DGN"]["DQN"] == pytest.approx(min(1, 3 * p_dunn[0, 2]))  # smallest
    mwu = sps.mannwhitneyu(PDGN, DQN)
    assert rep["posthoc"]["mann_whitney"]["p"]["P-DGN"]["DQN"] == pytest.approx(mwu.pvalue)
    assert rep["iqm"]["values"]["P-DGN"]["iqm"] == pytest.approx(-3.0)  # .3·−2 + .4·−3 + .3·−4
    lo, hi = rep["iqm"]["values"]["DQN"]["iqm_ci95"]
    assert lo <= rep["iqm"]["values"]["DQN"]["iqm"] <= hi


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


def test_band_contains_every_seed_curve():
    eps = np.arange(12)
    seeds = [(eps, np.sin(eps + k) * (k + 1)) for k in range(4)]
    seeds.append((eps[:9], np.full(9, 3.0)))  # a seed that stopped early
    curves = plots.algo_curves("P-DGN", 0, seeds, seeds, window=3)
    for band in (curves.train, curves.test):
        np.testing.assert_array_equal(band.episodes, eps[:9])  # episodes every seed has
    for _, v in seeds:
        raw = v[: len(curves.test.episodes)]
        assert np.all(curves.test.lo <= raw) and np.all(raw <= curves.test.hi)
        smoothed = plots.moving_average(v, 3)[:9]
        assert np.all(curves.train.lo <= smoothed) and np.all(smoothed <= curves.train.hi)
    stacked = np.stack([v[:9] for _, v in seeds])
    np.testing.assert_allclose(curves.test.mean, stacked.mean(axis=0))


def test_moving_average_by_hand():
    np.testing.assert_allclose(plots.moving_average([1, 2, 3, 4, 5], 3), [1, 1.5, 2, 3, 4])
    assert plots.smooth_window(50, 100) == 10 and plots.smooth_window(50, 5000) == 50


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
    assert any("1 unreadable line(s)" in w for w in rep["warnings"])


def test_algorithm_order_and_single_seed(tmp_path):
    for algo in ("zeta", "dqn", "alpha", "pdgn", "os-scripted"):
        write_run(tmp_path / algo, algo, [-1.0])
    rep, _ = report.build_report(tmp_path)
    assert list(rep["table"]["values"]) == ["P-DGN", "DQN", "OS-scripted", "alpha", "zeta"]
    assert rep["table"]["values"]["P-DGN"]["std"] is None  # nan becomes null in the JSON
    assert rep["kruskal_wallis"]["H"] is None  # every value ties


def test_paper_tables_transcribed():
    """Each experiment's PAPER_TABLE equals the repo's copy of the paper's transcribed tables."""
    tables = json.loads((Path(__file__).parents[1] / "experiments/paper_tables.json").read_text())
    for env, key in (
        ("spread", "table5_spread_results"),
        ("engagement", "table3_engagement_results"),
    ):
        table = report.paper_table(env)
        ours = {report.display_name(a): v for a, v in table["results"].items()}
        theirs = {k: v for k, v in tables[key].items() if k != "note"}
        assert ours == theirs
    assert report.paper_table("probe") is None
    shared = Path("/work/shared/paper/tables.json")  # the project's original, where present
    if shared.exists():
        original = json.loads(shared.read_text())
        assert all(tables[k] == original[k] for k in tables if k != "note")


def test_report_does_not_import_jax():
    code = (
        "import sys, pdgn_jax.report, pdgn_jax.plots, pdgn_jax.stats, pdgn_jax.commands.report;"
        "assert not any(m.split('.')[0] in ('jax', 'flax') for m in sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cli_end_to_end(tmp_path, capsys):
    root = experiment(tmp_path / "spread-quick")
    write_run(root / "pdgn-r", "pdgn-r", PDGN[:4])
    assert main(["report", str(root), "--final-window", "2"]) == 0
    for name in ("report.md", "report.json", "table.csv", "figures/learning_curves.png"):
        assert (root / name).stat().st_size > 0
    md = (root / "report.md").read_text()
    assert (
        "A Kruskal–Wallis H test on the final test reward of 5 runs per algorithm (P-DGN-R: 4) "
        "found a statistically significant difference between the algorithms (H = "
    ) in md
    assert "mean of its last 2 evaluations" in md and "Beside the paper's Table 5" in md
    assert md.index("## Warnings") < md.index("## Final test reward")
    assert "P-DGN-R has 4 seeds" in capsys.readouterr().err
    svg = (root / "figures/learning_curves.svg").read_text()
    assert "Episode reward (mean over agents)" in svg
    rows = list(csv.reader(open(root / "table.csv")))
    assert rows[0] == ["statistic", "P-DGN", "P-DGN-R", "P-DQN", "DQN"]
    assert json.loads((root / "report.json").read_text())["final_window"] == 2


def test_algos_selects_the_columns(tmp_path, capsys):
    root = experiment(tmp_path / "spread-quick")
    out = tmp_path / "three"
    assert main(["report", str(root), "--algos", "pdgn", "dqn", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert [a["algo"] for a in report["algorithms"]] == ["pdgn", "dqn"]
    assert report["kruskal_wallis"]["df"] == 1
    capsys.readouterr()
    assert main(["report", str(root), "--algos", "ppo"]) == 2
    assert "no runs of ppo below" in capsys.readouterr().err


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdgn: error: ") and err.count("\n") == 1


def test_paper_table_flags_another_env(tmp_path):
    """Beside the paper's table, runs on an overridden env get a caveat; the paper's env none."""
    same = experiment(tmp_path / "same")
    assert report.build_report(same)[0]["paper"]["env_differs"] == []
    other = tmp_path / "other"
    for algo, finals in (("pdgn", PDGN), ("dqn", DQN)):
        write_run(other / algo, algo, finals, env_overrides={"num_agents": 4})
    rep, _ = report.build_report(other)
    assert rep["paper"]["env_differs"] == [{"num_agents": 4}]
    assert main(["report", str(other)]) == 0
    md = (other / "report.md").read_text()
    assert "**Not the paper's environment:** these runs override the env (num_agents=4)" in md
    assert "Not the paper's environment" not in (
        main(["report", str(same)]) or (same / "report.md").read_text()
    )


def test_settings_changed_from_the_preset_are_named(tmp_path):
    """A run trained with --set (here lr_critic, env.num_agents) says so in the report's title,
    the figure's title and the runs table; the preset's own values are not listed."""
    root = tmp_path / "ablation"
    changed = {"lr_critic": 1e-3, "gamma": 0.9}  # gamma 0.9 is the quick preset's own value
    for algo, finals in (("pdgn", PDGN), ("dqn", DQN)):
        write_run(root / algo, algo, finals, extra_config=changed, env_overrides={"num_agents": 4})
    rep, _ = report.build_report(root)
    # the synthetic runs are also shorter than the preset (20 episodes, evaluation every 5)
    expected = {"episodes": 20, "lr_critic": 1e-3, "eval_every": 5, "env.num_agents": 4}
    assert [r["changed"] for a in rep["algorithms"] for r in a["runs"]] == [expected] * 2
    assert main(["report", str(root)]) == 0
    md = (root / "report.md").read_text()
    settings = "episodes=20, lr_critic=0.001, eval_every=5, env.num_agents=4"
    assert md.startswith(f"# Report: spread (quick, {settings})\n")
    assert f"| P-DGN | pdgn | 0, 1, 2, 3, 4 | quick | {settings} |" in md
    svg = (root / "figures/learning_curves.svg").read_text()
    assert "lr_critic=0.001" in svg
    plain = experiment(tmp_path / "plain", episodes=2500, eval_every=25)
    assert main(["report", str(plain)]) == 0
    assert (plain / "report.md").read_text().startswith("# Report: spread (quick)\n")


def test_preset_changes_count_the_presets_per_algorithm_settings(tmp_path, monkeypatch):
    """A setting the preset gives one algorithm (`algo_overrides`, as config.resolve applies it)
    is that algorithm's preset, not a change; the same value on another algorithm is one."""
    import experiments.spread

    quick = {**experiments.spread.PRESETS["quick"], "algo_overrides": {"dqn": {"lr_critic": 1e-3}}}
    monkeypatch.setitem(experiments.spread.PRESETS, "quick", quick)
    root = tmp_path / "exp"
    shape = {"episodes": quick["episodes"], "eval_every": quick["eval_every"]}
    for algo, finals in (("pdgn", PDGN), ("dqn", DQN)):
        write_run(root / algo, algo, finals, extra_config={"lr_critic": 1e-3}, **shape)
    rep, _ = report.build_report(root)
    changed = {a["algo"]: a["runs"][0]["changed"] for a in rep["algorithms"]}
    assert changed == {"pdgn": {"lr_critic": 1e-3}, "dqn": {}}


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
