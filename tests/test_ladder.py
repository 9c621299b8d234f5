"""The ladders (experiments/spread_ladder.py, experiments/platform_ladder.py): their plans, their
record, and their report (g = (R − R_still) / (R_ctrl − R_still) with references, the final
number without; each rung against the one it comes from) on synthetic run directories with
answers known."""

import json

import numpy as np
import pytest
from fixtures_runs import write_run  # pytest puts tests/ on sys.path

from pdgn_jax.cli import main
from pdgn_jax.commands.ladder import _record, ladder_plan
from pdgn_jax.errors import UserError
from pdgn_jax.report.ladder import build_ladder_report, curves_ylabel, make_ladder_report, share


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
    np.testing.assert_allclose(pdgn["value"], [0.5, 0.8, 0.9])
    assert pdgn["value_mean"] == pytest.approx(2.2 / 3)
    lo, hi = pdgn["value_ci"]
    assert 0.5 <= lo < pdgn["value_mean"] < hi <= 0.9  # a resampled mean lies within the seeds' g
    np.testing.assert_allclose(easy["learners"]["dqn"]["value"], [0.0, -0.5, 0.0])
    np.testing.assert_allclose(hard["learners"]["dqn"]["value"], [0.5, 0.0, 1.0])
    # an unfinished run is left out, with why; the target is judged on every rung, and a rung
    # whose run did not finish fails it as unfinished, not as a g it never had
    assert "pdgn" not in hard["learners"]
    assert report["missing"] == ["hard/pdgn: incomplete (interrupted)"]
    expected = "P-DGN is below g = 0.8 on: easy; not finished on: hard: target not met"
    assert report["verdict"] == expected


def test_a_ladder_run_without_the_targets_learner_does_not_judge_it(tmp_path):
    root = ladder_dir(tmp_path)  # `pdgn ladder --algos dqn`: P-DGN was never asked for
    record = json.loads((root / "ladder.json").read_text())
    (root / "ladder.json").write_text(json.dumps({**record, "learners": ["dqn"]}))
    report = build_ladder_report(root)
    assert report["verdict"] == "P-DGN is not among this ladder's learners: not judged"
    assert set(report["rungs"][0]["learners"]) == {"dqn"}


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
    assert (tmp_path / "out" / "figures" / "ladder_curves.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "out" / "ladder_report.json").read_text())
    assert saved["rungs"][0]["learners"]["pdgn"]["value"] == pytest.approx([0.5, 0.8, 0.9])
    # the curves are the runs' rewards, not g (they said "greedy g" over rewards of -45..-25)
    assert saved["measure"] == "g" and curves_ylabel(saved) == "greedy reward, mean over seeds"
    assert make_ladder_report(root) == 0 and (root / "ladder_report.md").is_file()


def test_plan_puts_each_rung_under_the_users_settings():
    plan = ladder_plan(
        "spread", "ladder", ["a1-l5-local", "paper"], ["dqn"], ["env.num_landmarks=3"]
    )
    assert list(plan) == ["a1-l5-local", "paper"]
    assert list(plan["paper"]) == ["still", "nearest-landmark", "dqn"]
    env = dict(plan["a1-l5-local"]["dqn"].env_overrides)
    assert env == {"num_agents": 1, "num_landmarks": 3, "w_base": 0.0, "w_local": 1.0}
    assert plan["paper"]["still"].final_eval_episodes == 1000
    assert plan["paper"]["dqn"].final_eval_episodes == 100
    bester = ladder_plan("spread", "ladder", ["paper"], ["bester-mpdqn"])["paper"]["bester-mpdqn"]
    assert bester.update_schedule == "step" and bester.critic_hidden == (128,)


def test_unknown_rungs_and_learners_are_refused_in_one_line(capsys):
    with pytest.raises(UserError, match="unknown rung nope; valid: a1-l1, a1-l2-local"):
        ladder_plan("spread", "ladder", ["nope"])
    assert main(["ladder", "--algos", "random", "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdgn: error: unknown learner random; valid: pdgn, pdqn, dqn,")
    assert err.count("\n") == 1


def test_the_record_grows_rung_by_rung_and_refuses_another_recipe(tmp_path):
    _record("spread", tmp_path, "ladder", [0, 1], [], ["paper"], ["dqn"])
    _record("spread", tmp_path, "ladder", [0, 1], [], ["a1-l1"], ["pdgn"])
    record = json.loads((tmp_path / "ladder.json").read_text())
    assert [r["name"] for r in record["rungs"]] == ["a1-l1", "paper"]  # the ladder's order
    assert record["learners"] == ["pdgn", "dqn"]
    with pytest.raises(UserError, match="holds a ladder with seeds"):
        _record("spread", tmp_path, "ladder", [0, 1, 2], [], ["paper"], ["dqn"])


def test_a_torn_ladder_file_is_one_line_for_both_commands(tmp_path, capsys):
    (tmp_path / "ladder.json").write_text("{")
    assert main(["report", str(tmp_path)]) == 2
    assert main(["ladder", "--rungs", "a1-l1", "--algos", "dqn", "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all("ladder.json unreadable (" in line for line in lines), lines


def learner_ladder_dir(root):
    """Platform-like: no references, one learner per rung, rungs that come from others."""
    root.mkdir(parents=True, exist_ok=True)
    rungs = [
        {"name": "base", "description": "theirs", "algo": "bester-pdqn", "from": None},
        {"name": "lr", "description": "+ our lr", "algo": "bester-pdqn", "from": "base"},
        {"name": "ours", "description": "our head", "algo": "pdqn", "from": "lr"},
    ]
    record = {
        "env": "platform",
        "preset": "ladder",
        "seeds": [0, 1, 2, 3, 4],
        "sets": [],
        "metric": ["test_reward", "return"],
        "references": [],
        "learners": ["bester-pdqn", "pdqn"],
        "target": None,
        "rungs": rungs,
    }
    (root / "ladder.json").write_text(json.dumps(record))
    write_run(root / "base" / "bester-pdqn", "bester-pdqn", [0.9, 1.0, 0.8, 1.0, 0.9])
    write_run(root / "lr" / "bester-pdqn", "bester-pdqn", [0.95, 0.85, 0.9, 1.0, 0.8])
    write_run(root / "ours" / "pdqn", "pdqn", [0.2, 0.3, 0.25, 0.35, 0.1])
    return root


def test_a_rung_against_the_one_it_comes_from_by_hand(tmp_path):
    report = build_ladder_report(learner_ladder_dir(tmp_path))
    assert report["measure"] == "return" and report["missing"] == []
    lr, ours = report["comparisons"]  # `base` comes from nothing
    assert (lr["rung"], lr["from"], ours["rung"], ours["from"]) == ("lr", "base", "ours", "lr")
    assert lr["delta"] == pytest.approx(0.9 - 0.92) and not lr["costs"]
    # every `ours` seed below every `lr` seed: the exact two-sided p of 5 against 5 is 2/252
    assert ours["delta"] == pytest.approx(0.24 - 0.9) and ours["p"] == pytest.approx(2 / 252)
    assert ours["costs"] and ours["from_algo"] == "bester-pdqn"
    lo, hi = ours["delta_ci"]
    assert -0.9 < lo < ours["delta"] < hi < -0.5  # within the extremes of resampled means
    # no references: the value is the final number itself
    assert report["rungs"][2]["learners"]["pdqn"]["value"] == pytest.approx(
        [0.2, 0.3, 0.25, 0.35, 0.1]
    )


def test_the_learner_ladder_report_shows_the_costs(tmp_path):
    root = learner_ladder_dir(tmp_path / "ladder")
    assert main(["report", str(root)]) == 0
    text = (root / "ladder_report.md").read_text()
    assert text.startswith("# Platform learner ladder")
    assert "| `ours` | `lr` | -0.66 [" in text and "| 0.008 | **yes** |" in text
    assert "| `lr` | `base` | -0.02 [" in text and "| no |" in text
    assert "- `ours` P-DQN: 0.200, 0.300, 0.250, 0.350, 0.100" in text


def test_the_platform_plan_trains_each_rung_s_own_learner_with_its_settings():
    plan = ladder_plan("platform", "ladder")
    assert list(plan["bester"]) == ["bester-pdqn"] and list(plan["pdqn"]) == ["pdqn"]
    bester, tau = plan["bester"]["bester-pdqn"], plan["tau"]["bester-pdqn"]
    assert (bester.lr_critic, bester.lr_schedule, bester.tau) == (1e-3, "constant", 0.1)
    assert (tau.lr_critic, tau.lr_schedule, tau.tau, tau.tau_actor) == (
        1e-2,
        "robbins_monro",
        0.01,
        0.01,
    )
    assert bester.episodes == tau.episodes == 5000 and tau.update_schedule == "step"
    assert plan["no-pass-through"]["bester-pdqn"].param_init == ()
    assert bester.param_init != ()
    # asking for one learner keeps only its rungs
    assert set(ladder_plan("platform", "ladder", learners=["pdqn"])) == {
        "pdqn",
        "pdqn-bester-opt",
        "pdqn-multipass",
        "pdqn-small",
        "pdqn-small-mean-reg",
    }
    assert plan["pdgn-multipass"]["pdgn"].multipass and not plan["pdqn"]["pdqn"].multipass
    with pytest.raises(UserError, match="no ladder for env 'probe'; valid: spread, platform, goal"):
        ladder_plan("probe", "ladder")


def test_the_goal_plan_puts_bester_s_goal_recipe_and_pass_through_on_the_paper_s_head():
    plan = ladder_plan("goal", "quick")
    bester = plan["bester"]["bester-pdqn"]
    assert (bester.lr_critic, bester.lr_actor, bester.episodes) == (1e-3, 1e-5, 3000)
    assert len(bester.param_init_weights) == 4 and bester.param_init[2] > 0.85
    assert plan["no-pass-through"]["bester-pdqn"].param_init_weights == ()
    opt = plan["pdqn-bester-opt"]["pdqn"]
    assert (opt.lr_actor, opt.lr_schedule, opt.tau, opt.max_grad_norm) == (
        1e-5,
        "constant",
        0.1,
        1.0,
    )
    assert opt.param_init == () and opt.critic_hidden == (256,) and opt.encoder_out == 256
    wide = plan["pdqn-wide-pass-through"]["pdqn"]
    assert (wide.lr_actor, wide.lr_schedule, wide.tau) == (1e-3, "robbins_monro", 0.01)
    assert (wide.param_init, wide.param_init_weights) == (
        bester.param_init,
        bester.param_init_weights,
    )
    assert wide.param_out_init_std == 1e-5
