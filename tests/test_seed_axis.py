"""`seed_axis`: the seeds' updates vmapped or mapped inside one program give the same training;
"auto" (the default) picks map on CPU and vmap on an accelerator; runs stored with "map" go on."""

import dataclasses

import jax
import numpy as np
import pytest

from envs_jax.core import ConfigError
from pdgn_jax.cli import main
from pdgn_jax.config import TrainConfig, resolve, same_run
from pdgn_jax.driver import runner, sweep
from pdgn_jax.driver.rundir import prepare_run_dir
from pdgn_jax.learner.trainer import Trainer


def train(seed_axis: str, algo: str):
    trainer = Trainer(resolve("spread", algo, "smoke", {"seed_axis": seed_axis}))
    state, metrics = trainer.train_chunk(trainer.init([0, 1]), 4)  # 2 warm-up + 2 learning
    agent = state.seeds.agent
    nets = [getattr(agent, name) for name in ("actor", "critic", "q") if hasattr(agent, name)]
    return jax.device_get(metrics), [np.asarray(x) for x in jax.tree.leaves(nets)]


# Two whole-schedule compiles per case (~12-30 s): slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
@pytest.mark.parametrize("algo", ["pdgn", "dqn"])
def test_map_and_vmap_train_alike(algo):
    (m_map, p_map), (m_vmap, p_vmap) = train("map", algo), train("vmap", algo)
    for key in m_map:
        np.testing.assert_allclose(m_map[key], m_vmap[key], rtol=1e-4, atol=1e-6, err_msg=key)
    assert np.isfinite(m_map["critic_loss"][2:]).all()
    # Parameters: Adam turns rounding noise in exactly-zero gradients (the relation kernels' key
    # bias: softmax ignores a shift shared by all slots) into steps of ~lr, so compare at lr scale.
    for x, y in zip(p_map, p_vmap):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-3)


def test_unknown_seed_axis_is_refused():
    with pytest.raises(ConfigError, match="seed_axis"):
        resolve("spread", "pdgn", "smoke", {"seed_axis": "pmap"}).validate()


# "auto", the default: map on CPU, vmap on an accelerator, decided by TrainConfig.seed_axis_for
@pytest.mark.parametrize(
    "setting, backend, built",
    [
        ("auto", "cpu", "map"),
        ("auto", "gpu", "vmap"),
        ("auto", "tpu", "vmap"),
        ("map", "gpu", "map"),  # an explicit setting is kept on every backend
        ("vmap", "cpu", "vmap"),
    ],
)
def test_seed_axis_for_the_backend(setting, backend, built):
    assert TrainConfig(seed_axis=setting).seed_axis_for(backend) == built


def test_auto_is_the_default_and_valid():
    assert TrainConfig().seed_axis == "auto"
    config = resolve("spread", "pdgn", "smoke")
    assert config.seed_axis == "auto"
    config.validate()
    with pytest.raises(ConfigError, match="valid: auto, map, vmap"):
        TrainConfig(seed_axis="Auto").validate()


@pytest.mark.parametrize("backend, mapped", [("cpu", True), ("gpu", False)])
def test_the_trainer_builds_what_auto_picks_on_its_backend(monkeypatch, backend, mapped):
    """Built, not compiled: under "map" the updates are wrapped in sequential_vmap."""
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    trainer = Trainer(resolve("spread", "pdgn", "smoke"))
    assert isinstance(trainer._updates, jax.custom_batching.custom_vmap) == mapped


def test_a_run_stored_with_map_is_the_same_run_as_auto():
    """config.json of runs made when "map" was the default: it loads as written, and `pdgn
    experiment` / `pdgn sweep` take today's "auto" config for the same run (same_run); any
    other difference is still another run."""
    auto = resolve("spread", "pdgn", "smoke")
    stored = TrainConfig.from_json({**auto.to_json(), "seed_axis": "map"})
    assert stored.seed_axis == "map"
    assert same_run(stored, auto) and same_run(auto, stored)
    assert not same_run(stored, dataclasses.replace(auto, lr_critic=1e-4))


def test_experiment_resumes_an_old_run_with_its_own_seed_axis(tmp_path, monkeypatch):
    """An unfinished run whose config.json says "map" (written before "auto"): rerunning the
    experiment resumes it, with "map", instead of refusing it as "another config"."""
    out = tmp_path / "exp"
    config = dataclasses.replace(resolve("spread", "pdgn", "smoke"), seed_axis="map")
    prepare_run_dir(out / "pdgn", config, [0])
    trained = []

    def run_training(config, seeds, run_dir, resume, progress, **_):
        trained.append((config.seed_axis, resume))
        return {"status": "finished"}

    monkeypatch.setattr(runner, "run_training", run_training)
    argv = ["experiment", "--preset", "smoke", "--seeds", "1", "--algos", "pdgn"]
    assert main([*argv, "--no-report", "--no-progress", "--out", str(out)]) == 0
    assert trained == [("map", True)]


def test_a_sweep_program_stored_with_map_resumes_with_it(tmp_path, monkeypatch):
    """run_sweep decides on its own: a fresh program starts with the plan's seed_axis, one whose
    directory was stored with "map" (before "auto") resumes with "map"."""
    header = {"axes": ["lr_critic"]}
    plan = sweep.plan("probe", "pdgn", "smoke", [0], [{"lr_critic": 1e-2}], {}, {}, header)
    program = plan.programs[0]
    trained = []

    def run_training(config, seeds, run_dir, resume, **_):
        trained.append((config.seed_axis, resume))
        return {"status": "finished"}

    monkeypatch.setattr(runner, "run_training", run_training)
    monkeypatch.setattr(sweep, "_split_program", lambda *args: None)  # no checkpoint to split
    quiet = dict(progress=False, log=lambda line: None)
    assert sweep.run_sweep(plan, tmp_path / "fresh", **quiet) == "finished"
    stored = dataclasses.replace(plan.points[0].config, seed_axis="map")
    prepare_run_dir(tmp_path / "old" / program.dir, stored, [0])
    assert sweep.run_sweep(plan, tmp_path / "old", **quiet) == "finished"
    assert plan.points[0].config.seed_axis == "auto"
    assert trained == [("auto", False), ("map", True)]
