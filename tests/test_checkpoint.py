"""What a run leaves behind for a single-agent env: checkpoints of states holding arrays with no
elements (a single-agent env's neighbour slots, i32[B, 1, 0]; orbax refuses to save those, so
they are stored as one placeholder element and rebuilt from the template on restore), and the
summary's success rate (Goal's P(goal))."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.errors import UserError
from pdgn_jax.learner.replay import Transition, init_buffer


@struct.dataclass
class Holder:
    neighbors: jnp.ndarray
    weights: jnp.ndarray
    mask: jnp.ndarray


def test_zero_size_leaves_survive_save_and_restore(tmp_path):
    state = Holder(
        neighbors=jnp.zeros((4, 1, 0), jnp.int32),
        weights=jnp.arange(6.0).reshape(2, 3),
        mask=jnp.zeros((4, 1, 0), bool),
    )
    ckpt = Checkpoints(tmp_path, 2)
    ckpt.save(5, state)
    like = Holder(
        neighbors=jnp.ones((4, 1, 0), jnp.int32),
        weights=jnp.zeros((2, 3)),
        mask=jnp.ones((4, 1, 0), bool),
    )
    got = ckpt.restore(like)
    assert got.neighbors.shape == (4, 1, 0) and got.neighbors.dtype == jnp.int32
    assert got.mask.shape == (4, 1, 0) and got.mask.dtype == bool
    np.testing.assert_array_equal(got.weights, state.weights)
    ckpt.close()


@struct.dataclass
class ReplayBefore:
    """The replay's layout before it kept each observation once: every field in every slot."""

    data: Transition
    position: jnp.ndarray
    size: jnp.ndarray


@struct.dataclass
class Seeds:
    agent: dict
    buffer: object


@struct.dataclass
class State:
    seeds: Seeds
    episode: jnp.ndarray


def test_a_checkpoint_of_the_replay_before_frames_is_refused_in_one_line(tmp_path):
    """Checkpoints hold the replay: one written with the layout before the frame ring does not
    restore into today's state; it is refused like any checkpoint of another config. Its agents
    (all that `pdgn render` reads) still restore."""
    example = Transition(
        obs=jnp.zeros((2, 3)),
        action=jnp.zeros((2,), jnp.int32),
        kind=jnp.zeros((2,), jnp.int32),
        param=jnp.zeros((2, 2)),
        neighbors=jnp.zeros((2, 1), jnp.int32),
        neighbor_mask=jnp.zeros((2, 1), bool),
        reward=jnp.zeros((2,)),
        next_obs=jnp.zeros((2, 3)),
        terminal=jnp.zeros((), bool),
    )
    zero, agent = jnp.zeros((), jnp.int32), {"w": jnp.arange(3.0)}
    data = jax.tree.map(lambda x: jnp.zeros((4, *x.shape), x.dtype), example)
    before = ReplayBefore(data=data, position=zero, size=zero)
    ckpt = Checkpoints(tmp_path, 2)
    ckpt.save(3, State(seeds=Seeds(agent=agent, buffer=before), episode=zero + 3))
    like = State(
        seeds=Seeds(agent={"w": jnp.zeros(3)}, buffer=init_buffer(example, 4)), episode=zero
    )
    with pytest.raises(UserError, match="does not match this run's config") as error:
        ckpt.restore(like)
    assert "\n" not in str(error.value)
    agents, episode = ckpt.restore_agents(like)
    np.testing.assert_array_equal(agents["w"], agent["w"])
    assert episode == 3
    ckpt.close()


def test_the_summary_restates_the_last_success_rate_where_the_env_reports_one(tmp_path):
    """summary.json's final_test_success: the last evaluation's test_success per seed (Goal's
    P(goal)); absent for envs that report none."""
    import json

    from pdgn_jax.config import resolve
    from pdgn_jax.driver.rundir import summarise

    def rows(success):
        return [
            {
                "episode": e,
                "seed": s,
                "test_reward": None if e < 2 else 1.0 * s + e,
                "test_success": None if e < 2 else success(s, e),
            }
            for e in range(4)
            for s in (0, 1)
        ]

    for name, success, want in (
        ("goal", lambda s, e: 0.25 * s + 0.1 * e, [0.3, 0.55]),
        ("spread", lambda s, e: None, None),
    ):
        run = tmp_path / name
        run.mkdir()
        lines = "".join(json.dumps(r) + "\n" for r in rows(success))
        (run / "metrics.jsonl").write_text(lines)
        summary = summarise(run, resolve(name, "pdgn", "smoke"), [0, 1], "finished")
        assert summary["final_test_reward"] == [3.0, 4.0]
        if want is None:
            assert "final_test_success" not in summary
        else:
            assert summary["final_test_success"] == pytest.approx(want)
