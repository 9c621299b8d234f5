"""Lanes over devices (pdgn_jax/driver/devices.py): the same seeds give bitwise the same metrics and
checkpoints on 1, 2 and 4 (forced host) devices, through a resume on another device count, and
with padding when the seeds do not divide the devices. Each case runs tests/scale_out_run.py in a
fresh process (XLA reads the forced device count when it starts)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pdgn_jax.driver.devices import local_devices
from pdgn_jax.errors import UserError

SCRIPT = Path(__file__).with_name("scale_out_run.py")
ROOT = SCRIPT.parent.parent


def run_script(out: Path, host_devices: int, seeds: int, *runs: str) -> list[Path]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, str(SCRIPT), str(out), *runs]
    cmd += ["--host-devices", str(host_devices), "--seeds", str(seeds)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return [out / str(i) for i in range(len(runs))]


def assert_same_run(a: Path, b: Path) -> None:
    """metrics.jsonl byte for byte and every array of the last checkpoint bitwise."""
    assert (a / "metrics.jsonl").read_bytes() == (b / "metrics.jsonl").read_bytes()
    x, y = np.load(a / "final.npz"), np.load(b / "final.npz")
    assert x.files == y.files and len(x.files) > 50  # params, optimiser states, buffers, keys
    differ = [k for k in x.files if not np.array_equal(x[k], y[k])]
    assert not differ, f"{len(differ)} arrays differ, e.g. {differ[:3]}"


@pytest.mark.slow  # three compiles of the chunk in a fresh process (~80 s): the default suite
# keeps the layout's own check below
def test_two_devices_and_a_resume_on_one_give_the_one_device_run(tmp_path):
    one, two_then_one = run_script(tmp_path, 2, 2, "1", "2:1")
    assert_same_run(one, two_then_one)


@pytest.mark.slow  # seven compiles of the chunk, one per device and lanes-per-device shape
def test_one_two_and_four_devices_train_bitwise_alike(tmp_path):
    one, two, four_then_two = run_script(tmp_path, 4, 4, "1", "2", "4:2")
    assert_same_run(one, two)
    assert_same_run(one, four_then_two)


@pytest.mark.slow
def test_padding_lanes_change_nothing_and_are_dropped(tmp_path):
    one, two = run_script(tmp_path, 2, 3, "1", "2")  # 3 seeds on 2 devices: one padding lane
    assert_same_run(one, two)
    assert {
        int(line.split('"seed": ')[1].split(",")[0])
        for line in (two / "metrics.jsonl").read_text().splitlines()
    } == {0, 1, 2}


def test_devices_flag_is_checked_with_one_line():
    assert local_devices("all") == local_devices(None) == local_devices(str(len(local_devices())))
    with pytest.raises(UserError, match="--devices 99: this process has"):
        local_devices("99")
    with pytest.raises(UserError, match="need at least one"):
        local_devices("0")
    with pytest.raises(UserError, match="a number of devices or 'all'"):
        local_devices("two")


LAYOUT_PROBE = """
import os
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
import jax, jax.numpy as jnp, numpy as np
from flax import struct
from pdgn_jax.driver.devices import Layout

@struct.dataclass
class State:
    seeds: jax.Array
    episode: jax.Array
    hparams: dict

class Counter:  # a trainer whose lanes are their seeds, each step adding the lane's own rate
    config = None
    def init(self, seeds, configs):
        return State(jnp.asarray(seeds, jnp.float32), jnp.zeros((), jnp.int32),
                     {"rate": jnp.asarray([2.0 * s for s in seeds], jnp.float32)})
    def train_chunk(self, state, n):
        steps = state.seeds[None, :] + state.hparams["rate"] * jnp.arange(1, n + 1)[:, None]
        return state.replace(seeds=steps[-1], episode=state.episode + n), {"x": steps}

layout = Layout(jax.devices(), 3)
state = layout.init(Counter(), [0, 1, 2])
assert state.seeds.shape == (4,) and len(state.seeds.sharding.device_set) == 2
state, metrics = layout.train_chunk(Counter(), state, 2)
x = layout.gather(metrics)["x"]
assert x.shape == (2, 3), x.shape  # the padding lane is dropped
np.testing.assert_array_equal(x, [[0, 3, 6], [0, 5, 10]])
np.testing.assert_array_equal(layout.gather_lanes(state.seeds), [0, 5, 10])
assert int(state.episode) == 2 and "1 padding lane" in layout.describe()
print("ok")
"""


def test_layout_lays_lanes_over_two_devices_pads_and_drops_the_padding():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", LAYOUT_PROBE], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]


LANES_PROBE = """
import os
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
import dataclasses
import jax, numpy as np
from pdgn_jax.config import resolve
from pdgn_jax.driver.devices import Layout
from pdgn_jax.learner.trainer import Trainer

base = resolve("probe", "dqn", "smoke")  # the cheapest learner to compile; its settings traced
configs = [
    base,
    dataclasses.replace(base, lr_critic=3e-3, gamma=0.5, eps_decay=0.3),
    dataclasses.replace(base, lr_critic=1e-2, tau=0.05, eps_decay=0.1),
]
seeds = [0, 1, 2]
trainer = Trainer(base)
layout = Layout(jax.devices(), 3)  # 2 lanes per device; lane 2 also fills the padding slot
state = layout.init(trainer, seeds, configs)
chunks = []
for _ in range(2):
    state, metrics = layout.train_chunk(trainer, state, 3)
    chunks.append(layout.gather(metrics))
spread = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
lanes = [layout.gather_lanes(x) for x in jax.tree.leaves(state.seeds)]
assert all(x.shape[0] == 3 for x in lanes)
# each lane's seed and config on device 0, in the program a device runs (2 lanes: no third
# compile) beside another neighbour than in the layout (there lane 2's was its padding copy):
# a lane's numbers depend on nothing else in its program (seed_axis map)
for i, (seed, config) in enumerate(zip(seeds, configs)):
    j = (i + 2) % 3
    alone = trainer.init([seed, seeds[j]], [config, configs[j]])
    parts = []
    for _ in range(2):
        alone, metrics = trainer.train_chunk(alone, 3)
        parts.append(jax.device_get(metrics))
    for key in spread:
        got, want = spread[key][:, i], np.concatenate([p[key][:, 0] for p in parts])
        assert np.array_equal(got, want, equal_nan=True), (i, key, got, want)
    for x, y in zip(lanes, jax.tree.leaves(jax.device_get(alone.seeds))):
        assert np.array_equal(x[i], y[0]), i
# the configs reached their lanes: every lane's schedule and losses are its own
for key in ("epsilon", "critic_loss"):
    assert len({spread[key][:, i].tobytes() for i in range(3)}) == 3, key
print("ok")
"""


def test_lanes_with_their_own_configs_over_two_devices_train_as_each_alone():
    """3 lanes of 3 configs (traced settings) on 2 forced devices, one padding lane: each lane's
    metrics and state are bitwise those of its config and seed trained alone on one device
    (issue: each device given the first device's configs; the padding lane not dropped)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", LANES_PROBE], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]
