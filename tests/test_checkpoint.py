"""What a run leaves behind for a single-agent env: checkpoints of states holding arrays with no
elements (a single-agent env's neighbour slots, i32[B, 1, 0]; orbax refuses to save those, so
they are stored as one placeholder element and rebuilt from the template on restore), and the
summary's success rate (Goal's P(goal))."""

import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from pdgn_jax.checkpoint import Checkpoints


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


def test_the_summary_restates_the_last_success_rate_where_the_env_reports_one(tmp_path):
    """summary.json's final_test_success: the last evaluation's test_success per seed (Goal's
    P(goal)); absent for envs that report none."""
    import json

    from pdgn_jax.config import resolve
    from pdgn_jax.rundir import summarise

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
