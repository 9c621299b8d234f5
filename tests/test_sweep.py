"""`pdgn sweep`: points, programs, and a point's numbers bitwise those of training it alone."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from pdgn_jax.cli import main
from pdgn_jax.config import resolve
from pdgn_jax.driver import sweep
from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.driver.chunk_metrics import read_lane_failures
from pdgn_jax.driver.devices import Layout
from pdgn_jax.driver.runner import _note_lane_failures, _Run, read_rows
from pdgn_jax.errors import UserError
from pdgn_jax.learner.hparams import structure, traced_names
from pdgn_jax.learner.trainer import Trainer

PROBE = ["--env", "probe", "--algo", "pdgn", "--preset", "smoke", "--no-progress"]


def test_grid_is_every_combination_last_axis_fastest():
    axes = sweep.parse_axes(["lr_critic=1e-2,1e-3", "critic_hidden=[8,8],[16]"])
    assert axes == {"lr_critic": ["1e-2", "1e-3"], "critic_hidden": ["[8,8]", "[16]"]}
    assert sweep.grid_points(axes) == [
        {"lr_critic": 0.01, "critic_hidden": [8, 8]},
        {"lr_critic": 0.01, "critic_hidden": [16]},
        {"lr_critic": 0.001, "critic_hidden": [8, 8]},
        {"lr_critic": 0.001, "critic_hidden": [16]},
    ]


def test_random_points_are_seeded_and_log_uniform_over_positive_ranges():
    axes = sweep.parse_axes(["lr_actor=1e-5:1e-1", "gamma=0.8:0.99", "multipass=true,false"])
    a, b = sweep.random_points(axes, 200, 3), sweep.random_points(axes, 200, 3)
    assert a == b and a != sweep.random_points(axes, 200, 4)
    lr = np.log10([p["lr_actor"] for p in a])
    assert lr.min() >= -5 and lr.max() <= -1
    # log-uniform: each decade holds about a quarter (uniform would put ~90 % in the last one)
    assert 0.15 < np.mean(lr < -4) < 0.35
    gamma = np.array([p["gamma"] for p in a])
    assert 0.8 <= gamma.min() and gamma.max() <= 0.99 and abs(np.mean(gamma) - 0.895) < 0.02
    assert {p["multipass"] for p in a} == {True, False}


@pytest.mark.parametrize(
    "items, message",
    [
        (["lr_critic"], "malformed --grid"),
        (["lr_critic=1e-2", "lr_critic=1e-3"], "twice"),
        (["lr_critic=1e-3:1e-2"], "needs --random"),
    ],
)
def test_bad_grids_are_one_line_errors(items, message):
    with pytest.raises(UserError, match=message):
        sweep.grid_points(sweep.parse_axes(items))


def test_points_share_a_program_unless_a_shape_or_a_switch_differs():
    points = [
        {"lr_critic": 1e-2},
        {"lr_critic": 1e-3, "tau": 0.05},  # traced only: same program
        {"lr_critic": 1e-3, "critic_hidden": [16]},  # a width: its own program
        {"max_grad_norm": 0.0},  # clipping switched off: its own program
        {"max_grad_norm": 3.0},  # clipping on, another bound: the first program
    ]
    plan = sweep.plan("probe", "pdgn", "smoke", [0], points, {}, {}, {})
    assert [p.program for p in plan.points] == [0, 0, 1, 2, 0]
    assert "max_grad_norm" not in plan.programs[2].traced
    assert "max_grad_norm" in traced_names(plan.points[0].config)
    assert structure(plan.points[0].config) == structure(plan.points[1].config)


def test_a_bad_point_names_itself():
    with pytest.raises(UserError, match="sweep point 001-tau=2.*tau=2"):
        sweep.plan("probe", "pdgn", "smoke", [0], [{"tau": 0.5}, {"tau": 2.0}], {}, {}, {})


def test_a_diverged_lane_is_recorded_and_the_others_train_on(tmp_path):
    config = resolve("probe", "pdgn", "smoke")
    layout = Layout.for_run(3)
    run = _Run(Trainer(config), config, [0, 1, 2], tmp_path, None, None, layout, lane_failures={})
    ok = np.ones((3, 3), np.float32)
    bad = ok.copy()
    bad[1, 2] = np.nan  # lane 2 at episode 11
    metrics = {"train_reward": bad, "test_reward": ok, "critic_loss": ok}
    _note_lane_failures(run, metrics, 10, ("critic_loss",))
    assert read_lane_failures(tmp_path) == {2: {"episode": 11, "key": "train_reward"}}
    bad[0, 0] = np.nan  # a later chunk: lane 0 fails; lane 2 keeps its first failure
    _note_lane_failures(run, metrics, 13, ("critic_loss",))
    assert read_lane_failures(tmp_path) == {
        0: {"episode": 13, "key": "train_reward"},
        2: {"episode": 11, "key": "train_reward"},
    }


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


# ~15-40 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_lanes_of_one_program_train_bitwise_as_their_configs_alone():
    """The trainer level of the guarantee (the CLI test below is slow): seed 0 of two configs
    that differ in traced settings, as two lanes of one program and the second one alone."""
    one = resolve("probe", "pdqn", "smoke")
    two = resolve("probe", "pdqn", "smoke", {"lr_actor": 3e-3, "gamma": 0.5, "eps_decay": 0.3})
    program = Trainer(one)
    state, metrics = program.train_chunk(program.init([0, 0], [one, two]), 5)
    alone = Trainer(two)
    state_alone, metrics_alone = alone.train_chunk(alone.init([0]), 5)
    for key, values in metrics.items():
        np.testing.assert_array_equal(np.asarray(values)[:, 1:], metrics_alone[key], err_msg=key)
    assert not np.array_equal(metrics["epsilon"][:, 0], metrics["epsilon"][:, 1])
    lane = jax.tree.map(lambda x: x[1:], state.seeds)
    for x, y in zip(_leaves(lane), _leaves(state_alone.seeds)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow  # ~40 s: two compiles, the split, the report
def test_a_sweep_point_is_bitwise_the_same_run_trained_alone(tmp_path, capsys):
    """Two points in one program (traced step size and τ), 2 seeds each, against the second
    point trained alone with `pdgn train`: every metric and every final array equal."""
    out = tmp_path / "sweep"
    grid = ["--grid", "lr_critic=1e-2,3e-3", "tau=0.05"]
    assert main(["sweep", *PROBE, "--seeds", "2", *grid, "--out", str(out)]) == 0
    info = json.loads((out / "sweep.json").read_text())
    assert len(info["programs"]) == 1 and len(info["points"]) == 2
    point = out / info["points"][1]["dir"]
    alone = tmp_path / "alone"
    sets = ["--set", "lr_critic=3e-3", "tau=0.05"]
    assert main(["train", *PROBE, "--seeds", "2", *sets, "--out", str(alone)]) == 0
    assert json.loads((point / "config.json").read_text()) == json.loads(
        (alone / "config.json").read_text()
    )
    assert (point / "metrics.jsonl").read_text() == (alone / "metrics.jsonl").read_text()
    config = resolve("probe", "pdgn", "smoke", {"lr_critic": 3e-3, "tau": 0.05})
    like = Trainer(config).init([0, 1])
    a = Checkpoints(point, 3).restore(like)
    b = Checkpoints(alone, 3).restore(like)
    for x, y in zip(_leaves(a), _leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert (out / "sweep_report.md").exists()
    # the same command again: nothing to train
    capsys.readouterr()
    assert main(["sweep", *PROBE, "--seeds", "2", *grid, "--out", str(out), "--no-report"]) == 0
    assert "already finished, skipped" in capsys.readouterr().out
    # another sweep into the same directory is refused
    other = ["--grid", "lr_critic=1e-2"]
    assert main(["sweep", *PROBE, "--seeds", "2", *other, "--out", str(out)]) == 2
    assert "holds another sweep" in capsys.readouterr().err


# ~63 s of two whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_two_programs_split_into_their_own_points_and_a_diverged_point_fails_alone(tmp_path):
    """Four points, two programs (critic widths), one seed each: in each program the second
    point's critic step size (1e30) diverges. Each point's rows are its own lane's of its own
    program (the lane's place in the program, not the point's place in the sweep: program 1
    holds points 1 and 3), the diverged points say failed/non-finite and the others finished.
    DQN: the cheapest whole program to compile (two programs, ~25 s of CPU)."""
    out = tmp_path / "sweep"
    dqn = [arg if arg != "pdgn" else "dqn" for arg in PROBE]
    grid = ["--grid", "lr_critic=3e-3,1e30", "critic_hidden=[32,32],[16]"]
    argv = ["sweep", *dqn, "--seeds", "1", *grid, "--out", str(out), "--no-report"]
    assert main(argv) == 0
    info = json.loads((out / "sweep.json").read_text())
    assert [p["program"] for p in info["points"]] == [0, 1, 0, 1]
    programs = [read_rows(out / g["dir"] / "metrics.jsonl") for g in info["programs"]]
    for point in info["points"]:
        program = info["programs"][point["program"]]
        lane = program["points"].index(info["points"].index(point))  # 1 seed: lane = place
        rows = read_rows(out / point["dir"] / "metrics.jsonl")
        theirs = [{**r, "seed": 0} for r in programs[point["program"]] if r["seed"] == lane]
        assert rows == theirs and len(rows) == 6, point["dir"]
        summary = json.loads((out / point["dir"] / "summary.json").read_text())
        if point["settings"]["lr_critic"] > 1:
            assert summary["status"] == "failed" and summary["reason"] == "non-finite"
            assert any(r["critic_loss"] is None for r in rows[2:])  # past warm-up: NaN, null
        else:
            assert summary["status"] == "finished", point["dir"]
            assert all(r["critic_loss"] is not None for r in rows[2:])
            assert np.isfinite(summary["final_test_reward"]).all()
