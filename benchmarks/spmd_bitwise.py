"""Why pdgn_jax/driver/devices.py runs one single-device program per device (docs/scale-out.md).

Trains 4 seeds of spread `smoke` for 4 episodes (2 warm-up, 2 with updates) three ways and counts
the arrays (state and metrics) that differ bitwise from the one-device run:
  per-device  devices.Layout: each device runs the one-device chunk on its lanes
  jit         the one-device chunk jitted over inputs sharded over the lanes (SPMD partitioner)
  shard_map   the chunk as shard_map's per-device body

    python benchmarks/spmd_bitwise.py --devices 2
"""

from __future__ import annotations

import argparse
import os
import sys

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--devices", type=int, default=2, help="forced host devices (default 2)")
args = parser.parse_args()
os.environ["XLA_FLAGS"] = (
    f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.devices}"
)
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from pdgn_jax.config import resolve  # noqa: E402
from pdgn_jax.driver.devices import Layout  # noqa: E402
from pdgn_jax.learner.trainer import Trainer  # noqa: E402

SEEDS, EPISODES = [0, 1, 2, 3], 4
trainer = Trainer(resolve("spread", "pdgn", "smoke", {}))


def arrays(state, metrics) -> list[np.ndarray]:
    out = [np.asarray(x) for x in jax.tree.leaves(state.seeds)]
    return out + [np.asarray(metrics[k]) for k in sorted(metrics)]


def one_device():
    return arrays(*trainer.train_chunk(trainer.init(SEEDS), EPISODES))


def per_device():
    layout = Layout(jax.devices(), len(SEEDS))
    state, metrics = layout.train_chunk(trainer, layout.init(trainer, SEEDS), EPISODES)
    return arrays(state, layout.gather(metrics))


def specs(state):
    lanes = P("lanes")
    return state.replace(
        seeds=jax.tree.map(lambda _: lanes, state.seeds),
        hparams=jax.tree.map(lambda _: lanes, state.hparams),
        episode=P(),
    )


def jit_sharded():
    mesh = Mesh(np.array(jax.devices()), ("lanes",))
    state = trainer.init(SEEDS)
    placed = jax.tree.map(
        lambda x, s: jax.device_put(x, NamedSharding(mesh, s)), state, specs(state)
    )
    return arrays(*trainer.train_chunk(placed, EPISODES))


def shard_mapped():
    mesh = Mesh(np.array(jax.devices()), ("lanes",))
    state = trainer.init(SEEDS)

    def body(local):
        return Trainer.train_chunk.__wrapped__(trainer, local, EPISODES)

    spec = specs(state)
    out_specs = (spec, P(None, "lanes"))
    # check_vma off: the scan carries the replicated episode counter beside per-device lanes
    chunk = jax.shard_map(body, mesh=mesh, in_specs=(spec,), out_specs=out_specs, check_vma=False)
    return arrays(*jax.jit(chunk)(state))


reference = one_device()
print(
    f"{args.devices} devices, {len(SEEDS)} seeds, {EPISODES} episodes; "
    "arrays differing bitwise from one device:"
)
for name, run in [("per-device", per_device), ("jit", jit_sharded), ("shard_map", shard_mapped)]:
    got = run()
    differ = sum(not np.array_equal(a, b, equal_nan=True) for a, b in zip(reference, got))
    print(f"  {name:10s} {differ:3d} of {len(reference)}")
