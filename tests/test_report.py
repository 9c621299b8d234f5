"""`pdgn report` on synthetic run directories whose answers are known (tests/fixtures_runs.py):
the statistics, the paper's table, the rendering and the CLI. Which runs and seeds are loaded
and left out: tests/test_report_runs.py."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures_runs import write_run
from report_helpers import DQN, PDGN, PDQN, experiment
from scipy import stats as sps

from pdgn_jax.cli import main
from pdgn_jax.report import experiment as report
from pdgn_jax.report import plots, stats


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
    # the project's original, where present: shared/ beside the clone (CI), else /work/shared
    beside = Path(__file__).resolve().parents[2] / "shared/paper/tables.json"
    for shared in (beside, Path("/work/shared/paper/tables.json")):
        if shared.exists():
            original = json.loads(shared.read_text())
            assert all(tables[k] == original[k] for k in tables if k != "note")
            break


def test_report_does_not_import_jax():
    code = (
        "import sys, pdgn_jax.report.experiment, pdgn_jax.report.plots, pdgn_jax.report.stats, "
        "pdgn_jax.commands.report;"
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
    assert "mean of its last 2 evaluations" in md and "Beside the published Table 5" in md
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


def test_an_observation_only_change_keeps_the_papers_scale(tmp_path):
    """Spread's landmark layout changes what the agents see, not the reward: no scale caveat."""
    seen = {"landmark_order": "nearest", "observed_landmarks": 2}
    for algo, finals in (("pdgn", PDGN), ("dqn", DQN)):
        write_run(tmp_path / algo, algo, finals, env_overrides=seen)
    paper = report.build_report(tmp_path)[0]["paper"]
    assert paper["env_differs"] == [] and paper["observation_differs"] == [seen]
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "Not the paper's environment" not in md
    assert (
        "change only what the agents observe (landmark_order=nearest, observed_landmarks=2)" in md
    )
    other = {**seen, "num_agents": 4}  # and another env besides: the scale caveat again
    for algo, finals in (("pdgn", PDGN), ("dqn", DQN)):
        write_run(tmp_path / "other" / algo, algo, finals, env_overrides=other)
    assert report.build_report(tmp_path / "other")[0]["paper"]["env_differs"] == [other]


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


def test_an_experiments_metric_and_targets_decide_what_reproduces(tmp_path, monkeypatch):
    """An experiment that reports another final number (Goal: P(goal), column test_success)
    gets it read from that column, named in the report, and judged against the targets its
    PAPER_TABLE fixed before any run: met, missed, or undecided for lack of seeds."""
    import sys
    import types

    fake = types.ModuleType("experiments.fakegoal")
    fake.METRIC = ("test_success", "P(goal)")
    fake.PAPER_TABLE = {
        "table": "results table",
        "source": "Someone et al.",
        "episodes": 20,
        "runs": None,
        "digits": 3,
        "results": {"pdgn": {"mean": 0.5}, "pdqn": {"mean": 0.9}},
        "targets": {
            "pdgn": {"mean_at_least": 0.6, "seeds": 5, "published": 0.5},
            "pdqn": {"mean_at_least": 0.6, "seeds": 5},
            "dqn": {"mean_at_least": 0.1, "seeds": 10},
        },
    }
    monkeypatch.setitem(sys.modules, "experiments.fakegoal", fake)
    succ = {"pdgn": [0.7, 0.8, 0.6, 0.9, 0.65], "pdqn": [0.1, 0.2, 0.3, 0.2, 0.1]}
    succ["dqn"] = [0.4, 0.5, 0.45]
    for algo, finals in succ.items():
        write_run(tmp_path / algo, algo, finals, env="fakegoal", metric="test_success")
    rep, _ = report.build_report(tmp_path)
    assert rep["metric"] == {"key": "test_success", "label": "P(goal)"}
    assert rep["table"]["values"]["P-DGN"]["mean"] == pytest.approx(np.mean(succ["pdgn"]))
    verdicts = {v["algo"]: v for v in rep["paper"]["verdicts"]}
    assert verdicts["pdgn"]["met"] is True and verdicts["pdqn"]["met"] is False
    assert verdicts["dqn"]["met"] is None and "only 3 seeds" in verdicts["dqn"]["why"]
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "## Final P(goal)" in md and "Someone et al." in md
    target = "target mean final P(goal) ≥ 0.6 over ≥ 5 seeds"
    assert f"P-DGN: {target} (published 0.5): **reproduces**" in md
    assert f"P-DQN: {target}: **does not reproduce**" in md


def test_no_algorithm_in_the_published_table_gives_a_sentence_not_an_empty_table(
    tmp_path, monkeypatch
):
    import sys
    import types

    fake = types.ModuleType("experiments.fakeplatform")
    fake.PAPER_TABLE = {
        "table": "results table",
        "source": "Someone et al.",
        "episodes": 20,
        "results": {"bester-mpdqn": {"mean": 0.9}},
        "targets": {"bester-mpdqn": {"mean_at_least": 0.8, "seeds": 5}},
    }
    monkeypatch.setitem(sys.modules, "experiments.fakeplatform", fake)
    for algo, finals in (("pdgn", PDGN), ("pdqn", PDQN)):
        write_run(tmp_path / algo, algo, finals, env="fakeplatform")
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "None of these algorithms is in the published results table (Someone et al.)." in md
    assert "MP-DQN (Bester): target mean final test reward ≥ 0.8 over ≥ 5 seeds: not decided" in md
    assert "| mean |\n" not in md
