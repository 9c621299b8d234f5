"""Algorithm names → agent classes: each algorithm of `pdgn_jax.algorithms` names the class
that runs it (`Algorithm.agent`), found here. The one place the learner's agent classes are
gathered: the trainer builds its agent through `make_agent`, and no agent module imports another
(their shared parts are exploration.py, losses.py, networks.py, schedules.py)."""

from __future__ import annotations

from pdgn_jax.algorithms import ALGORITHMS
from pdgn_jax.config import TrainConfig
from pdgn_jax.learner.agents import DQNAgent, ParamAgent, RandomAgent, ScriptedAgent
from pdgn_jax.learner.agents_bester import BesterAgent

AGENTS = {
    "param": ParamAgent,
    "dqn": DQNAgent,
    "bester": BesterAgent,
    "scripted": ScriptedAgent,
    "random": RandomAgent,
}


def agent_class(algo: str) -> type:
    """The agent class of algorithm `algo` (a trainable or fixed one, not a reported-only one)."""
    return AGENTS[ALGORITHMS[algo].agent]


def make_agent(config: TrainConfig, env):
    return agent_class(config.algo)(config, env)
