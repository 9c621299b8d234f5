"""The trainer's "step" update schedule (one gradient step per env step past the replay threshold,
episodes that end at their true end), test_success, final_eval_episodes, and the "episode"
schedule's numbers unchanged by them."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bester_helpers import Countdown, bester_config
from pins import assert_close_to_recorded

from pdgn_jax.config import resolve
from pdgn_jax.driver.chunk_metrics import first_failure
from pdgn_jax.learner.trainer import Trainer

KEY = jax.random.PRNGKey(0)


def run(config, env, seeds=(0, 1)):
    trainer = Trainer(config, env)
    state, metrics = trainer.train_chunk(trainer.init(list(seeds)), config.episodes)
    return trainer, jax.device_get(state), jax.device_get(metrics)


@pytest.fixture(scope="module")
def mapped():
    return run(bester_config(reward_scale=0.5), Countdown())


def test_one_gradient_step_per_env_step_past_the_threshold_and_none_before(mapped):
    trainer, state, metrics = mapped
    lengths = metrics["train_reward"]  # every step pays 1: an episode's reward is its length
    # episodes end at their true end (L ≤ longest = 4), not after max_steps = 6 steps ...
    assert set(np.unique(lengths)) <= {1.0, 2.0, 3.0, 4.0} and len(np.unique(lengths)) > 1
    # ... and each step of theirs, and no other, is one transition in the replay
    np.testing.assert_array_equal(state.seeds.buffer.size, lengths.sum(axis=0))
    terminals = state.seeds.buffer.data.terminal.sum(axis=1)
    np.testing.assert_array_equal(terminals, trainer.config.episodes)
    # the replay learns from reward × reward_scale; the logged reward is the env's (1 per step)
    filled = np.arange(trainer.buffer_capacity)[None, :] < state.seeds.buffer.size[:, None]
    np.testing.assert_array_equal(state.seeds.buffer.data.reward[..., 0][filled], 0.5)
    # the replay holds `collected` after each episode; updates from the threshold-th transition
    threshold = max(trainer.config.warmup_transitions, trainer.config.batch_size)
    collected = np.cumsum(lengths, axis=0)
    before = np.concatenate([np.zeros((1, 2)), collected[:-1]])
    expected = np.maximum(collected - np.maximum(before, threshold - 1), 0)
    np.testing.assert_array_equal(metrics["gradient_steps"], expected)
    np.testing.assert_array_equal(state.seeds.agent.steps, expected.sum(axis=0))
    assert (expected.sum(axis=0) > 0).all() and (expected[0] == 0).all()
    # losses: a mean where the episode had gradient steps, NaN (no row value) where none
    np.testing.assert_array_equal(np.isfinite(metrics["critic_loss"]), expected > 0)
    np.testing.assert_array_equal(np.isfinite(metrics["actor_loss"]), expected > 0)
    assert np.isnan(metrics["trr_loss"]).all()
    assert np.all(state.seeds.agent.noise != 0)  # OU noise carried through the loop


def with_noise(state, value: float):
    """`state` with every agent's OU process at `value`."""
    agent = state.seeds.agent
    return state.replace(
        seeds=state.seeds.replace(agent=agent.replace(noise=jnp.full_like(agent.noise, value)))
    )


def test_each_step_schedule_episode_starts_from_the_noise_the_last_one_ended_with(mapped):
    """Bester's OU process is carried across episodes (docs/design.md), not reset at each one.
    With σ = 0 and θ = 1/4 an exploring step maps X to 3/4·X, so from X = 1 the noise after 8
    episodes is (3/4)^(their steps): a reset would leave 0, dropping an episode's noise
    (3/4)^(the later episodes' steps). The same program as `mapped` (traced θ, σ)."""
    trainer = mapped[0]
    lane = dataclasses.replace(trainer.config, ou_theta=0.25, ou_sigma=0.0)
    state = with_noise(trainer.init([0, 1], [lane, lane]), 1.0)
    state, metrics = trainer.train_chunk(state, trainer.config.episodes)
    steps = np.asarray(metrics["train_reward"]).sum(axis=0)  # a step pays 1: the episode's length
    noise = np.asarray(state.seeds.agent.noise)  # f[seeds, agents, P]
    expected = np.broadcast_to(0.75 ** steps[:, None, None], noise.shape)
    np.testing.assert_allclose(noise, expected, rtol=1e-6)


def test_each_episode_schedule_episode_starts_from_the_noise_the_last_one_ended_with():
    """The same across `Trainer.episode`'s rollouts: a rollout scans max_steps exploring steps."""
    config = bester_config(
        "bester-pdqn", update_schedule="episode", episodes=3, chunk_episodes=3, ou_theta=0.25
    )
    config = dataclasses.replace(config, ou_sigma=0.0)
    trainer = Trainer(config, Countdown())
    state, _ = trainer.train_chunk(with_noise(trainer.init([0]), 1.0), 3)
    expected = 0.75 ** (3 * Countdown().max_steps)
    np.testing.assert_allclose(state.seeds.agent.noise, expected, rtol=1e-6)


def test_the_step_schedule_takes_no_gradient_step_in_the_warmup_episodes():
    """warmup_episodes = 2: episodes 0-1 only collect (their transitions fill the replay), then
    one gradient step per env step once the replay holds the threshold."""
    trainer, state, metrics = run(bester_config(warmup_episodes=2), Countdown())
    lengths = np.asarray(metrics["train_reward"])
    np.testing.assert_array_equal(state.seeds.buffer.size, lengths.sum(axis=0))
    threshold = max(trainer.config.warmup_transitions, trainer.config.batch_size)
    collected = np.cumsum(lengths, axis=0)
    # without the warm-up, a seed's replay was past the threshold within episodes 0-1 already
    assert (collected[1] >= threshold).any()
    before = np.concatenate([np.zeros((1, 2)), collected[:-1]])
    expected = np.maximum(collected - np.maximum(before, threshold - 1), 0)
    expected[:2] = 0
    np.testing.assert_array_equal(metrics["gradient_steps"], expected)
    np.testing.assert_array_equal(state.seeds.agent.steps, expected.sum(axis=0))
    ready = before >= threshold - 1  # the episode starts with the replay past the threshold
    ready[:2] = False
    assert ready.any() and (expected[ready] == lengths[ready]).all()  # then one per step
    assert (
        np.isnan(metrics["critic_loss"][:2]).all() and np.isfinite(metrics["critic_loss"][2:]).all()
    )


def test_the_episode_schedule_stores_scaled_rewards_logs_the_envs_and_carries_the_noise():
    trainer = Trainer(bester_config("bester-pdqn", reward_scale=0.02), Countdown())
    agent = trainer.agent.init(KEY)
    out = jax.jit(lambda a, k: trainer._rollout(a, k, 1.0, False))(agent, KEY)
    np.testing.assert_allclose(out["traj"].reward, 0.02)
    assert out["reward"] == out["valid"].sum() and 1 <= out["reward"] <= 4  # L steps of 1 each
    # the OU process moved through the scan's steps and comes back for the next episode
    assert np.all(np.asarray(out["agent"].noise) != 0) and np.all(np.asarray(agent.noise) == 0)


@pytest.mark.slow  # a second compile of the whole schedule (default suite time)
def test_seed_axis_map_and_vmap_give_the_same_numbers(mapped):
    trainer, state, metrics = mapped
    vmapped = dataclasses.replace(trainer.config, seed_axis="vmap")
    _, state_v, metrics_v = run(vmapped, Countdown())
    for key in metrics:
        np.testing.assert_allclose(metrics_v[key], metrics[key], rtol=1e-5, atol=1e-6)
    for a, b in zip(jax.tree.leaves(state_v.seeds.agent), jax.tree.leaves(state.seeds.agent)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "success, expected",
    [
        ("end", 1.0),  # on every episode's terminating step
        ("after", 0.0),  # flagged after the termination: not part of the episode
    ],
)
def test_success_is_the_fraction_of_greedy_episodes_that_succeed(success, expected):
    """The "episode" schedule's scan (the "step" schedule's loop: the next test; an env without
    the key, NaN: the last test)."""
    config = bester_config("random", update_schedule="episode", episodes=4, chunk_episodes=4)
    _, _, metrics = run(config, Countdown(success=success), seeds=(0,))
    assert metrics["test_success"][3] == expected  # the one evaluation: after the last episode
    assert np.isnan(metrics["test_success"][:3]).all()  # no evaluation there


def test_the_last_evaluation_runs_final_eval_episodes():
    """Success only in 1-step episodes (L = 1, probability 1/4): a mean over 1 episode is 0 or 1,
    over the final 7 a multiple of 1/7, here strictly between ("step" schedule: while loops)."""
    config = bester_config("random", episodes=12, chunk_episodes=12, eval_every=1, eval_episodes=1)
    config = dataclasses.replace(config, final_eval_episodes=7)
    _, _, metrics = run(config, Countdown(success="short", longest=4), seeds=(3,))
    success = metrics["test_success"][:, 0]
    assert set(success[:-1]) <= {0.0, 1.0} and set(success[:-1]) == {0.0, 1.0}
    assert 0.0 < success[-1] < 1.0
    np.testing.assert_allclose(success[-1] * 7, np.round(success[-1] * 7), atol=1e-5)


# metrics of `resolve("spread", "pdgn", "smoke")`, seeds [0, 1], two chunks of 3 episodes, at
# commit 906ebd3 (before the step schedule, test_success and reward_scale existed). The same
# program as tests/test_trainer.py's, so in one pytest run it is compiled once for both.
BASE_PDGN = {
    "train_reward": [
        [-28.625574111938477, -26.088132858276367],
        [-30.2410831451416, -35.97867965698242],
        [-24.113887786865234, -24.997312545776367],
        [-21.2446346282959, -32.12683868408203],
        [-18.12013053894043, -22.38724136352539],
        [-24.834867477416992, -32.875450134277344],
    ],
    "test_reward": [
        [np.nan, np.nan],
        [np.nan, np.nan],
        [-29.319866180419922, -40.334712982177734],
        [np.nan, np.nan],
        [np.nan, np.nan],
        [-35.55373764038086, -26.719566345214844],
    ],
    "critic_loss": [
        [np.nan, np.nan],
        [np.nan, np.nan],
        [0.7945756912231445, 0.9081222414970398],
        [0.6048149466514587, 0.7652658224105835],
        [0.45617735385894775, 0.49475663900375366],
        [0.2634298801422119, 0.4302523136138916],
    ],
    "actor_loss": [
        [np.nan, np.nan],
        [np.nan, np.nan],
        [0.8505176305770874, -0.8628749847412109],
        [0.857930064201355, -0.3305285573005676],
        [1.308443546295166, 0.5465480089187622],
        [0.9244018793106079, 1.2854056358337402],
    ],
    "trr_loss": [
        [np.nan, np.nan],
        [np.nan, np.nan],
        [5.0323684263275936e-05, 0.00021231181744951755],
        [0.0003280608798377216, 0.00016262209101114422],
        [0.0003074817359447479, 0.00013022861094214022],
        [0.0004006005765404552, 2.929801121354103e-05],
    ],
}


def train_base(lane=None) -> dict:
    """BASE_PDGN's run again (its lanes with `lane`'s traced settings, if given: the same
    compiled program) -> {metric: f32[6, 2]}."""
    trainer = Trainer(resolve("spread", "pdgn", "smoke"))
    state = trainer.init([0, 1], None if lane is None else [lane, lane])
    state, first = trainer.train_chunk(state, 3)
    _, second = trainer.train_chunk(state, 3)
    assert np.isnan(np.asarray(second["test_success"])).all()  # spread has no success key
    return {k: np.concatenate([np.asarray(first[k]), np.asarray(second[k])]) for k in first}


def test_episode_schedule_numbers_are_those_recorded_before_the_step_schedule():
    """Recorded on an x86 CPU with AVX-512 (jax 0.10.2): equal there bit for bit, on another
    instruction set within tests/pins.py's tolerance (bitwise claims are checked within one
    machine: tests/test_trainer.py's two runs, tests/test_devices.py's layouts)."""
    got = train_base()
    for key, expected in BASE_PDGN.items():
        assert_close_to_recorded(got[key], expected, key)


@pytest.mark.parametrize("change", [{"lr_critic": 1.001e-2}, {"gamma": 0.9001}])
def test_a_small_real_change_fails_the_pin(change):
    """The pin's tolerance is no blanket: a 0.1 % larger critic step size, or γ 0.01 % larger,
    moves the recorded numbers past it (traced settings: the same program, no compile)."""
    lane = dataclasses.replace(resolve("spread", "pdgn", "smoke"), **change)
    got = train_base(lane)
    failed = []
    for key, expected in BASE_PDGN.items():
        try:
            assert_close_to_recorded(got[key], expected, key)
        except AssertionError:
            failed.append(key)
    assert {"critic_loss", "actor_loss"} <= set(failed), failed


def test_the_runner_takes_nan_losses_of_episodes_without_gradient_steps_for_no_loss():
    config = bester_config()
    nan = np.full((2, 1), np.nan, np.float32)
    metrics = {"train_reward": np.ones((2, 1)), "test_reward": nan, "critic_loss": nan}
    quiet = {**metrics, "gradient_steps": np.zeros((2, 1), np.float32)}
    assert first_failure(quiet, 0, [5], ("critic_loss",), config) is None
    stepped = {**metrics, "gradient_steps": np.array([[0.0], [3.0]], np.float32)}
    assert first_failure(stepped, 0, [5], ("critic_loss",), config) == (1, 5, "critic_loss")
