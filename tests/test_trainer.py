"""The compiled loop: determinism, seed independence, resume, and learning a known optimum."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.config import resolve
from pdgn_jax.runner import read_rows, run_training
from pdgn_jax.trainer import Trainer, make_train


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
    # the chunk really trained: past warm-up there are losses
    assert np.isfinite(a2["critic_loss"]).all() and np.isnan(a1["critic_loss"][:2]).all()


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
    from pdgn_jax.checkpoint import Checkpoints

    like = Trainer(smoke).init([0, 1])
    a = Checkpoints(tmp_path / "full", 3).restore(like)
    b = Checkpoints(part_dir, 3).restore(like)
    for x, y in zip(leaves(a), leaves(b)):
        np.testing.assert_array_equal(x, y)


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
    [("pdgn", False, 0.9, 0.3), ("pdqn", False, 0.9, 0.3), ("pdgn", True, 0.98, 0.1)],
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
