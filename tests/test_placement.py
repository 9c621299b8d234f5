"""devices.py: what a run records of its machine, the float64 warning on accelerators, and no
float64 anywhere in a training chunk unless the user switched jax_enable_x64 on."""

import jax
import numpy as np
import pytest

from pdgn_jax.config import TrainConfig, resolve
from pdgn_jax.driver.devices import placement, x64_warning
from pdgn_jax.learner.trainer import Trainer


@pytest.mark.parametrize("backend, axis", [("cpu", "map"), ("gpu", "vmap")])
def test_placement_names_the_backend_and_the_seed_axis_built_there(monkeypatch, backend, axis):
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    assert placement(TrainConfig()) == {"backend": backend, "seed_axis": axis}
    assert placement(TrainConfig(seed_axis="map"))["seed_axis"] == "map"


@pytest.mark.parametrize(
    "backend, x64, warns", [("gpu", True, True), ("tpu", True, True), ("gpu", False, False)]
)
def test_float64_on_an_accelerator_is_one_warning_line(monkeypatch, backend, x64, warns):
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    with jax.enable_x64(x64):
        line = x64_warning()
    if warns:
        assert line.startswith("pdgn: warning:") and "\n" not in line
        assert "float64" in line and backend.upper() in line and "JAX_ENABLE_X64" in line
    else:
        assert line is None


def test_float64_on_cpu_says_nothing():
    with jax.enable_x64(True):  # the exact-conformance tests' setting: nothing to warn about
        assert x64_warning() is None


def test_no_float64_in_a_training_chunk_without_x64():
    """Nothing of pdgn_jax switches x64 on by itself, and without it neither the state nor the
    chunk holds a float64: the initial state's leaves (host-built ones included), the dtypes the
    chunk returns (state and metrics) and every value of its traced program (the jaxpr names
    each dtype). Traced, not compiled; the shapes are tests/test_cli.py's smoke run's (2 seeds,
    3-episode chunks), so in the suite its init program and trace are already cached."""
    assert not jax.config.jax_enable_x64, "importing pdgn_jax switched jax_enable_x64 on"
    trainer = Trainer(resolve("spread", "pdgn", "smoke"))
    state = trainer.init([0, 1])
    traced = Trainer.train_chunk.trace(trainer, state, trainer.config.chunk_episodes)
    leaves = jax.tree.leaves(state) + jax.tree.leaves(traced.out_info)
    wide = [x for x in leaves if np.dtype(x.dtype) == np.float64]
    assert not wide, wide
    assert "f64" not in str(traced.jaxpr)
