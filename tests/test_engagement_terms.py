"""benchmarks/engagement_terms.py: the per-term decomposition of an engagement episode adds up to
the trainer's episode reward, and its shares are shares of the same agent-steps. A diagnosis
tool's checks (70 s of compiles on 2 cores): `make test-slow` runs them, to keep `make test`
under 10 minutes."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdgn_jax.config import resolve
from pdgn_jax.learner.trainer import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as the script runs
import engagement_terms  # noqa: E402

pytestmark = pytest.mark.slow


def test_the_terms_add_up_to_the_episode_reward_and_the_shares_to_one():
    trainer = Trainer(resolve("engagement", "pdgn", "smoke"))
    agent = jax.jit(trainer.agent.init)(jax.random.PRNGKey(0))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(3))
    out = jax.device_get(jax.jit(lambda a, k: engagement_terms.play(trainer, a, k))(agent, keys))
    total = sum(out[t] for t in engagement_terms.TERMS)
    np.testing.assert_allclose(total, out["reward"], rtol=1e-5, atol=1e-4)
    kinds = sum(out[f"kind_{n}"] for n in trainer.env.kind_names)
    np.testing.assert_allclose(kinds, 1.0, rtol=1e-6)
    shots = sum(out[o] for o in engagement_terms.OUTCOMES)
    assert np.all(shots <= out["kind_fire"] + 1e-6)  # every outcome is a shot
    assert np.all((out["steps"] >= 1) & (out["steps"] <= trainer.env.config.max_steps))
    assert np.all((out["D"] > 0) & (out["in_range"] >= 0) & (out["in_range"] <= 1))


def test_the_scripted_controller_fires_exactly_where_it_could():
    trainer = Trainer(resolve("engagement", "os-scripted", "smoke"))
    agent = jax.jit(trainer.agent.init)(jax.random.PRNGKey(0))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(4))
    out = jax.device_get(jax.jit(lambda a, k: engagement_terms.play(trainer, a, k))(agent, keys))
    assert out["could"].sum() > 0  # else the test shows nothing
    fired = out["kind_fire"] > 0
    np.testing.assert_allclose(out["fire_if_could"][fired], 1.0)
    np.testing.assert_allclose(out["could_if_fire"][fired], 1.0)
    np.testing.assert_allclose(out["miss"] + out["fratricide"], 0.0)
    # every shot of the controller is a chance, so what its hits paid is its hit reward
    paid = out["pays_fired"] * out["kind_fire"] * out["steps"]  # per agent, as r_hit
    np.testing.assert_allclose(paid, out["r_hit"], rtol=1e-4, atol=1e-5)


def test_fire_where_could_fires_exactly_where_the_controller_would():
    plain = Trainer(resolve("engagement", "pdgn", "smoke"))
    agent = jax.jit(plain.agent.init)(jax.random.PRNGKey(0))
    trainer = engagement_terms.with_trigger(plain)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(4))
    out = jax.device_get(jax.jit(lambda a, k: engagement_terms.play(trainer, a, k))(agent, keys))
    assert out["could"].sum() > 0
    np.testing.assert_allclose(out["fire_if_could"][out["could"] > 0], 1.0)
