"""A fixed-capacity ring buffer of transitions: a pytree in the scan carry, one per seed.

A transition holds all N agents of one env step: (O, A, X, C, R, O′) of Algorithm 1 plus the
terminal flag. One graph C_t is stored per transition and reused for o′ in the TD target and in TRR
(the topological stability constraint, §3.3).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Transition:
    obs: jax.Array  # f[N, obs_dim]   o_t
    action: jax.Array  # i32[N]       the algorithm's discrete choice (the kind; DQN: action id)
    kind: jax.Array  # i32[N]         the executed kind
    param: jax.Array  # f[N, K]       the executed parameters of every kind (X)
    neighbors: jax.Array  # i32[N, Kn] C_t, the graph of o_t
    neighbor_mask: jax.Array  # bool[N, Kn]
    reward: jax.Array  # f[N]
    next_obs: jax.Array  # f[N, obs_dim]  o_{t+1}, before any reset
    terminal: jax.Array  # bool        a true termination (no bootstrap); time limits are not


@struct.dataclass
class ReplayBuffer:
    data: Transition  # every leaf has a leading [capacity] axis
    position: jax.Array  # i32, next slot to write
    size: jax.Array  # i32, filled slots (≤ capacity)

    @property
    def capacity(self) -> int:
        return self.data.reward.shape[0]

    def nbytes(self) -> int:
        return sum(x.nbytes for x in jax.tree.leaves(self.data))


def init_buffer(example: Transition, capacity: int) -> ReplayBuffer:
    """An empty buffer shaped like `example` (one unbatched transition)."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity, *x.shape), x.dtype), example)
    return ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def buffer_bytes(example: Transition, capacity: int) -> int:
    """Memory of a buffer of `capacity` transitions shaped like `example`, without allocating."""
    return capacity * sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(example))


def add(buffer: ReplayBuffer, batch: Transition, valid: jax.Array) -> ReplayBuffer:
    """Append the transitions of `batch` (leading axis T) whose `valid` bool[T] is set, in order,
    wrapping around; invalid ones (steps after an episode terminated) are dropped."""
    cap = buffer.capacity
    valid = valid.astype(jnp.int32)
    # int32 counters also under x64, where sums of int32 default to int64
    offset = jnp.cumsum(valid, dtype=jnp.int32) - valid  # rank of each valid step among the valid
    slots = (buffer.position + offset) % cap
    slots = jnp.where(valid > 0, slots, cap)  # out of range -> dropped by mode="drop"
    count = jnp.sum(valid, dtype=jnp.int32)
    # More valid steps than slots: keep only the last `cap` so the newest data wins.
    slots = jnp.where(offset >= count - cap, slots, cap)
    data = jax.tree.map(lambda d, x: d.at[slots].set(x, mode="drop"), buffer.data, batch)
    return ReplayBuffer(
        data=data,
        position=(buffer.position + count) % cap,
        size=jnp.minimum(buffer.size + count, cap),
    )


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Transition:
    """`batch_size` transitions uniformly with replacement from the filled slots (O(batch))."""
    index = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[index], buffer.data)
