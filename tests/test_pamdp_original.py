"""benchmarks/pamdp_original.py, the parts that need neither torch nor the original checkouts:
it imports without running anything, a missing checkout is a one-line error, and its packed runs
come back as a run directory that `pdgn report` sets beside ours as "MP-DQN (original code)"."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures_runs import write_run

from pdgn_jax.report import experiment as report

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "pamdp_original.py"


@pytest.fixture(scope="module")
def script():
    before = set(sys.modules)
    spec = importlib.util.spec_from_file_location("pamdp_original", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    # nothing of the original's world (nor of ours) is imported until a command runs
    assert not {"torch", "gym", "pdgn_jax.learner.trainer"} & (set(sys.modules) - before)
    return module


def test_a_missing_checkout_is_a_one_line_error(script, tmp_path, monkeypatch, capsys):
    for var in ("MPDQN_REPO", "GYM_PLATFORM_REPO", "GYM_GOAL_REPO"):
        monkeypatch.delenv(var, raising=False)
    argv = ["train", "--env", "goal", "--seed", "0", "--out", str(tmp_path / "run")]
    assert script.main(argv) == 2
    err = capsys.readouterr().err
    assert err == "pamdp_original: no mpdqn checkout: pass --mpdqn DIR or set MPDQN_REPO\n"
    assert script.main([*argv, "--mpdqn", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    expected = f"--mpdqn {tmp_path}: no agents/pdqn_multipass.py there (not a checkout of it?)"
    assert err == f"pamdp_original: {expected}"
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "pdqn_multipass.py").touch()
    monkeypatch.setenv("MPDQN_REPO", str(tmp_path))
    assert script.main(argv) == 2
    err = capsys.readouterr().err
    assert "no gym-goal checkout: pass --gym-goal DIR or set GYM_GOAL_REPO" in err
    assert not (tmp_path / "run").exists()  # nothing written before the checks pass


def test_packed_runs_are_reported_beside_ours(script, tmp_path):
    """Per-seed runs of the original -> one .npz -> one run directory; the report reads it as
    its own algorithm, on Goal's metric (test_success), with every seed's final number."""
    theirs, ours = [0.5, 0.7, 0.6], [0.55, 0.65, 0.75, 0.8]
    common = dict(env="goal", preset="paper", episodes=12, eval_every=4, metric="test_success")
    for seed, final in enumerate(theirs):  # one directory per seed, as `train` writes them
        write_run(
            tmp_path / "orig" / f"seed-{seed}", "original-mpdqn", [final], seeds=[seed], **common
        )
    packed = tmp_path / "goal.npz"
    assert script.main(["pack", str(tmp_path / "orig"), "--to", str(packed)]) == 0
    exp = tmp_path / "exp"
    assert script.main(["unpack", str(packed), "--out", str(exp / "original-mpdqn")]) == 0
    write_run(exp / "bester-mpdqn", "bester-mpdqn", ours, **common)
    built, curves = report.build_report(exp)
    names = [a["name"] for a in built["algorithms"]]
    assert names == ["MP-DQN (Bester)", "MP-DQN (original code)"]
    finals = built["algorithms"][1]["final_test_reward"]
    assert [finals[str(s)] for s in range(3)] == pytest.approx(theirs)
    assert built["kruskal_wallis"]["n_per_algorithm"] == {names[0]: 4, names[1]: 3}
    assert len(curves) == 2 and all(len(c.train.episodes) for c in curves)
    summary = json.loads((exp / "original-mpdqn" / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["final_test_success"] == pytest.approx(
        theirs
    )
    # the train curve survives the packing: every episode's reward, as written
    rows = [json.loads(line) for line in (exp / "original-mpdqn" / "metrics.jsonl").open()]
    first = [json.loads(line) for line in (tmp_path / "orig" / "seed-0" / "metrics.jsonl").open()]
    np.testing.assert_allclose(
        [r["train_reward"] for r in rows if r["seed"] == 0],
        [r["train_reward"] for r in first],
        rtol=1e-6,
    )


def test_pack_refuses_unfinished_or_clashing_runs(script, tmp_path, capsys):
    common = dict(env="goal", preset="paper", episodes=12, eval_every=4)
    write_run(
        tmp_path / "a" / "seed-0",
        "original-mpdqn",
        [0.5],
        seeds=[0],
        status="interrupted",
        **common,
    )
    assert script.main(["pack", str(tmp_path / "a"), "--to", str(tmp_path / "x.npz")]) == 2
    assert "not finished" in capsys.readouterr().err
    write_run(tmp_path / "b" / "one", "original-mpdqn", [0.5], seeds=[0], **common)
    write_run(tmp_path / "b" / "two", "original-mpdqn", [0.6], seeds=[0], **common)
    assert script.main(["pack", str(tmp_path / "b"), "--to", str(tmp_path / "x.npz")]) == 2
    assert "seeds [0, 0] repeat" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_truncate_reports_both_sides_at_a_budget_both_reached(script, tmp_path, capsys):
    common = dict(env="platform", preset="paper", episodes=20, eval_every=5)
    write_run(tmp_path / "ours", "bester-mpdqn", [0.9, 0.8], **common)
    write_run(
        tmp_path / "theirs",
        "original-mpdqn",
        [0.7],
        episodes_done=12,
        summary=False,
        **{k: v for k, v in common.items()},
    )  # still going: 12 of 20 episodes
    for name in ("ours", "theirs"):
        argv = [
            "truncate",
            str(tmp_path / name),
            "--at",
            "10",
            "--out",
            str(tmp_path / "at10" / name),
        ]
        assert script.main(argv) == 0
    built, _ = report.build_report(tmp_path / "at10")
    assert [a["name"] for a in built["algorithms"]] == ["MP-DQN (Bester)", "MP-DQN (original code)"]
    assert {
        e for a in built["algorithms"] for v in a["final_eval_episodes"].values() for e in v
    } == {9}
    assert not [w for w in built["warnings"] if "incomplete" in w]
    argv = ["truncate", str(tmp_path / "theirs"), "--at", "15", "--out", str(tmp_path / "x")]
    assert script.main(argv) == 2  # its evaluation at episode 14 is not there yet
    assert "seed 0 has no evaluation at episode 14 yet" in capsys.readouterr().err
    assert script.main([*argv[:3], "7", *argv[4:]]) == 2
    assert "--at 7: must be a multiple of the run's eval_every (5)" in capsys.readouterr().err


def test_their_pdqn_runs_under_its_own_name(script):
    opts = dict(
        initial_memory_threshold=500,
        batch_size=128,
        replay_memory_size=10_000,
        gamma=0.9,
        epsilon_final=0.01,
        epsilon_steps=1000,
        learning_rate_actor=1e-3,
        learning_rate_actor_param=1e-4,
        tau_actor=0.1,
        tau_actor_param=0.001,
        clip_grad=10.0,
        layers=[128],
    )
    config = script.run_config("platform", [0], opts, script.PROTOCOL, {})
    assert config["algo"] == "original-mpdqn"  # their run script's default agent
    config = script.run_config("platform", [0], {**opts, "_algo": "pdqn"}, script.PROTOCOL, {})
    assert config["algo"] == "original-pdqn"
    assert script.algo_name({"act_after_update": True}, "pdqn") == "original-pdqn-act-after"
    assert report.display_name("original-pdqn") == "P-DQN (original code)"


def test_our_platform_speaks_the_raw_envs_interface_and_survives_a_checkpoint():
    """benchmarks/pamdp_our_env.py's OurPlatform, what their loop steps with --our-env: reset and
    step as the raw gym-platform env's (obs f32[9] = our observation, the sub-step count), only
    the chosen kind's parameter acts, and a pickled copy goes on exactly as the original does."""
    import pickle

    import jax

    from envs_jax.platform import Platform

    sys.path.insert(0, str(SCRIPT.parent))
    try:
        from pamdp_our_env import OurPlatform
    finally:
        sys.path.remove(str(SCRIPT.parent))
    env = OurPlatform(seed=3, x64=False, action_space=None)
    obs, steps = env.reset()
    ours = Platform()
    _, state = ours.reset(jax.random.PRNGKey(0))
    assert steps == 0 and obs.shape == (9,)
    # OurPlatform's reset is jitted, this one eager: XLA may round one feature an ulp apart
    np.testing.assert_allclose(obs, np.asarray(ours.observe(state)[0]), rtol=1e-6)
    hop = (1, [np.array([-5.0]), np.array([500.0]), np.array([-5.0])])
    (o1, n1), r1, t1, _ = env.step(hop)
    assert o1.shape == (9,) and n1 > 1 and isinstance(r1, float) and t1 in (False, True)
    copy = pickle.loads(pickle.dumps(env))
    other = (1, [np.array([30.0]), np.array([500.0]), np.array([0.0])])  # the others changed
    for _ in range(5):
        a, b = env.step(hop), copy.step(other)
        np.testing.assert_array_equal(a[0][0], b[0][0])
        assert a[1:3] == b[1:3] and a[0][1] == b[0][1] and env.success == copy.success
