"""The sweep report (pdgn_jax/report/sweep.py, plots_sweep.py) on synthetic sweep directories:
sweep.json as the sweep command writes it, one run per point by tests/fixtures_runs.py.

write_run's default test curve for a final value f is f − 7.5, f − 5, f − 2.5, f (episodes 4, 9,
14, 19), so a seed's learning-curve area is f − 3.75: every number below is known by hand."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures_runs import write_run

from pdgn_jax.cli import main
from pdgn_jax.report import plots_sweep, stats
from pdgn_jax.report import sweep as report_sweep
from pdgn_jax.report.runs import ReportError

SEEDS = [0, 1, 2]
HEAD = {"env": "spread", "algo": "pdgn", "preset": "quick"}  # what every sweep.json names
# (lr_critic, lr_actor) -> final test reward per seed
GRID = {
    (0.01, 0.001): [-1.0, -2.0, -6.0],  # mean −3, IQM (−6 + 4·(−2) − 1)/6 = −2.5
    (0.01, 0.0001): [-4.0, -4.0, -4.0],  # mean −4
    (0.001, 0.001): [-2.0, -2.5, -3.0],  # mean −2.5: the best
    (0.001, 0.0001): [-9.0, -8.0, -7.0],  # mean −8
}


def write_sweep(
    root: Path, points, *, mode="grid", axes=None, skip=(), seeds=SEEDS, **run_kwargs
) -> Path:
    """points: [(settings, finals per seed)]; run directories of `skip` (indices) not written."""
    entries = []
    for i, (settings, finals) in enumerate(points):
        name = f"{i:03d}-" + "-".join(f"{k}={v}" for k, v in settings.items())
        entries.append({"dir": name, "settings": settings, "program": 0})
        if i not in skip:
            write_run(root / name, "pdgn", finals, seeds=seeds, extra_config=settings, **run_kwargs)
    names = list(points[0][0])
    axes = axes or {n: list({json.dumps(s[n]): s[n] for s, _ in points}.values()) for n in names}
    sweep = {
        "env": run_kwargs.get("env", "spread"),
        "algo": "pdgn",
        "preset": "quick",
        "seeds": seeds,
        "sets": {"episodes": 20},
        "env_sets": {},
        "mode": mode,
        "axes": axes,
        "random": {"n": len(points), "seed": 0} if mode == "random" else None,
        "points": entries,
        "programs": [{"dir": ".programs/0", "traced": names, "points": list(range(len(points)))}],
    }
    (root / "sweep.json").write_text(json.dumps(sweep))
    return root


def grid_sweep(root: Path, **kwargs) -> Path:
    points = [({"lr_critic": c, "lr_actor": a}, f) for (c, a), f in GRID.items()]
    return write_sweep(root, points, **kwargs)


def test_ranking_and_numbers_by_hand(tmp_path):
    rep = report_sweep.build_sweep_report(grid_sweep(tmp_path))
    points = rep["points"]
    assert [p["settings"]["lr_critic"] for p in points] == [0.001, 0.01, 0.01, 0.001]
    assert [p["mean"] for p in points] == pytest.approx([-2.5, -3.0, -4.0, -8.0])
    assert [p["rank"] for p in points] == [1, 2, 3, 4]
    assert [p["best"] for p in points] == [True, True, True, False]
    second = points[1]
    assert second["std"] == pytest.approx(np.std([-1.0, -2.0, -6.0], ddof=1))
    assert second["iqm"] == pytest.approx(-2.5)
    assert second["area"] == pytest.approx(-3.0 - 3.75)
    assert second["final"] == {"0": -1.0, "1": -2.0, "2": -6.0}
    assert second["seeds_finished"] == 3 and second["state"] == "complete"
    assert second["iqm_ci95"] == [-6.0, -1.0]  # 3 seeds: each extreme resampled 1 in 27 times
    assert rep["metric"] == {"key": "test_reward", "label": "test reward"}
    assert rep["warnings"] == []


def test_a_points_ci_stays_when_other_points_are_added_or_left_out(tmp_path):
    """A point's bootstrap is keyed by its directory (its name in the sweep), not by its place
    among the points reported: a point added after it, or one before it left out (no run), leaves
    its CI as it was; the same seeds' finals under another point's name give another CI."""
    finals = [-1.0, -2.5, -3.0, -4.5, -6.0, -6.5, -8.0]
    first, mine, later = (
        ({"tau": 0.1}, [-9.0] * 7),
        ({"tau": 0.2}, finals),
        ({"tau": 0.3}, [0.0] * 7),
    )

    def ci(root, points, **kwargs):
        rep = report_sweep.build_sweep_report(
            write_sweep(root, points, seeds=list(range(7)), **kwargs)
        )
        return next(p["iqm_ci95"] for p in rep["points"] if p["settings"] == {"tau": 0.2})

    alone = ci(tmp_path / "a", [first, mine])
    assert ci(tmp_path / "b", [first, mine, later]) == alone
    assert ci(tmp_path / "c", [first, mine], skip=(0,)) == alone
    assert ci(tmp_path / "d", [mine, first]) != alone  # now named 000-tau=0.2
    low, high = alone
    assert -8.0 <= low < stats.iqm(np.asarray(finals)) < high <= -1.0


def test_final_window_averages_the_last_evaluations(tmp_path):
    evals = {0: [-9.0, -5.0, -4.0, -3.0], 1: [-9.0, -8.0, -6.0, -1.0], 2: [-9.0, -9, -9, -9]}
    write_run(tmp_path / "p", "pdgn", [-3.0, -1.0, -9.0], seeds=SEEDS, evals=evals)
    sweep = {**HEAD, "seeds": SEEDS, "mode": "grid", "axes": {"lr_critic": [0.1]}}
    sweep["points"] = [{"dir": "p", "settings": {"lr_critic": 0.1}}]
    (tmp_path / "sweep.json").write_text(json.dumps(sweep))
    point = report_sweep.build_sweep_report(tmp_path, final_window=2)["points"][0]
    assert point["final"] == {"0": -3.5, "1": -3.5, "2": -9.0}
    assert point["area"] == pytest.approx(np.mean([-21 / 4, -6.0, -9.0]))


def test_incomplete_and_missing_points_are_listed_not_ranked(tmp_path):
    points = [({"lr_critic": c, "lr_actor": a}, f) for (c, a), f in GRID.items()]
    points.append(({"lr_critic": 0.1, "lr_actor": 0.001}, [0.0, 0.0, 0.0]))  # would be best
    points.append(({"lr_critic": 0.1, "lr_actor": 0.0001}, [0.0, 0.0, 0.0]))
    root = write_sweep(tmp_path / "sweep", points, skip=(5,))
    write_run(
        root / json.loads((root / "sweep.json").read_text())["points"][4]["dir"],
        "pdgn",
        [0.0, 0.0, 0.0],
        seeds=SEEDS,
        episodes_done=12,
        status="interrupted",
        extra_config=points[4][0],
    )
    rep = report_sweep.build_sweep_report(root)
    assert [p["rank"] for p in rep["points"]] == [1, 2, 3, 4, None, None]
    interrupted, missing = rep["points"][4:]
    assert interrupted["settings"] == points[4][0] and missing["settings"] == points[5][0]
    assert "status 'interrupted'" in interrupted["state"] and interrupted["mean"] is None
    assert interrupted["seeds_finished"] == 0 and not interrupted["best"]
    assert missing["state"] == "no run directory"
    assert sum("is not ranked" in w for w in rep["warnings"]) == 2
    out = tmp_path / "out"
    report_sweep.write_outputs(rep, out)
    rows = list(csv.DictReader(open(out / "sweep_table.csv")))
    assert [r["rank"] for r in rows] == ["1", "2", "3", "4", "", ""]
    assert rows[5]["state"] == "no run directory" and rows[5]["mean"] == ""
    assert report_sweep.best_sentence(rep).startswith(
        "Best of 4 ranked points; 2 not ranked (incomplete): 002-lr_critic=0.001-lr_actor=0.001"
    )
    grid, _ = plots_sweep.heatmap_grid(rep)  # rows lr_actor, columns lr_critic: 0.01, 0.001, 0.1
    assert np.isnan(grid[:, 2]).all() and grid[0, 1] == pytest.approx(-2.5)


def test_no_complete_point_is_a_one_line_error(tmp_path, capsys):
    write_sweep(tmp_path, [({"lr_critic": 0.1}, [-1.0, -1.0, -1.0])], skip=(0,))
    with pytest.raises(ReportError, match="no point of the sweep .* is complete"):
        report_sweep.build_sweep_report(tmp_path)
    (tmp_path / "sweep.json").write_text('{"points": ')
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdgn: error: cannot read") and err.count("\n") == 1
    (tmp_path / "sweep.json").write_text('{"points": [{"dir": "a", "settings": {}}]}')
    with pytest.raises(ReportError, match="lacks env, algo, preset, seeds"):
        report_sweep.build_sweep_report(tmp_path)


def test_layout_heatmap_only_for_two_swept_grid_axes():
    def layout(mode, *axes):
        points = [{"settings": dict(zip("abc", values))} for values in zip(*axes)]
        sweep = {"mode": mode, "axes": {n: list(v) for n, v in zip("abc", axes)}}
        return report_sweep.figure_layout(sweep, points)

    assert layout("grid", [1, 1, 2, 2], [3, 4, 3, 4]) == ("heatmap", ["a", "b"])
    assert layout("grid", [1, 1, 2, 2], [3, 4, 3, 4], [5] * 4) == ("heatmap", ["a", "b"])
    assert layout("grid", [1, 2]) == ("panels", ["a"])
    assert layout("random", [1, 1, 2, 2], [3, 4, 3, 4]) == ("panels", ["a", "b"])
    assert layout("grid", [1, 2, 1, 2], [3, 3, 4, 4], [5, 6, 6, 5]) == ("panels", ["a", "b", "c"])
    assert layout("grid", [1], [2]) == ("panels", ["a", "b"])  # nothing varies: every axis


def test_a_grid_typed_as_text_is_read_as_its_points_values():
    """sweep.json keeps the command line's "1e-3"; the points hold 0.001: one value, not two."""
    sweep = {"mode": "grid", "axes": {"lr": ["1e-3", "3e-4"], "h": ["[8]", "[16,16]"]}}
    points = [{"settings": {"lr": lr, "h": h}} for lr in (1e-3, 3e-4) for h in ([8], [16, 16])]
    assert report_sweep.axis_values(sweep, points, "lr") == [1e-3, 3e-4]
    assert report_sweep.axis_values(sweep, points, "h") == [[8], [16, 16]]


def test_log_axis_only_for_positive_values_spanning_ten():
    assert plots_sweep.log_axis([1e-4, 1e-3, 1e-2])
    assert not plots_sweep.log_axis([1, 2, 4])
    assert not plots_sweep.log_axis([0.0, 1.0, 100.0])
    assert not plots_sweep.log_axis(["relu", "tanh"])


def test_heatmap_figure_of_a_grid(tmp_path):
    rep = report_sweep.build_sweep_report(grid_sweep(tmp_path))
    assert rep["figure"]["layout"] == "heatmap"
    assert rep["figure"]["values"] == {"lr_critic": [0.01, 0.001], "lr_actor": [0.001, 0.0001]}
    grid, _ = plots_sweep.heatmap_grid(rep)
    assert grid == pytest.approx(np.array([[-3.0, -2.5], [-4.0, -8.0]]))
    report_sweep.write_outputs(rep, tmp_path)
    svg = (tmp_path / "figures" / "sweep.svg").read_text()
    assert "lr_critic" in svg and "0.0001" in svg and "mean final test reward" in svg
    assert (tmp_path / "figures" / "sweep.png").stat().st_size > 0


def test_panels_of_a_random_sweep_with_a_categorical_setting(tmp_path):
    points = [
        ({"lr_critic": 1e-4, "critic_hidden": [64, 64]}, [-5.0, -6.0, -7.0]),
        ({"lr_critic": 3e-3, "critic_hidden": [32]}, [-1.0, -2.0, -3.0]),
        ({"lr_critic": 1e-2, "critic_hidden": [64, 64]}, [-3.0, -3.0, -3.0]),
    ]
    axes = {"lr_critic": "1e-4:1e-2", "critic_hidden": [[64, 64], [32]]}
    rep = report_sweep.build_sweep_report(write_sweep(tmp_path, points, mode="random", axes=axes))
    assert rep["figure"]["layout"] == "panels"
    assert rep["figure"]["values"]["lr_critic"] == [1e-4, 3e-3, 1e-2]
    report_sweep.write_outputs(rep, tmp_path)
    svg = (tmp_path / "figures" / "sweep.svg").read_text()
    assert "critic_hidden" in svg and "[64, 64]" in svg and "one seed" in svg
    rows = list(csv.DictReader(open(tmp_path / "sweep_table.csv")))
    assert [r["critic_hidden"] for r in rows] == ["[32]", "[64, 64]", "[64, 64]"]


def test_an_experiments_metric_is_ranked(tmp_path, monkeypatch):
    """Goal-like envs rank by their METRIC column (test_success), not test_reward (100× it)."""
    import types

    fake = types.ModuleType("experiments.fakegoal")
    fake.METRIC = ("test_success", "P(goal)")
    monkeypatch.setitem(sys.modules, "experiments.fakegoal", fake)
    points = [({"lr_critic": 0.1}, [0.2, 0.3, 0.4]), ({"lr_critic": 0.01}, [0.6, 0.5, 0.7])]
    rep = report_sweep.build_sweep_report(
        write_sweep(tmp_path, points, env="fakegoal", metric="test_success")
    )
    assert rep["metric"] == {"key": "test_success", "label": "P(goal)"}
    assert [p["mean"] for p in rep["points"]] == pytest.approx([0.6, 0.3])
    assert "Best of 2 ranked points" in report_sweep.best_sentence(rep)
    assert "final P(goal)" in report_sweep.markdown(rep)


def test_a_config_that_contradicts_the_sweep_is_warned_about(tmp_path):
    root = write_sweep(tmp_path, [({"lr_critic": 0.1}, [-1.0, -1.0, -1.0])])
    config = json.loads((root / "000-lr_critic=0.1" / "config.json").read_text())
    (root / "000-lr_critic=0.1" / "config.json").write_text(json.dumps({**config, "lr_critic": 1}))
    warnings = report_sweep.build_sweep_report(root)["warnings"]
    assert warnings == ["000-lr_critic=0.1: config.json has lr_critic = 1, sweep.json 0.1"]


def test_cli_hook_writes_the_sweep_report(tmp_path, capsys):
    root = grid_sweep(tmp_path / "sweep")
    out = tmp_path / "out"
    assert main(["report", str(root), "--out", str(out), "--final-window", "2"]) == 0
    stdout = capsys.readouterr().out  # the best point's mean of its last 2: −2.5 − 1.25
    assert stdout.splitlines()[0] == (
        "Best of 4 ranked points: 002-lr_critic=0.001-lr_actor=0.001 (lr_critic=0.001, "
        "lr_actor=0.001), mean final test reward −3.750 over 3 seeds."
    )
    for name in ("sweep_report.md", "sweep_report.json", "sweep_table.csv", "figures/sweep.png"):
        assert (out / name).stat().st_size > 0
    assert not (root / "sweep_report.md").exists() and not (out / "report.md").exists()
    assert json.loads((out / "sweep_report.json").read_text())["final_window"] == 2
    md = (out / "sweep_report.md").read_text()
    assert "highest mean over seeds of the final test reward" in md
    assert "winner's curse" in md and "fresh seeds" in md and "learning-curve area" in md
    assert "--set lr_critic=0.001 --set lr_actor=0.001 --seeds 3 --first-seed 3" in md
    assert f"`pdgn report {root} --final-window 2`" in md
    assert md.count("★") == 3 + 1  # the top 3 rows, and the sentence saying so


def test_sweep_report_does_not_import_jax():
    code = (
        "import sys, pdgn_jax.report.sweep, pdgn_jax.report.plots_sweep;"
        "assert not any(m.split('.')[0] in ('jax', 'flax') for m in sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_std_of_one_seed_is_null_not_nan(tmp_path):
    write_run(tmp_path / "p", "pdgn", [-2.0], seeds=[0])
    sweep = {**HEAD, "seeds": [0], "points": [{"dir": "p", "settings": {"tau": 0.1}}]}
    (tmp_path / "sweep.json").write_text(json.dumps(sweep))
    point = report_sweep.build_sweep_report(tmp_path)["points"][0]
    assert point["std"] is None and math.isclose(point["iqm"], -2.0)
