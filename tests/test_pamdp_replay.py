"""benchmarks/pamdp_replay.py, the parts that need neither torch nor the original checkouts: the
recording RandomState hands out their numbers unchanged, an env step's recorded normals
become our env's (sub-step, [player, enemy]) rows and a jump's pair, or a one-line error, and
their replay index reads the transition ours holds in `their_slot`."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "pamdp_replay.py"


@pytest.fixture(scope="module")
def script():
    sys.path.insert(0, str(SCRIPT.parent))  # it imports pamdp_original, its neighbour
    try:
        before = set(sys.modules)
        spec = importlib.util.spec_from_file_location("pamdp_replay", SCRIPT)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(SCRIPT.parent))
    assert not {"torch", "gym", "pdgn_jax.learner.trainer"} & (set(sys.modules) - before)
    return module


def test_the_recorder_draws_their_numbers_bit_for_bit(script):
    theirs, log = np.random.RandomState(7), []
    recorded = script.Recorder(np.random.RandomState(7), log)
    for scale, size in ((0.05, None), (0.3, 2), (1.0, None)):
        # the env's normal(0, σ), the OU's randn, the replay's random_integers, the ε coin
        assert np.array_equal(recorded.normal(0.0, scale, size), theirs.normal(0.0, scale, size))
        assert np.array_equal(recorded.randn(3), theirs.randn(3))
        with pytest.warns(DeprecationWarning):
            expected = theirs.random_integers(low=0, high=9, size=4)
        assert np.array_equal(recorded.random_integers(low=0, high=9, size=4), expected)
        assert recorded.uniform() == theirs.uniform()
    assert [name for name, _, _ in log[:4]] == ["normal", "randn", "random_integers", "uniform"]
    # normal keeps the standard normal z it scaled: our env multiplies it by the same σ
    value, (name, (loc, scale), z) = recorded.normal(0.0, 0.3, 2), log[-1]
    assert (name, loc, scale, np.shape(z)) == ("normal", 0.0, 0.3, (2,))
    assert np.array_equal(value, 0.3 * z) and np.array_equal(value, theirs.normal(0.0, 0.3, 2))
    # anything that is not a draw passes through unrecorded
    assert recorded.get_state()[1].tolist() == theirs.get_state()[1].tolist()
    assert len(log) == 13


def _rec(steps):
    act = dict(u=0.5, random_kind=-1, ou=np.zeros(3), ou_normals=np.zeros(3))
    return dict(acts=[act], steps=steps, updates=[])


def test_an_env_steps_normals_become_our_envs_rows(script):
    hop = dict(kind=1, substeps=2, z=[np.array([0.1, 0.2]), 1.0, 2.0, 3.0, 4.0])
    run = dict(kind=0, substeps=1, z=[5.0, 6.0])
    tapes = script.Tapes(_rec([hop, run]), ou_values=False, max_substeps=4, jump_kinds={1, 2})
    noise, jump = tapes.env_draw(4, np.float64)
    assert jump.tolist() == [0.1, 0.2]
    assert noise.tolist() == [[1.0, 2.0], [3.0, 4.0], [0.0, 0.0], [0.0, 0.0]]
    noise, jump = tapes.env_draw(4, np.float64)
    assert jump.tolist() == [0.0, 0.0] and noise[0].tolist() == [5.0, 6.0]
    # past the tape (the evaluation after the last episode): zeros, and noted
    noise, _ = tapes.env_draw(4, np.float64)
    assert not noise.any() and tapes.log["short"] == ["env"]


@pytest.mark.parametrize(
    "step, message",
    [
        (dict(kind=0, substeps=2, z=[1.0, 2.0, 3.0]), "env step 0: 3 normals for 2 sub-steps"),
        (dict(kind=0, substeps=1, z=[np.zeros(2), 1.0, 2.0]), "jump noise drawn for kind 0"),
        (dict(kind=0, substeps=5, z=[0.0] * 10), "env step 0: 5 sub-steps, ours allows 4"),
    ],
)
def test_a_recording_our_env_cannot_replay_is_a_one_line_error(script, step, message):
    with pytest.raises(script.Problem, match=message):
        script.Tapes(_rec([step]), ou_values=False, max_substeps=4, jump_kinds={1, 2})


def _their_ring(limit):
    """Their RingBuffer (agents/memory/memory.py), as it stores and reads: append drops the
    oldest once full (start moves on); index i reads data[(start + i) % limit]."""
    ring = dict(data=[None] * limit, start=0, length=0)

    def append(v):
        if ring["length"] < limit:
            ring["length"] += 1
        else:
            ring["start"] = (ring["start"] + 1) % limit
        ring["data"][(ring["start"] + ring["length"] - 1) % limit] = v

    return ring, append, lambda i: ring["data"][(ring["start"] + i) % limit]


@pytest.mark.parametrize("stored", [3, 5, 12])
def test_their_replay_index_reads_the_same_transition_from_ours(script, stored):
    """Filled alike (before, at and after wrapping around), their index i and our slot
    their_slot(i) hold the same transition: what the re-synchronised replay's batches need."""
    import jax.numpy as jnp

    from pdgn_jax.learner.replay import Transition, add, init_buffer

    def transition(r):
        f = jnp.float32
        return Transition(
            obs=jnp.full((1, 2), r, f), action=jnp.zeros(1, jnp.int32),
            kind=jnp.zeros(1, jnp.int32), param=jnp.zeros((1, 1), f),
            neighbors=jnp.zeros((1, 0), jnp.int32), neighbor_mask=jnp.zeros((1, 0), bool),
            reward=jnp.full((1,), r, f), next_obs=jnp.full((1, 2), r + 0.5, f),
            terminal=jnp.zeros((), bool),
        )  # fmt: skip

    ours = init_buffer(transition(0.0), capacity=5)
    _, append, theirs = _their_ring(5)
    for r in range(stored):  # one add at a time, as an episode stores its steps
        append(float(r))
        ours = add(ours, _batched(transition(float(r))), jnp.ones((1,), bool))
    index = np.arange(min(stored, 5))
    got = np.asarray(ours.data.reward)[np.asarray(script.their_slot(index, ours)), 0]
    assert got.tolist() == [theirs(i) for i in index]


def _batched(tree):
    import jax

    return jax.tree.map(lambda x: x[None], tree)
