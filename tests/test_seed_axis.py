"""`seed_axis`: the seeds' updates vmapped or mapped inside one program give the same training."""

import jax
import numpy as np
import pytest

from envs_jax.core import ConfigError
from pdgn_jax.config import resolve
from pdgn_jax.trainer import Trainer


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
