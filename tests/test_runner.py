"""runner.py's bookkeeping: which losses an algorithm writes; the progress bar's text."""

import numpy as np
import pytest

from pdgn_jax.config import resolve
from pdgn_jax.driver.chunk_metrics import applicable_losses, bar_text


@pytest.mark.parametrize(
    "algo, losses",
    [
        ("pdgn", ("critic_loss", "actor_loss", "trr_loss")),
        ("pdgn-r", ("critic_loss", "actor_loss")),  # λ = 0: no TRR term to log
        ("pdqn", ("critic_loss", "actor_loss")),
        ("dqn", ("critic_loss",)),
        ("random", ()),
    ],
)
def test_applicable_losses(algo, losses):
    assert applicable_losses(resolve("spread", algo, "smoke")) == losses


def test_pdgn_with_lambda_zero_has_no_trr_loss():
    config = resolve("spread", "pdgn", "smoke", {"trr_lambda": 0.0})
    assert "trr_loss" not in applicable_losses(config)


def test_the_bar_marks_an_evaluation_before_any_gradient_step_untrained():
    """During warm-up the bar's test reward is the initial policy's (spread: ~-40, below random's
    -28.5): it says so, until the first gradient step."""
    nan = np.nan
    metrics = {
        "train_reward": np.array([[-30.0], [-31.0], [-29.0]]),
        "test_reward": np.array([[nan], [-40.0], [nan]]),
        "epsilon": np.array([[1.0], [0.99], [0.98]]),
        "gradient_steps": np.array([[0.0], [0.0], [5.0]]),
    }
    assert "test -40.00 (untrained)," in bar_text(metrics, 1.0, learned_before=False)
    assert "test -40.00," in bar_text(metrics, 1.0, learned_before=True)
    stepped = {**metrics, "gradient_steps": np.array([[0.0], [5.0], [5.0]])}
    assert "test -40.00," in bar_text(stepped, 1.0, learned_before=False)
    none = {**metrics, "test_reward": np.full((3, 1), nan)}
    assert "test -," in bar_text(none, 1.0, learned_before=False)
