"""benchmarks/engagement_paper.py: the projection is the paper schedule's arithmetic over the
measured seconds, and XLA's FLOP counts are positive and grow with what they count."""

import dataclasses
import sys
from pathlib import Path

import pytest

from pdgn_jax.config import resolve
from pdgn_jax.learner.trainer import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as the script runs
import engagement_paper as ep  # noqa: E402

FAST = {"xla_backend_optimization_level": 0}  # same count, about half the compile


@pytest.fixture(scope="module")
def paper():
    return resolve("engagement", "pdgn", "paper")


def tiny(env: dict | None = None, **overrides) -> Trainer:
    """The engagement smoke preset with one relation kernel, no hidden layers and no gradient
    clipping: a P-DGN update that compiles in about a second."""
    small = {
        "n_conv": 1,
        "encoder_hidden": [],
        "policy_hidden": [],
        "critic_hidden": [],
        "max_grad_norm": 0.0,
    }
    return Trainer(resolve("engagement", "pdgn", "smoke", {**small, **overrides}, env))


def test_the_paper_schedule_has_360_evaluations_and_17_750_learning_episodes(paper):
    assert ep.evaluations(paper) == 360 and ep.eval_episodes(paper) == 360 * 4
    assert ep.learning_episodes(paper) == 17_750
    assert ep.evaluations(dataclasses.replace(paper, episodes=18_001)) == 361  # the last one too
    longer = dataclasses.replace(paper, final_eval_episodes=100)
    assert ep.eval_episodes(longer) == 359 * 4 + 100


def test_projection_is_seconds_per_episode_times_episodes_times_runs(paper):
    one = ep.Timings(compile_s=30.0, warmup_s=1.0, learn_s=36.0, eval_s=2.0)
    many = ep.Timings(compile_s=40.0, warmup_s=3.0, learn_s=170.0, eval_s=5.0)
    p = ep.projections(paper, one, many, seeds=5)
    single = 30 + 250 * 1.0 + 17_750 * 36.0 + 360 * 2.0
    assert p["one run"] == pytest.approx(single)
    assert p["separate"] == pytest.approx(5 * single)  # each run compiles its own program
    assert p["one program"] == pytest.approx(40 + 250 * 3.0 + 17_750 * 170.0 + 360 * 5.0)
    # a final evaluation of 100 episodes costs 25 evaluations of 4
    longer = dataclasses.replace(paper, final_eval_episodes=100)
    assert ep.run_seconds(longer, one) == pytest.approx(single + 24 * 2.0)


def test_run_flops_and_the_gpu_bound_are_the_schedule_times_the_counts(paper):
    total = ep.run_flops(paper, update=2.0, collect=3.0, greedy=5.0)
    assert total == 17_750 * 5 * 2.0 + 18_000 * 3.0 + 1_440 * 5.0
    assert ep.gpu_seconds(1e15, 0.1, peak=50e12) == pytest.approx(200.0)
    assert ep.gpu_seconds(1e15, 0.3) < ep.gpu_seconds(1e15, 0.1)


def test_update_flops_are_positive_and_scale_with_the_batch():
    small, large = (ep.update_flops(tiny(batch_size=b), FAST) for b in (4, 8))
    assert small > 0
    # the networks' work doubles; Adam's per-parameter work does not grow with the batch
    assert 1.8 < large / small < 2.0


@pytest.mark.slow
def test_a_collection_episode_counts_every_step():
    """XLA counts a scan's body once: the episode is counted step by step, so doubling the
    episode length adds max_steps more steps, and the reset stays counted once."""
    short, long = (
        ep.collection_flops(tiny({"max_steps": t}), greedy=False, options=FAST) for t in (20, 40)
    )
    assert min(short.values()) > 0
    step = short["act"] + short["env"]
    assert long["episode"] - short["episode"] == pytest.approx(20 * step)
    assert short["episode"] == pytest.approx(short["reset"] + 20 * step)
