"""Ring buffer: wrap-around, dropped invalid steps, (o, o′) pairing across episode boundaries."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from envs_jax import HybridAction
from pdgn_jax.config import resolve
from pdgn_jax.learner.replay import Transition, add, buffer_bytes, init_buffer, sample
from pdgn_jax.learner.trainer import Trainer

N, D = 2, 3


def transitions(values, terminal=False):
    """T transitions whose obs are filled with `values[t]` and next_obs with values[t] + 0.5."""
    v = jnp.asarray(values, jnp.float32)
    t = v.shape[0]
    return Transition(
        obs=jnp.broadcast_to(v[:, None, None], (t, N, D)),
        action=jnp.zeros((t, N), jnp.int32),
        kind=jnp.zeros((t, N), jnp.int32),
        param=jnp.zeros((t, N, 2)),
        neighbors=jnp.zeros((t, N, 1), jnp.int32),
        neighbor_mask=jnp.zeros((t, N, 1), bool),
        reward=jnp.broadcast_to(v[:, None], (t, N)),
        next_obs=jnp.broadcast_to(v[:, None, None] + 0.5, (t, N, D)),
        terminal=jnp.full((t,), terminal),
    )


def stored(buffer):
    return np.asarray(buffer.data.obs[:, 0, 0])


def test_add_wraps_around_and_keeps_pairs_together():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 5)
    buffer = add(buffer, transitions([1, 2, 3]), jnp.ones(3, bool))
    assert int(buffer.size) == 3 and int(buffer.position) == 3
    buffer = add(buffer, transitions([4, 5, 6]), jnp.ones(3, bool))
    np.testing.assert_array_equal(stored(buffer), [6, 2, 3, 4, 5])  # 6 overwrote the oldest
    assert int(buffer.size) == 5 and int(buffer.position) == 1
    np.testing.assert_array_equal(np.asarray(buffer.data.next_obs[:, 0, 0]), stored(buffer) + 0.5)
    np.testing.assert_array_equal(np.asarray(buffer.data.reward[:, 1]), stored(buffer))


def test_add_drops_invalid_steps_and_keeps_the_newest_when_overfull():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 4)
    buffer = add(buffer, transitions([1, 2, 3, 4, 5]), jnp.array([1, 1, 0, 1, 0], bool))
    np.testing.assert_array_equal(stored(buffer)[:3], [1, 2, 4])
    assert int(buffer.size) == 3
    buffer = add(buffer, transitions([10, 11, 12, 13, 14, 15]), jnp.ones(6, bool))
    assert sorted(stored(buffer)) == [12, 13, 14, 15]  # more than capacity: the last 4 win


def test_sample_is_uniform_over_filled_slots():
    buffer = init_buffer(jax.tree.map(lambda x: x[0], transitions([0.0])), 8)
    buffer = add(buffer, transitions([1, 2, 3]), jnp.ones(3, bool))
    batch = sample(buffer, jax.random.PRNGKey(0), 3000)
    values, counts = np.unique(np.asarray(batch.obs[:, 0, 0]), return_counts=True)
    np.testing.assert_array_equal(values, [1, 2, 3])  # never the empty slots
    assert np.all(np.abs(counts / 3000 - 1 / 3) < 0.04)


@pytest.fixture(scope="module")
def trainer():
    return Trainer(resolve("spread", "pdgn", "smoke"))


def test_rollout_pairs_each_obs_with_the_next_and_keeps_the_pre_reset_last(trainer):
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    traj, valid, _ = jax.jit(lambda k: trainer.rollout(agent, k, 1.0, False))(jax.random.PRNGKey(1))
    assert bool(valid.all())
    np.testing.assert_array_equal(traj.next_obs[:-1], traj.obs[1:])
    # replay the episode by hand: each step stores the graph C_t of its own o_t (the reset's, then
    # each step's), the last o′ is the true final observation, and no step is a true termination
    # (spread only hits its time limit)
    env = trainer.env
    k_reset, k_steps = jax.random.split(jax.random.PRNGKey(1))
    obs, state = env.reset(k_reset)
    np.testing.assert_array_equal(obs, traj.obs[0])
    graph = env.graph(state)
    keys = jax.random.split(k_steps, env.max_steps)
    for t in range(env.max_steps):
        np.testing.assert_array_equal(graph[0], traj.neighbors[t])
        np.testing.assert_array_equal(graph[1], traj.neighbor_mask[t])
        k_env = jax.random.split(keys[t])[1]
        obs, state, _, done, info = env.step(
            k_env, state, HybridAction(kind=traj.kind[t], param=traj.param[t])
        )
        np.testing.assert_allclose(obs, traj.next_obs[t], rtol=1e-6, atol=1e-6)
        graph = (info["neighbors"], info["neighbor_mask"])
    assert bool(done) and not bool(traj.terminal.any())
    # the graph does change along the episode, so storing the wrong step's graph would show
    assert not np.array_equal(traj.neighbors[0], traj.neighbors[-1])


def test_episode_boundary_in_the_buffer(trainer):
    """The last transition of one episode keeps its own o′, not the next episode's o_0."""
    agent = trainer.agent.init(jax.random.PRNGKey(0))
    run = jax.jit(lambda k: trainer.rollout(agent, k, 1.0, False))
    first, v1, _ = run(jax.random.PRNGKey(2))
    second, v2, _ = run(jax.random.PRNGKey(3))
    buffer = init_buffer(jax.tree.map(lambda x: x[0], first), 40)
    buffer = add(add(buffer, first, v1), second, v2)
    t = trainer.env.max_steps
    np.testing.assert_array_equal(buffer.data.next_obs[t - 1], first.next_obs[-1])
    np.testing.assert_array_equal(buffer.data.obs[t], second.obs[0])
    assert not np.array_equal(buffer.data.next_obs[t - 1], buffer.data.obs[t])
    # wrapped: the second episode's steps 15..24 went to slots 0..9
    np.testing.assert_array_equal(buffer.data.obs[: 2 * t - 40], second.obs[40 - t :])


# STORED ONCE: observations live in a frame ring (each o once, o′ the next frame); `sample` and
# `data` must read exactly what a buffer that stores every field of every transition would.
class Reference:
    """The replay as it was before frames: every Transition field stored per slot."""

    def __init__(self, example: Transition, capacity: int):
        self.data = {
            k: np.zeros((capacity, *np.shape(x)), x.dtype) for k, x in vars(example).items()
        }
        self.capacity, self.position, self.size = capacity, 0, 0

    def add(self, batch: Transition, valid) -> None:
        valid = np.asarray(valid, bool)
        count = int(valid.sum())
        for rank, t in enumerate(np.flatnonzero(valid)):
            if rank >= count - self.capacity:  # overfull: the newest `capacity` win
                for k, d in self.data.items():
                    d[(self.position + rank) % self.capacity] = np.asarray(getattr(batch, k))[t]
        self.position = (self.position + count) % self.capacity
        self.size = min(self.size + count, self.capacity)


def assert_same_bits(got: Transition, want: dict, where: str) -> None:
    for k, w in want.items():
        g = np.asarray(getattr(got, k))
        assert g.dtype == w.dtype and g.shape == w.shape, (where, k, g.dtype, g.shape)
        assert g.tobytes() == w.tobytes(), f"{where}: {k} differs"


# observations of two numbers drawn mostly from ±0.0, so that steps of different episodes often
# hold equal observations by chance: bitwise (share a frame), or only by == (-0.0 == 0.0: must
# not), and NaN (!= itself: must share where it is the same bits)
VALUES, WEIGHTS = np.array([0.0, -0.0, 1.0, np.nan], np.float32), [0.4, 0.4, 0.1, 0.1]
AGENTS, DIM, K = 2, 1, 2


def episode(rng: np.random.Generator, steps: int, gaps=True) -> tuple[Transition, np.ndarray]:
    """One rollout: o_{t+1} is step t's o′; with `gaps`, valid drops the steps after a
    termination and random 'rally' steps inside."""
    o = rng.choice(VALUES, (steps + 1, AGENTS, DIM), p=WEIGHTS)
    end = rng.integers(0, steps)  # terminates at step `end` (or runs to its time limit)
    terminated = gaps and rng.random() < 0.5
    alive = ~terminated | (np.arange(steps) <= end)
    rally = gaps & (rng.random(steps) < 0.3)
    batch = Transition(
        obs=o[:-1],
        action=rng.integers(0, 4, (steps, AGENTS)).astype(np.int32),
        kind=rng.integers(0, 4, (steps, AGENTS)).astype(np.int32),
        param=rng.standard_normal((steps, AGENTS, 2)).astype(np.float32),
        neighbors=rng.integers(0, AGENTS, (steps, AGENTS, K)).astype(np.int32),
        neighbor_mask=rng.random((steps, AGENTS, K)) < 0.5,
        reward=rng.standard_normal((steps, AGENTS)).astype(np.float32),
        next_obs=o[1:],
        terminal=terminated & (np.arange(steps) == end),
    )
    return batch, alive & ~rally


# compiled once per shape (few shapes: an example costs milliseconds)
ADD, DATA = jax.jit(add), jax.jit(lambda b: b.data)


@pytest.mark.parametrize("min_run", [1, 3])
@settings(max_examples=20, deadline=None, database=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    gaps=st.booleans(),
    adds=st.lists(st.tuples(st.sampled_from([3, 7]), st.booleans()), min_size=1, max_size=6),
)
def test_every_slot_reads_what_a_store_everything_buffer_holds(seed, min_run, gaps, adds):
    """Episodes added whole (the "episode" schedule; 7 steps overfill the buffers) or
    step by step (the "step" schedule), with or without terminations and rally gaps, wrapping
    around: every filled slot reads bitwise as the reference holds it, unless the frame
    ring ran out (`overflowed`), which it never does while every run (consecutive stored steps
    of an episode) has at least min_run steps, at min_run 1 never at all."""
    rng, capacity = np.random.default_rng(seed), 5
    example = jax.tree.map(lambda x: x[0], episode(rng, 1)[0])
    buffer, reference = init_buffer(example, capacity, min_run), Reference(example, capacity)
    assert buffer.num_frames == capacity + -(-capacity // min_run) + 1
    assert buffer.slots["neighbors"].dtype == jnp.int8
    long_runs = True
    for i, (steps, stepwise) in enumerate(adds):
        batch, valid = episode(rng, steps, gaps)
        runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], valid, [0]]))))[::2]
        long_runs &= bool(np.all(runs >= min_run))
        for cut in [slice(t, t + 1) for t in range(steps)] if stepwise else [slice(None)]:
            part, part_valid = jax.tree.map(lambda x, cut=cut: x[cut], batch), valid[cut]
            buffer = ADD(buffer, part, part_valid)
            reference.add(part, part_valid)
        assert (int(buffer.size), int(buffer.position)) == (reference.size, reference.position)
        if bool(buffer.overflowed):
            assert not long_runs
            return
        # `sample` reads the slots it draws as `data` reads them all
        filled = {k: d[: reference.size] for k, d in reference.data.items()}
        got = jax.tree.map(lambda x: x[: reference.size], DATA(buffer))
        assert_same_bits(got, filled, f"after add {i}")


def test_a_frame_ring_too_small_for_its_runs_says_so():
    """One-step episodes start a run at every step: a ring sized for runs of 2 overflows once it
    wraps, and stays flagged; one sized for runs of 1 does not."""
    rng = np.random.default_rng(0)
    small = init_buffer(jax.tree.map(lambda x: x[0], episode(rng, 1)[0]), 4, min_run=2)
    exact = init_buffer(jax.tree.map(lambda x: x[0], episode(rng, 1)[0]), 4, min_run=1)
    flags = []
    for _ in range(6):
        one = episode(rng, 1)[0].replace(obs=jnp.full((1, AGENTS, DIM), 2.0 + len(flags)))
        small, exact = add(small, one, np.ones(1, bool)), add(exact, one, np.ones(1, bool))
        flags.append(bool(small.overflowed))
        assert not bool(exact.overflowed)
    assert flags == [False, False, False, True, True, True]  # 7 frames hold 3 one-step runs


def test_neighbour_indices_are_stored_narrow_and_read_as_int32():
    n = 200  # more agents than int8 holds
    example = Transition(
        obs=jnp.zeros((n, 1)),
        action=jnp.zeros((n,), jnp.int32),
        kind=jnp.zeros((n,), jnp.int32),
        param=jnp.zeros((n, 1)),
        neighbors=jnp.zeros((n, 1), jnp.int32),
        neighbor_mask=jnp.zeros((n, 1), bool),
        reward=jnp.zeros((n,)),
        next_obs=jnp.zeros((n, 1)),
        terminal=jnp.zeros((), bool),
    )
    buffer = init_buffer(example, 2)
    assert buffer.slots["neighbors"].dtype == jnp.int16
    batch = jax.tree.map(lambda x: x[None], example.replace(neighbors=jnp.full((n, 1), n - 1)))
    got = sample(add(buffer, batch, jnp.ones(1, bool)), jax.random.PRNGKey(0), 1).neighbors
    assert got.dtype == jnp.int32 and int(got.min()) == n - 1


def test_five_engagement_paper_seeds_fit_in_16_gib():
    """The replay's bytes, from its shapes (nothing allocated): ~2.0 GiB per seed at the
    engagement paper size, against 3.2 GiB when every slot held its o and o′ (and int32
    neighbour indices); docs/benchmarks/replay_memory.md has the breakdown."""
    trainer = Trainer(resolve("engagement", "pdgn", "paper"))
    per_seed = trainer.buffer_bytes_per_seed()
    every_field = sum(x.nbytes for x in jax.tree.leaves(trainer.example_transition()))
    assert 5 * per_seed < 10.2 * 2**30 and 16 * 2**30 < 5 * trainer.buffer_capacity * every_field
    example = jax.tree.map(lambda x: x[0], transitions([0.0]))
    assert buffer_bytes(example, 7, 3) == init_buffer(example, 7, 3).nbytes()
