"""The lanes of a run (sweep points × seeds) laid out over devices and processes.

The lanes are a 1-D mesh axis: a run's state is made of global `jax.Array`s sharded over it
(`NamedSharding(mesh, P("lanes"))`; the episode counter replicated), which is what orbax saves
and restores and what a process gathers its metrics from. Every device runs the trainer's own
single-device chunk on its lanes; nothing is communicated during a chunk (the lanes are
independent).

Why per-device programs and not one partitioned program (`jit` over sharded inputs, or
`shard_map`): XLA's SPMD pipeline simplifies some expressions differently from its one-device
pipeline (Adam's bias correction, measured: `benchmarks/spmd_bitwise.py`), so a partitioned run
differs from a one-device run by an ulp within a few updates. A device's program here is the
one a single-device run compiles, and the numbers of a lane do not depend on how many lanes
share its program, so the results are bitwise the same on 1, 2, 4 … devices and on any number of
processes (tests/test_devices.py, tests/test_multiprocess.py). The cost: each device compiles its
program once (in parallel threads; on GPUs the persistent compilation cache shares one).

When the lanes do not divide the devices, the last lane is repeated to fill the last device
(padding): its copies train like it and are dropped from every output, and the run says so.

Also here: the machine a run compiles for, as the run records it (`placement`: JAX's backend and
the seed axis `seed_axis="auto"` picks there, in the log's first line and every timing.jsonl
row), and the one warning an accelerator run under float64 gets (`x64_warning`; docs/gpu.md).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs_jax.core import float_dtype
from pdgn_jax.config import TrainConfig
from pdgn_jax.errors import UserError

LANE_AXIS = "lanes"


def local_devices(spec: str | int | None = None) -> list:
    """`--devices N|all` -> the devices this process uses: its first N local devices (all by
    default). One line naming the problem for a bad count."""
    local = jax.local_devices()
    if spec is None or spec == "all":
        return local
    try:
        count = int(spec)
    except (TypeError, ValueError):
        raise UserError(f"--devices {spec}: give a number of devices or 'all'") from None
    if not 1 <= count <= len(local):
        kind = local[0].platform
        raise UserError(
            f"--devices {spec}: this process has {len(local)} {kind} device(s)"
            + ("" if count >= 1 else "; need at least one")
        )
    return local[:count]


def global_devices(count: int) -> list:
    """The mesh's devices: the first `count` local devices of every process, process by
    process (every process runs the same command, so each picks the same count)."""
    chosen = []
    for p in range(jax.process_count()):
        own = sorted((d for d in jax.devices() if d.process_index == p), key=lambda d: d.id)
        if len(own) < count:
            raise UserError(f"--devices {count}: process {p} has only {len(own)} device(s)")
        chosen += own[:count]
    return chosen


@dataclass
class Layout:
    """`lanes` lanes over `devices` (global, mesh order): `per_device` lanes on each, the
    last lane repeated into the `padded - lanes` free slots."""

    devices: list
    lanes: int
    _pool: ThreadPoolExecutor | None = field(default=None, repr=False)

    @classmethod
    def for_run(cls, lanes: int, devices: str | int | None = None) -> Layout:
        return cls(global_devices(len(local_devices(devices))), lanes)

    @cached_property
    def mesh(self) -> Mesh:
        return Mesh(np.array(self.devices), (LANE_AXIS,))

    @property
    def per_device(self) -> int:
        return math.ceil(self.lanes / len(self.devices))

    @property
    def padded(self) -> int:
        return self.per_device * len(self.devices)

    @cached_property
    def local(self) -> list[tuple[int, object]]:
        """(position in the mesh, device) of this process's devices."""
        me = jax.process_index()
        return [(i, d) for i, d in enumerate(self.devices) if d.process_index == me]

    def describe(self) -> str:
        """One line for the run's log: devices, processes, lanes per device, padding."""
        kind = self.devices[0].platform
        procs = jax.process_count()
        where = f"{len(self.devices)} {kind} device(s)" + (
            f" over {procs} processes" if procs > 1 else ""
        )
        pad = self.padded - self.lanes
        extra = f"; {pad} padding lane(s) repeat the last lane and are dropped" if pad else ""
        return f"{where}, {self.per_device} lane(s) each{extra}"

    def pad(self, items: list) -> list:
        return list(items) + [items[-1]] * (self.padded - self.lanes)

    def _slice(self, position: int) -> slice:
        return slice(position * self.per_device, (position + 1) * self.per_device)

    # BUILDING GLOBAL ARRAYS FROM PER-DEVICE ONES, AND BACK
    def _global(self, parts: list, axis: int | None):
        """One global array from this process's per-device arrays (self.local order): lanes on
        `axis`, or replicated (axis None, e.g. the episode counter)."""
        x = parts[0]
        if axis is None:
            spec, shape = P(), x.shape
        else:
            spec = P(*([None] * axis), LANE_AXIS)
            shape = (*x.shape[:axis], self.padded, *x.shape[axis + 1 :])
        sharding = NamedSharding(self.mesh, spec)
        return jax.make_array_from_single_device_arrays(shape, sharding, list(parts))

    def assemble(self, parts: list, axis: int | None = 0):
        """A pytree of global arrays from one pytree per local device."""
        return jax.tree.map(lambda *xs: self._global(xs, axis), *parts)

    @staticmethod
    def part(tree, device):
        """`device`'s shard of every global array of `tree`."""

        def one(x):
            for shard in x.addressable_shards:
                if shard.device == device:
                    return shard.data
            raise ValueError(f"no shard of an array on {device}")

        return jax.tree.map(one, tree)

    def _each(self, work):
        """work(position, device) for every local device, in parallel threads (a device's first
        call compiles; compiles and dispatches release the GIL) -> results in self.local order."""
        if len(self.local) == 1:
            return [work(*self.local[0])]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(len(self.local), thread_name_prefix="pdgn-device")
        return list(self._pool.map(lambda pd: work(*pd), self.local))

    # THE RUN'S STATE AND CHUNKS
    def init(self, trainer, seeds: list[int], configs: list | None = None):
        """The global runner state: each device inits its own lanes (nothing is built on one
        device and copied). `seeds`/`configs` are the real lanes; padding is added here."""
        seeds = self.pad(seeds)
        configs = self.pad(configs if configs is not None else [trainer.config] * self.lanes)

        def one(position, device):
            lanes = self._slice(position)
            with jax.default_device(device):
                state = trainer.init(seeds[lanes], configs[lanes])
            return jax.device_put(state, device)

        return self._runner_state(self._each(one))

    def _runner_state(self, parts: list):
        first = parts[0]
        return first.replace(
            seeds=self.assemble([p.seeds for p in parts]),
            episode=self._global([p.episode for p in parts], None),
            hparams=self.assemble([p.hparams for p in parts]),
        )

    def _local_state(self, state, device):
        return state.replace(
            seeds=self.part(state.seeds, device),
            episode=self.part(state.episode, device),
            hparams=self.part(state.hparams, device),
        )

    def train_chunk(self, trainer, state, num_episodes: int):
        """`trainer.train_chunk` on every device's lanes -> (global state, global metrics
        f[num_episodes, padded lanes])."""

        # every device's shards are taken before any is donated: a donation deletes the
        # buffer, and reading a global array's shards checks all of them
        local = {device: self._local_state(state, device) for _, device in self.local}

        def one(position, device):
            return trainer.train_chunk(local.pop(device), num_episodes)

        outs = self._each(one)
        new_state = self._runner_state([s for s, _ in outs])
        metrics = self.assemble([m for _, m in outs], axis=1)
        return new_state, metrics

    def gather(self, metrics: dict) -> dict:
        """Every process's copy of the chunk metrics, as numpy f[episodes, lanes] (the padding
        dropped)."""
        return {k: v[:, : self.lanes] for k, v in self._everywhere(metrics).items()}

    def gather_lanes(self, x) -> np.ndarray:
        """Every process's copy of a per-lane state array (lanes first), the padding dropped."""
        return self._everywhere(x)[: self.lanes]

    @staticmethod
    def _everywhere(tree):
        """As numpy on every process: device_get in one, an all-gather over several."""
        if jax.process_count() == 1:
            return jax.tree.map(np.asarray, jax.device_get(tree))
        return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def placement(config: TrainConfig) -> dict[str, str]:
    """{"backend": "cpu" | "gpu" | "tpu", "seed_axis": "map" | "vmap"}: where a run of `config`
    compiles on this machine and the seed axis its program is built with there (what
    `TrainConfig.seed_axis_for` makes of the setting, "auto" included)."""
    backend = jax.default_backend()
    return {"backend": backend, "seed_axis": config.seed_axis_for(backend)}


def x64_warning() -> str | None:
    """One line when a GPU or TPU run is under `jax_enable_x64`, else None. The envs, the replay
    and the rewards are then float64 end to end (SPEC §3: deliberate, the exact-conformance
    tests need it), and the networks they feed compute in float64 too (their parameters stay
    float32; every matmul of a smoke chunk is f64), which accelerators run far slower than
    float32 (no tensor cores; on most GPUs a small fraction of the float32 rate) in twice the
    memory. A warning, not an error: float64 may be what the user asked for. On CPU, where x64
    is how the exact comparisons run and the penalty is the vectors' width, nothing is said."""
    backend = jax.default_backend()
    if backend == "cpu" or float_dtype() != jnp.float64:
        return None
    return (
        f"pdgn: warning: jax_enable_x64 is on, so the envs, replay and rewards run in float64, "
        f"which is slow on a {backend.upper()}; unset JAX_ENABLE_X64 to train in float32"
    )
