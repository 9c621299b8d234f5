"""The compiled loop: determinism, seed independence, resume, and learning a known optimum."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from engagement_helpers import MISSION

from pdgn_jax.config import resolve
from pdgn_jax.driver.runner import read_rows, run_training
from pdgn_jax.learner.replay import add, init_buffer
from pdgn_jax.learner.trainer import Trainer, make_train


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.fixture(scope="module")
def smoke():
    return resolve("spread", "pdgn", "smoke")


def test_same_config_and_seed_give_bitwise_identical_metrics(smoke):
    runs = []
    for _ in range(2):
        trainer = Trainer(smoke)  # equal configs share one compiled chunk
        state = trainer.init([0, 1])
        state, m1 = trainer.train_chunk(state, 3)
        state, m2 = trainer.train_chunk(state, 3)
        runs.append((jax.device_get(m1), jax.device_get(m2), leaves(state.seeds.agent)))
    (a1, a2, pa), (b1, b2, pb) = runs
    for key in a1:
        np.testing.assert_array_equal(a1[key], b1[key])
        np.testing.assert_array_equal(a2[key], b2[key])
    for x, y in zip(pa, pb):
        np.testing.assert_array_equal(x, y)
    # the chunk really trained: past warm-up there are losses, P-DGN's TRR among them
    assert np.isfinite(a2["critic_loss"]).all() and np.isnan(a1["critic_loss"][:2]).all()
    assert np.isfinite(a2["trr_loss"]).all()


def test_seeds_in_one_program_are_independent(smoke):
    trainer = Trainer(smoke)
    state = trainer.init([0, 1])
    kernels = [x for x in jax.tree.leaves(state.seeds.agent.actor) if x.ndim == 3]
    assert kernels and all(not np.array_equal(k[0], k[1]) for k in kernels)
    state, metrics = trainer.train_chunk(state, 3)
    rewards = np.asarray(metrics["train_reward"])
    assert not np.array_equal(rewards[:, 0], rewards[:, 1])  # other envs and exploration
    # a seed's numbers do not depend on which other seeds share the program
    _, other = trainer.train_chunk(trainer.init([1, 2]), 3)
    np.testing.assert_allclose(other["train_reward"][:, 0], rewards[:, 1], rtol=1e-5)
    assert not np.array_equal(other["train_reward"][:, 1], rewards[:, 1])


def test_resumed_run_ends_exactly_like_an_uninterrupted_one(smoke, tmp_path):
    full = run_training(smoke, [0, 1], tmp_path / "full", progress=False, log=lambda *_: None)
    part_dir = tmp_path / "part"
    part = run_training(smoke, [0, 1], part_dir, progress=False, log=lambda *_: None, max_chunks=1)
    assert part["status"] == "interrupted" and part["episodes_done"] == smoke.chunk_episodes
    resumed = run_training(
        smoke, [0, 1], part_dir, resume=True, progress=False, log=lambda *_: None
    )
    assert resumed["status"] == "finished" and full["status"] == "finished"
    assert read_rows(tmp_path / "full" / "metrics.jsonl") == read_rows(part_dir / "metrics.jsonl")
    assert resumed["final_test_reward"] == full["final_test_reward"]
    # and the parameters: restore both final checkpoints and compare every leaf
    from pdgn_jax.driver.checkpoint import Checkpoints

    like = Trainer(smoke).init([0, 1])
    a = Checkpoints(tmp_path / "full", 3).restore(like)
    b = Checkpoints(part_dir, 3).restore(like)
    for x, y in zip(leaves(a), leaves(b)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow  # ~15 s: a second compile of the whole schedule (default suite budget)
def test_make_train_is_one_pure_function_of_a_key(smoke):
    train = make_train(Trainer(smoke).env, smoke)
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    _, metrics = jax.jit(jax.vmap(train))(keys)
    assert metrics["train_reward"].shape == (2, smoke.episodes)
    # the same schedule as the chunked trainer for seeds 0 and 1
    trainer = Trainer(smoke)
    state, first = trainer.train_chunk(trainer.init([0, 1]), 3)
    _, second = trainer.train_chunk(state, 3)
    chunked = np.concatenate([first["train_reward"], second["train_reward"]]).T
    np.testing.assert_allclose(metrics["train_reward"], chunked, rtol=1e-5)


def greedy_actions(trainer, state, seeds, draws=5):
    """Greedy actions f[seeds·draws, N] on fresh probe observations."""
    kinds, params = [], []
    for s in range(seeds):
        agent = jax.tree.map(lambda x, s=s: x[s], state.seeds.agent)
        for k in range(draws):
            obs, env_state = trainer.env.reset(jax.random.PRNGKey(100 + k))
            nb, mask = trainer.env.graph(env_state)
            action, _ = trainer.agent.act(
                agent, obs, nb, mask, env_state, jax.random.PRNGKey(0), 0.0, True
            )
            kinds.append(np.asarray(action.kind))
            params.append(np.asarray(action.param))
    return np.stack(kinds), np.stack(params)


@pytest.mark.parametrize(
    "algo, multipass, min_reward, max_mean_error",
    [
        # ~30 s each, so all in the slow suite (the default suite's 10-minute budget), with the
        # other learning checks (test_probe_bootstrap.py, test_agents_bester.py)
        pytest.param("pdgn", False, 0.9, 0.3, marks=pytest.mark.slow),
        pytest.param("pdqn", False, 0.9, 0.3, marks=pytest.mark.slow),
        pytest.param("pdgn", True, 0.98, 0.1, marks=pytest.mark.slow),
    ],
)
def test_learns_the_probe_optimum(algo, multipass, min_reward, max_mean_error):
    """The probe's best action is kind 1 with parameter 0.5 (reward 1.0; the next best kind
    peaks at 0.5). After 600 episodes every agent of both seeds picks kind 1 greedily.

    Tolerances: P-DQN's single-pass critic (the paper's, our default) lets Q_1 depend on the
    parameters of the other kinds, which are noise in the data; its argmax over x_1 lands at
    0.3–0.5, so the parameter is only roughly right (test reward ≥ 0.9, mean |x − 0.5| ≤ 0.3).
    The MP-DQN critic removes that coupling and pins the parameter (≥ 0.98, ≤ 0.1)."""
    config = resolve("probe", algo, "quick", {"multipass": multipass})
    trainer = Trainer(config)
    state = trainer.init([0, 1])
    for _ in range(config.episodes // config.chunk_episodes):
        state, metrics = trainer.train_chunk(state, config.chunk_episodes)
    best_kind, best_param, best_reward = trainer.env.optimum
    assert np.all(np.asarray(metrics["test_reward"][-1]) >= min_reward * best_reward)
    kinds, params = greedy_actions(trainer, state, seeds=2)
    assert np.all(kinds == best_kind)
    assert np.mean(np.abs(params[..., best_kind] - best_param)) <= max_mean_error


# ~15-30 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_trains_under_x64_with_a_float64_replay():
    """With jax_enable_x64 on, training runs and the replay holds the env's float64 observations
    and rewards as they were (no downcast to float32); the metrics stay float32 numbers.
    P-DGN-R has no TRR term (λ = 0): its trr_loss is NaN past warm-up too, never a 0.0 that
    reads as a loss (P-DGN's is finite: test_same_config_and_seed_give_bitwise_identical_metrics).
    One relation kernel keeps the compile short."""
    with jax.enable_x64(True):
        config = resolve("probe", "pdgn-r", "smoke", {"n_conv": 1})
        trainer = Trainer(config)
        state, metrics = trainer.train_chunk(trainer.init([0]), 3)
        data = state.seeds.buffer.data
        assert data.obs.dtype == data.reward.dtype == data.param.dtype == jnp.float64
        assert data.kind.dtype == data.action.dtype == jnp.int32
        obs = np.asarray(data.obs[0, : int(state.seeds.buffer.size[0])])
        assert np.any(obs != obs.astype(np.float32))  # float64 values, not upcast float32 ones
        metrics = jax.device_get(metrics)
        assert all(m.dtype == np.float32 for m in metrics.values())
        past_warmup = slice(config.warmup_episodes, None)
        assert np.isfinite(metrics["critic_loss"][past_warmup]).all()
        assert np.isfinite(metrics["actor_loss"][past_warmup]).all()
        assert np.isnan(metrics["trr_loss"]).all()  # P-DGN-R: no TRR term, before or after
        assert np.isfinite(metrics["test_reward"][-1]).all()
    assert jnp.zeros(()).dtype == jnp.float32  # x64 did not leak into later tests


# ~15-30 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_mission_rally_steps_are_not_stored_but_their_rewards_count():
    """During a rally the env drives the agents and ignores their actions: those steps are no
    transitions to learn from, so the replay never holds them (`Trainer.episode` adds the
    rollout's valid steps); the episode reward still counts their rewards."""
    trainer = Trainer(resolve("engagement", "random", "smoke", {}, MISSION))  # cheap to compile
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    rollout = jax.jit(lambda k: trainer.rollout(agent, k, 1.0, False, record=True))
    traj, valid, reward, extra = rollout(jax.random.PRNGKey(0))
    rally, alive = np.asarray(extra["info"]["rally"]), np.asarray(extra["alive"])
    rallied = int(np.sum(rally & alive))
    assert rallied >= 3 and alive.sum() > rallied  # the premise: a rally inside the episode
    np.testing.assert_array_equal(valid, alive & ~rally)
    buffer = add(init_buffer(trainer.example_transition(), 64), traj, valid)
    assert int(buffer.size) == alive.sum() - rallied
    stored = np.asarray(buffer.data.obs[: int(buffer.size)])
    np.testing.assert_array_equal(stored, np.asarray(traj.obs)[alive & ~rally])
    per_step = np.mean(np.asarray(traj.reward), axis=1)
    np.testing.assert_allclose(reward, per_step[alive].sum(), rtol=1e-5)
    assert not np.isclose(reward, per_step[alive & ~rally].sum())
