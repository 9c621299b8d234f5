"""runner.py's bookkeeping: which losses an algorithm writes."""

import pytest

from pdgn_jax.config import resolve
from pdgn_jax.runner import applicable_losses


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
