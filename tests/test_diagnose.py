"""benchmarks/diagnose.py: the return-to-go, the slopes and the summaries are what they claim, and
(slow) the whole tool on an untrained run plays the same greedy states as the evaluation."""

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.config import resolve
from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.driver.rollout import record_rollout, restore_agent
from pdgn_jax.driver.runner import prepare_run_dir
from pdgn_jax.learner.networks import policy
from pdgn_jax.learner.trainer import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as the script runs
import diagnose  # noqa: E402


@pytest.fixture(scope="module")
def agent():
    trainer = Trainer(resolve("spread", "pdgn", "smoke"))
    return trainer.agent, jax.jit(trainer.agent.init)(jax.random.PRNGKey(0))


def test_horizon_is_the_first_power_below_the_tolerance():
    assert diagnose.horizon(0.9) == 29 and 0.9**29 <= 0.05 < 0.9**28
    assert diagnose.horizon(0.5) == 5  # 0.5^5 = 0.031 ≤ 0.05 < 0.5^4
    assert diagnose.horizon(0.5, 0.25) == 2  # an exact power counts


def test_returns_to_go_is_the_discounted_sum_up_to_a_termination():
    reward = jnp.array([[1.0, -1.0], [2.0, 0.0], [4.0, 3.0], [100.0, 100.0]])
    alive = jnp.array([True, True, True, False])  # terminated at step 2: step 3 never happened
    g = np.asarray(diagnose.returns_to_go(reward, alive, 0.5))
    want = [[1 + 0.5 * 2 + 0.25 * 4, -1 + 0.25 * 3], [2 + 0.5 * 4, 0.5 * 3], [4, 3], [0, 0]]
    np.testing.assert_allclose(g, want)


def _graph(agent, key):
    env = agent.env
    k_obs, k_x, k_m = jax.random.split(key, 3)
    obs = jax.random.normal(k_obs, (env.num_agents, env.obs_dim))
    x = jax.random.uniform(k_x, (env.num_agents, env.param_dim), minval=0.1, maxval=0.9)
    mean = jax.random.normal(k_m, (env.num_agents, env.param_dim))
    return obs, x, mean


def _central_difference(f, at, h=1e-3):
    """(f(at + h·e_p) − f(at − h·e_p)) / 2h for every column p of `at` f[N, P] -> [P, N, ...]."""
    steps = h * jnp.eye(at.shape[-1], dtype=at.dtype)[:, None, :]  # [P, 1, P]
    return (jax.vmap(f)(at + steps) - jax.vmap(f)(at - steps)) / (2 * h)


def test_own_slope_is_the_finite_difference_of_its_kinds_q_in_env_units(agent):
    agent, state = agent
    obs, x, _ = _graph(agent, jax.random.PRNGKey(1))

    @jax.jit
    def both(x):
        fd = _central_difference(lambda x: agent.q_values(state.critic, obs, x), x)  # [P, N, K]
        own = fd[jnp.arange(x.shape[-1]), :, jnp.asarray(agent.env.param_kind)]  # [P, N]
        return diagnose.own_slopes(agent, state.critic, obs, x), own.T

    slope, fd = map(np.asarray, both(x))
    np.testing.assert_allclose(slope, fd, rtol=0.02, atol=2e-3)
    assert np.abs(slope).max() > 0.05  # not trivially zero


def test_actor_slope_is_the_finite_difference_of_the_summed_q_in_the_mean(agent):
    agent, state = agent
    obs, _, mean = _graph(agent, jax.random.PRNGKey(2))

    @jax.jit
    def both(mean):
        squash = policy(mean, jnp.zeros_like(mean), agent.low, agent.high)[1]

        def total(m):  # per agent: Σ_k Q_k(o, x(m))
            return jnp.sum(agent.q_values(state.critic, obs, squash.forward(m)), -1)

        fd = _central_difference(total, mean)  # [P, N]
        return diagnose.actor_slopes(agent, state.critic, obs, mean), fd.T

    grad, fd = map(np.asarray, both(mean))
    np.testing.assert_allclose(grad, fd, rtol=0.02, atol=2e-3)
    assert np.abs(grad).max() > 0.05


def test_controller_action_changes_only_its_own_kinds_columns(agent):
    agent, _ = agent
    from envs_jax.spread_scripted import nearest_landmark_action

    @jax.jit
    def both(key):
        _, env_state = agent.env.reset(key)
        greedy_x = jnp.full((agent.env.num_agents, agent.env.param_dim), 0.5)
        got = diagnose.controller_action(agent, env_state, greedy_x)
        return got, nearest_landmark_action(agent.env, env_state)

    (kind, x), want = jax.device_get(both(jax.random.PRNGKey(3)))
    np.testing.assert_array_equal(kind, want.kind)
    rows = np.arange(len(kind))
    np.testing.assert_allclose(x[rows, kind], want.param[rows, kind])
    others = np.arange(agent.env.param_dim)[None, :] != kind[:, None]
    assert others.any() and np.all(x[others] == 0.5)


def test_summaries_count_only_the_valid_agent_steps_and_each_kinds_own_column():
    env = Trainer(resolve("spread", "pdgn", "smoke")).env
    config = resolve("spread", "pdgn", "smoke")
    e, t, n, p = 1, 4, env.num_agents, env.param_dim
    valid = np.array([[True, True, True, False]])
    kind = np.zeros((e, t, n), np.int32)
    kind[0, 0] = 1  # step 0: every agent moves left; steps 1, 2: no_action
    param = np.full((e, t, n, p), 0.25)
    param[..., 1] = 0.75
    log_std = np.full((e, t, n, p), config.log_std_min + 0.01)
    log_std[0, 1:] = 0.0
    slope = np.where(valid[..., None, None], 1.0, -1e6) * np.ones((e, t, n, p))
    slope[0, 0, :, 1] = -2.0  # move_left's slope where it is taken
    m = {
        "valid": valid,
        "kind": kind,
        "param": param,
        "Q": np.broadcast_to(np.where(valid, np.arange(t) * 1.0, 1e6)[..., None], (e, t, n)),
        "G": np.broadcast_to(np.where(valid, 5.0 - 2 * np.arange(t), -1e6)[..., None], (e, t, n)),
        "log_std": log_std,
        "mean": np.zeros((e, t, n, p)),
        "x": param,
        "slope": slope,
        "actor_slope": np.zeros((e, t, n, p)),
    }
    out = diagnose.summarise(env, config, m)
    assert out["critic"]["mean_Q"] == pytest.approx(1.0)  # (0 + 1 + 2) / 3: step 3 left out
    assert out["critic"]["agent_steps"] == 3 * n
    assert out["critic"]["mean_Q_minus_G"] == pytest.approx(1.0 - 3.0)  # G: 5, 3, 1
    assert out["critic"]["corr"] == pytest.approx(-1.0)
    shares = {k: v["share"] for k, v in out["kinds"].items()}
    assert shares["move_left"] == pytest.approx(1 / 3) and shares["no_action"] == pytest.approx(
        2 / 3
    )
    assert sum(shares.values()) == pytest.approx(1.0)
    assert out["kinds"]["move_left"]["mean_param"] == pytest.approx(0.75)  # its own column
    assert np.isnan(out["kinds"]["no_action"]["mean_param"])  # the env ignores it
    assert np.isnan(out["kinds"]["move_up"]["mean_param"])  # never chosen
    head = out["head"]["move_left"]
    assert head["at_log_std_min"] == pytest.approx(1 / 3) and head["at_log_std_max"] == 0.0
    assert head["x_near_high"] == 0.0 and out["head"]["move_right"]["x_near_low"] == 0.0
    left = out["slope"]["move_left"]
    assert left["dQ_dx"] == pytest.approx(0.0) and left["dQ_dx_positive"] == pytest.approx(2 / 3)
    assert left["dQ_dx_chosen"] == -2.0 and left["dQ_dx_chosen_positive"] == 0.0
    assert out["slope"]["move_up"]["dQ_dx"] == 1.0 and np.isnan(
        out["slope"]["move_up"]["dQ_dx_chosen"]
    )


def write_untrained_run(path: Path, algo: str, seeds: list[int]) -> Path:
    """A run directory with a checkpoint of the initial agents (no compiled training)."""
    config = resolve("spread", algo, "smoke")
    prepare_run_dir(path, config, seeds)
    checkpoints = Checkpoints(path, config.ckpt_keep)
    state = Trainer(config).init(seeds)
    checkpoints.save(config.episodes, state.replace(episode=jnp.asarray(config.episodes)))
    checkpoints.close()
    return path


@pytest.mark.slow  # ~30 s on 2 cores: compiling the measurement (rollouts, gradients)
def test_whole_tool_on_an_untrained_pdgn_run(tmp_path, capsys):
    run = write_untrained_run(tmp_path / "run", "pdgn", [3, 4])
    out_json = tmp_path / "d.json"
    assert diagnose.main([str(run), "--episodes", "3", "--json", str(out_json)]) == 0
    printed = capsys.readouterr().out
    for n in range(1, 6):
        assert f"### {n}. " in printed
    result = json.loads(out_json.read_text())
    config = resolve("spread", "pdgn", "smoke")
    env = Trainer(config).env
    assert result["H"] == 29 and result["T"] == env.max_steps and set(result["seeds"]) == {"3", "4"}
    for per in result["seeds"].values():
        assert per["epsilon"] == pytest.approx(max(0.1, 1 - 0.1 * (config.episodes - 1)))
        for name in ("greedy", "behaviour"):
            r = per[name]
            assert r["critic"]["agent_steps"] == 3 * env.max_steps * env.num_agents
            assert sum(v["share"] for v in r["kinds"].values()) == pytest.approx(1.0)
            for v in r["head"].values():
                assert config.log_std_min <= v["log_std_min"] <= v["log_std_max"]
                assert v["log_std_max"] <= config.log_std_max and 0 <= v["x_mean"] <= 1
            assert 0 <= r["controller"]["prefers_controller"] <= 1
    # the greedy states at t < T are the evaluation's, though played past the time limit
    trainer = Trainer(config)
    agent, _ = restore_agent(run, trainer, [3, 4], 4)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(3))
    kinds = jax.vmap(lambda k: record_rollout(trainer, agent, k)["kind"])(keys)
    share = np.bincount(np.asarray(kinds).ravel(), minlength=env.num_kinds) / kinds.size
    got = [result["seeds"]["4"]["greedy"]["kinds"][k]["share"] for k in env.kind_names]
    np.testing.assert_allclose(got, share, atol=1e-9)
    # greedy: the taken kind is the critic's argmax, so Q(taken) is the greedy Q
    greedy = result["seeds"]["4"]["greedy"]
    assert greedy["controller"]["mean_Q_greedy"] == pytest.approx(greedy["critic"]["mean_Q"])


@pytest.mark.slow  # ~6 s: DQN's measurement compiles without the gradients
def test_dqn_gets_the_critic_and_the_kinds_only(tmp_path):
    result = diagnose.diagnose(write_untrained_run(tmp_path / "run", "dqn", [0]), 2)
    for r in (result["seeds"]["0"][name] for name in ("greedy", "behaviour")):
        assert set(r) == {"critic", "kinds"}
        assert sum(v["share"] for v in r["kinds"].values()) == pytest.approx(1.0)
        assert np.isfinite(r["critic"]["mean_Q"]) and r["critic"]["mean_G"] < 0


def test_other_algorithms_are_one_line_errors(tmp_path, capsys):
    run = tmp_path / "run"
    prepare_run_dir(run, resolve("spread", "random", "smoke"), [0])
    assert diagnose.main([str(run)]) == 2
    assert capsys.readouterr().err.strip() == (
        "diagnose: error: diagnose reads pdgn, pdgn-r, pdqn or dqn runs, not 'random'"
    )
