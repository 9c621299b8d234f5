"""A fixed-capacity ring buffer of transitions: a pytree in the scan carry, one per seed.

A transition holds all N agents of one env step: (O, A, X, C, R, O′) of Algorithm 1 plus the
terminal flag. One graph C_t is stored per transition and reused for o′ in the TD target and in TRR
(the topological stability constraint, §3.3).

Observations are most of the bytes (engagement paper: o and o′ are 2.9 of 3.2 GiB per seed), and
a step's o′ is the next step's o. So they live in a ring of their own, of observation *frames*: a
transition keeps the frame of its o, and its o′ is the frame after it. A stored step whose o is
bitwise the last frame written (the o′ of the step stored just before it: the next step of the
same episode) shares that frame; any other (an episode's first step, the first step after a
mission rally) starts a *run* and writes two. `sample` and `data` rebuild, bit for bit, the
transitions that were added: sharing is decided on the bits themselves, so it is exact whatever
the caller adds.

The frames wrap around like the slots, oldest first. A run of k stored steps takes k + 1
frames, and `capacity` consecutive stored steps meet at most ⌈capacity/min_run⌉ + 1 runs of
min_run steps or more: a ring of capacity + ⌈capacity/min_run⌉ + 1 frames holds whatever the
slots hold. min_run = 1 holds any episodes (two frames per step, the bytes of storing o and o′
apart); a larger one holds runs of at least min_run steps, and shorter ones while they are rare
enough. Beyond that, `add` would overwrite frames that stored transitions still read: it sets
`overflowed` (which stays set; the runner then stops the run) rather than hand out a wrong o′.

Neighbour indices are stored in the narrowest integer type that holds an agent index.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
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


OBSERVATIONS = ("obs", "next_obs")  # kept in `frames`; the other fields slot by slot


@struct.dataclass
class NStepTransition(Transition):
    """A sampled transition whose TD target looks up to n steps ahead (`sample` with n_step > 1).

    From slot t on, the steps t, t+1, ..., t+m−1 (m ≤ n) are the stored steps that continue o_t's
    run of frames (each one's o is bitwise the o′ before it: the same episode), stopping after a
    terminal step and at the newest stored step. `reward` is Σ_{j<m} γ^j r_{t+j}, `terminal` is
    step t+m−1's, and the target bootstraps from o_{t+m} (that step's o′) with step t+m−1's graph,
    discounted by γ^m. `next_obs` stays o_{t+1}: TRR's G(o_{t+1}, C_t) is one step ahead.
    """

    bootstrap_obs: jax.Array  # f[N, obs_dim]  o_{t+m}
    bootstrap_neighbors: jax.Array  # i32[N, Kn]  C_{t+m−1}
    bootstrap_mask: jax.Array  # bool[N, Kn]
    discount: jax.Array  # f  γ^m


@struct.dataclass
class ReplayBuffer:
    frames: jax.Array  # f[F, N, obs_dim]: the observations, a ring of F frames
    # i32[capacity]: the count of each slot's o frame, modulo _period(F) (a multiple of F), so
    # its place is obs_frame % F; its o′ is the frame after it
    obs_frame: jax.Array
    slots: dict  # the other Transition fields, [capacity, ...] each; neighbors narrowed
    position: jax.Array  # i32, next slot to write
    size: jax.Array  # i32, filled slots (≤ capacity)
    written: jax.Array  # i32, frames written, modulo _period(F)
    overflowed: jax.Array  # bool: a frame that a stored transition reads was overwritten

    @property
    def capacity(self) -> int:
        return self.obs_frame.shape[-1]

    @property
    def num_frames(self) -> int:
        return self.frames.shape[-3]

    @property
    def data(self) -> Transition:
        """Every slot as `sample` reads it, with the buffer's leading axes (e.g. [seeds]); slots
        from `size` on hold no transition. A copy of the whole buffer: for tests and
        inspection, not for the training loop."""

        def read(buffer):
            return _transitions(buffer, jnp.arange(buffer.capacity))

        for _ in range(np.ndim(self.position)):
            read = jax.vmap(read)
        return read(self)

    def nbytes(self) -> int:
        return sum(x.nbytes for x in jax.tree.leaves(self))


def _period(num_frames: int) -> int:
    """The frame counter's modulus: a multiple of F (so count % F is the frame's place) with
    room below 2**31 for the counts one add advances it by."""
    return num_frames * (2**30 // num_frames)


def _index_dtype(num_agents: int):
    return next(t for t in (jnp.int8, jnp.int16, jnp.int32) if num_agents <= jnp.iinfo(t).max + 1)


def init_buffer(example: Transition, capacity: int, min_run: int = 1) -> ReplayBuffer:
    """An empty buffer shaped like `example` (one unbatched transition), its frame ring sized
    for runs of `min_run` stored steps (module docstring)."""
    num_frames = capacity + math.ceil(capacity / min_run) + 1
    if num_frames > 2**30:
        raise ValueError(f"a replay of {capacity} transitions needs more than 2**30 frames")
    slots = {
        k: jnp.zeros((capacity, *x.shape), x.dtype)
        for k, x in vars(example).items()
        if k not in OBSERVATIONS
    }
    slots["neighbors"] = slots["neighbors"].astype(_index_dtype(example.obs.shape[0]))
    zero = jnp.zeros((), jnp.int32)
    return ReplayBuffer(
        frames=jnp.zeros((num_frames, *example.obs.shape), example.obs.dtype),
        obs_frame=jnp.zeros((capacity,), jnp.int32),
        slots=slots,
        position=zero,
        size=zero,
        written=zero,
        overflowed=jnp.zeros((), bool),
    )


def buffer_bytes(example: Transition, capacity: int, min_run: int = 1) -> int:
    """Memory of `init_buffer(example, capacity, min_run)`, from its shapes (nothing allocated)."""
    shapes = jax.eval_shape(lambda: init_buffer(example, capacity, min_run))
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(shapes))


def _same_bits(a: jax.Array, b: jax.Array) -> jax.Array:
    """bool[T]: a[t] and b[t] hold the same bits (not ==: -0.0 is not 0.0, a NaN is itself)."""
    bits = jnp.dtype(f"uint{8 * a.dtype.itemsize}")
    a, b = jax.lax.bitcast_convert_type(a, bits), jax.lax.bitcast_convert_type(b, bits)
    return jnp.all((a == b).reshape(a.shape[0], -1), axis=1)


def add(buffer: ReplayBuffer, batch: Transition, valid: jax.Array) -> ReplayBuffer:
    """Append the transitions of `batch` (leading axis T) whose `valid` bool[T] is set, in order,
    wrapping around; invalid ones (steps after an episode terminated) are dropped."""
    cap, num_frames, period = buffer.capacity, buffer.num_frames, _period(buffer.num_frames)
    valid = valid.astype(jnp.int32)
    # int32 counters also under x64, where sums of int32 default to int64
    offset = jnp.cumsum(valid, dtype=jnp.int32) - valid  # rank of each valid step among the valid
    count = jnp.sum(valid, dtype=jnp.int32)
    # More valid steps than slots: keep only the last `cap` so the newest data wins.
    kept = (valid > 0) & (offset >= count - cap)
    slot = jnp.where(kept, (buffer.position + offset) % cap, cap)  # out of range -> dropped

    # FRAMES: a kept step continues a run when its o is bitwise the frame written before it,
    # the o′ of the kept step before it (or, for the first, the buffer's last frame)
    obs, next_obs = (getattr(batch, k).astype(buffer.frames.dtype) for k in OBSERVATIONS)
    steps = jnp.arange(valid.shape[0], dtype=jnp.int32)
    last_kept = jax.lax.cummax(jnp.where(kept, steps, -1))
    before = jnp.concatenate([jnp.full((1,), -1, jnp.int32), last_kept[:-1]])
    last_frame = buffer.frames[(buffer.written - 1) % num_frames]
    previous = jnp.where((before >= 0)[:, None, None], next_obs[jnp.maximum(before, 0)], last_frame)
    starts = kept & ~_same_bits(obs, previous)
    used = kept.astype(jnp.int32) + starts.astype(jnp.int32)  # frames each step writes
    next_frame = (buffer.written + jnp.cumsum(used, dtype=jnp.int32) - 1) % period
    obs_frame = (next_frame - 1) % period
    frames = buffer.frames.at[jnp.where(starts, obs_frame % num_frames, num_frames)].set(
        obs, mode="drop"
    )
    frames = frames.at[jnp.where(kept, next_frame % num_frames, num_frames)].set(
        next_obs, mode="drop"
    )

    written = (buffer.written + jnp.sum(used, dtype=jnp.int32)) % period
    position = (buffer.position + count) % cap
    size = jnp.minimum(buffer.size + count, cap)
    stamps = buffer.obs_frame.at[slot].set(obs_frame, mode="drop")
    # the stored transitions read the frames from the oldest one's o on: all must still be there
    oldest = jnp.where(size == cap, position, 0)
    overflowed = buffer.overflowed | ((written - stamps[oldest]) % period > num_frames)
    return ReplayBuffer(
        frames=frames,
        obs_frame=stamps,
        slots={
            k: d.at[slot].set(getattr(batch, k).astype(d.dtype), mode="drop")
            for k, d in buffer.slots.items()
        },
        position=position,
        size=size,
        written=written,
        overflowed=overflowed,
    )


def _transitions(buffer: ReplayBuffer, index: jax.Array) -> Transition:
    at = buffer.obs_frame[index] % buffer.num_frames
    slots = {k: v[index] for k, v in buffer.slots.items()}
    slots["neighbors"] = slots["neighbors"].astype(jnp.int32)
    return Transition(
        obs=buffer.frames[at], next_obs=buffer.frames[(at + 1) % buffer.num_frames], **slots
    )


def n_step_transitions(buffer: ReplayBuffer, index: jax.Array, n: int, gamma) -> NStepTransition:
    """The slots `index` i32[B] with their n-step returns and bootstrap points (NStepTransition).

    A stored step continues the step before it exactly when its o frame is the one after that
    step's o frame (`add` shares o′ and the next o only when they hold the same bits), so the
    frame stamps alone say where an episode goes on, whichever schedule stored it."""
    cap, period = buffer.capacity, _period(buffer.num_frames)
    first = _transitions(buffer, index)
    offsets = jnp.arange(n, dtype=jnp.int32)
    slots = (index[:, None] + offsets) % cap  # [B, n]
    stamps = buffer.obs_frame[slots]
    continues = (stamps[:, 1:] - stamps[:, :-1]) % period == 1  # step j's o is step j−1's o′
    terminal = buffer.slots["terminal"][slots]
    ahead = (buffer.position - 1 - index) % cap  # stored steps newer than slot t
    link = continues & ~terminal[:, :-1] & (offsets[1:] <= ahead[:, None])
    inside = jnp.concatenate(
        [jnp.ones((index.shape[0], 1), bool), jnp.cumprod(link, axis=1).astype(bool)], axis=1
    )  # [B, n]: step t+j is in t's n-step return
    m = jnp.sum(inside, axis=1, dtype=jnp.int32)
    last = jnp.take_along_axis(slots, (m - 1)[:, None], axis=1)[:, 0]
    reward = buffer.slots["reward"][slots]  # [B, n, N]
    weight = jnp.where(inside, gamma ** offsets.astype(reward.dtype), 0.0).astype(reward.dtype)
    at = (buffer.obs_frame[last] + 1) % buffer.num_frames  # o′ of step t+m−1
    return NStepTransition(
        **vars(first)
        | {
            "reward": jnp.sum(weight[..., None] * reward, axis=1),
            "terminal": buffer.slots["terminal"][last],
        },
        bootstrap_obs=buffer.frames[at],
        bootstrap_neighbors=buffer.slots["neighbors"][last].astype(jnp.int32),
        bootstrap_mask=buffer.slots["neighbor_mask"][last],
        discount=(gamma ** m.astype(reward.dtype)).astype(reward.dtype),
    )


def sample(
    buffer: ReplayBuffer, key: jax.Array, batch_size: int, n_step: int = 1, gamma=None
) -> Transition:
    """`batch_size` transitions uniformly with replacement from the filled slots (O(batch));
    with n_step > 1, each with its n-step return at discount `gamma` (NStepTransition)."""
    index = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    if n_step == 1:
        return _transitions(buffer, index)
    return n_step_transitions(buffer, index, n_step, gamma)


def bootstrap(batch: Transition, gamma):
    """Where the TD target of `batch` bootstraps -> (o′, its graph, neighbour mask, discount):
    o_{t+1} with C_t and γ for a one-step transition, NStepTransition's point and γ^m for one
    sampled n steps ahead."""
    if isinstance(batch, NStepTransition):
        return batch.bootstrap_obs, batch.bootstrap_neighbors, batch.bootstrap_mask, batch.discount
    return batch.next_obs, batch.neighbors, batch.neighbor_mask, gamma
