"""The learnability ladder (experiments/spread_ladder.py): its plan, its record, and its report's
g = (R − R_still) / (R_ctrl − R_still) on synthetic run directories with answers known."""

import json

import numpy as np
import pytest
from fixtures_runs import write_run  # pytest puts tests/ on sys.path

from pdgn_jax.cli import main
from pdgn_jax.commands.ladder import _record, ladder_plan
from pdgn_jax.errors import UserError
from pdgn_jax.report.ladder import build_ladder_report, make_ladder_report, share


def ladder_dir(root):
    root.mkdir(parents=True, exist_ok=True)
    rungs = [
        {"name": "easy", "env": {"num_agents": 1}, "description": "one agent"},
        {"name": "hard", "env": {}, "description": "the paper's"},
    ]
    record = {
        "preset": "ladder",
        "seeds": [0, 1, 2],
        "sets": [],
        "learners": ["pdgn", "dqn"],
        "target": {"algo": "pdgn", "g_at_least": 0.8},
        "rungs": rungs,
    }
    (root / "ladder.json").write_text(json.dumps(record))
    write_run(root / "easy" / "still", "still", [-20.0, -20.0, -20.0])
    write_run(root / "easy" / "nearest-landmark", "nearest-landmark", [-9.0, -10.0, -11.0])
    write_run(root / "easy" / "pdgn", "pdgn", [-15.0, -12.0, -11.0])  # g 0.5, 0.8, 0.9
    write_run(root / "easy" / "dqn", "dqn", [-20.0, -25.0, -20.0])  # g 0, −0.5, 0
    write_run(root / "hard" / "still", "still", [-28.0])
    write_run(root / "hard" / "nearest-landmark", "nearest-landmark", [-16.0])
    write_run(root / "hard" / "pdgn", "pdgn", [-22.0, -19.0, -25.0], status="interrupted")
    write_run(root / "hard" / "dqn", "dqn", [-22.0, -28.0, -16.0])  # g 0.5, 0, 1
    return root


def test_g_per_seed_mean_and_ci_by_hand(tmp_path):
    report = build_ladder_report(ladder_dir(tmp_path))
    easy, hard = report["rungs"]
    assert easy["references"] == {"still": -20.0, "nearest-landmark": -10.0}
    pdgn = easy["learners"]["pdgn"]
    np.testing.assert_allclose(pdgn["g"], [0.5, 0.8, 0.9])
    assert pdgn["g_mean"] == pytest.approx(2.2 / 3)
    lo, hi = pdgn["g_ci"]
    assert 0.5 <= lo < pdgn["g_mean"] < hi <= 0.9  # a resampled mean lies within the seeds' g
    np.testing.assert_allclose(easy["learners"]["dqn"]["g"], [0.0, -0.5, 0.0])
    np.testing.assert_allclose(hard["learners"]["dqn"]["g"], [0.5, 0.0, 1.0])
    # an unfinished run is left out, with why; the target is judged on every rung
    assert "pdgn" not in hard["learners"]
    assert report["missing"] == ["hard/pdgn: incomplete (interrupted)"]
    assert report["verdict"] == "P-DGN is below g = 0.8 on: easy, hard: target not met"


def test_share_is_zero_at_still_and_one_at_the_controller():
    np.testing.assert_allclose(share([-28.0, -16.0, -10.0], -28.0, -16.0), [0.0, 1.0, 1.5])
    assert np.isnan(share([-1.0], -5.0, -5.0)).all()  # no gap: no share


def test_report_files_and_the_report_command(tmp_path, capsys):
    root = ladder_dir(tmp_path / "ladder")
    assert main(["report", str(root), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "ladder_report.md").read_text()
    assert "| `easy` | one agent | -20.00 | -10.00 | -12.67 ± 1.70, **0.73** [" in text
    assert "- `hard` DQN: -22.00 → 0.50, -28.00 → 0.00, -16.00 → 1.00" in text
    assert (tmp_path / "out" / "figures" / "ladder.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "out" / "ladder_report.json").read_text())
    assert saved["rungs"][0]["learners"]["pdgn"]["g"] == pytest.approx([0.5, 0.8, 0.9])
    assert make_ladder_report(root) == 0 and (root / "ladder_report.md").is_file()


def test_plan_puts_each_rung_under_the_users_settings():
    plan = ladder_plan("ladder", ["a1-l5-local", "paper"], ["dqn"], ["env.num_landmarks=3"])
    assert list(plan) == ["a1-l5-local", "paper"]
    assert list(plan["paper"]) == ["still", "nearest-landmark", "dqn"]
    env = dict(plan["a1-l5-local"]["dqn"].env_overrides)
    assert env == {"num_agents": 1, "num_landmarks": 3, "w_base": 0.0, "w_local": 1.0}
    assert plan["paper"]["still"].final_eval_episodes == 1000
    assert plan["paper"]["dqn"].final_eval_episodes == 100
    bester = ladder_plan("ladder", ["paper"], ["bester-mpdqn"])["paper"]["bester-mpdqn"]
    assert bester.update_schedule == "step" and bester.critic_hidden == (128,)


def test_unknown_rungs_and_learners_are_refused_in_one_line(capsys):
    with pytest.raises(UserError, match="unknown rung nope; valid: a1-l1, a1-l2-local"):
        ladder_plan("ladder", ["nope"])
    assert main(["ladder", "--algos", "random", "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdgn: error: unknown learner random; valid: pdgn, pdqn, dqn,")
    assert err.count("\n") == 1


def test_the_record_grows_rung_by_rung_and_refuses_another_recipe(tmp_path):
    _record(tmp_path, "ladder", [0, 1], [], ["paper"], ["dqn"])
    _record(tmp_path, "ladder", [0, 1], [], ["a1-l1"], ["pdgn"])
    record = json.loads((tmp_path / "ladder.json").read_text())
    assert [r["name"] for r in record["rungs"]] == ["a1-l1", "paper"]  # the ladder's order
    assert record["learners"] == ["pdgn", "dqn"]
    with pytest.raises(UserError, match="holds a ladder with seeds"):
        _record(tmp_path, "ladder", [0, 1, 2], [], ["paper"], ["dqn"])


def test_a_torn_ladder_file_is_one_line_for_both_commands(tmp_path, capsys):
    (tmp_path / "ladder.json").write_text("{")
    assert main(["report", str(tmp_path)]) == 2
    assert main(["ladder", "--rungs", "a1-l1", "--algos", "dqn", "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all("ladder.json unreadable (" in line for line in lines), lines
