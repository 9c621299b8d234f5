"""Checkpoints of states that hold arrays with no elements (a single-agent env's neighbour
slots, i32[B, 1, 0]): orbax refuses to save those, so they are stored as one placeholder
element and rebuilt from the template on restore."""

import jax.numpy as jnp
import numpy as np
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
