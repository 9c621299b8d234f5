"""Every algorithm by name: the one list that the config validates against, the learner's
registry builds agents from, the help lists and the report names and orders (its columns follow
this order). Plain data, importable without JAX: the report reads it.

A new algorithm is a line here and, if it trains, an agent class registered under its `agent`
key in learner/registry.py.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    name: str
    display: str  # the report's name for it
    agent: str | None  # the agent class that runs it (learner/registry.py); None: reported only
    learns: bool = True  # False: a fixed policy, only evaluated
    kernels: bool = False  # relation kernels in the actor (P-DGN's; P-DQN's actor has none)
    trr: bool = False  # the TRR term of Eq. 4 (λ > 0; P-DGN-R is P-DGN with λ = 0)
    envs: tuple[str, ...] | None = None  # the envs it exists for (None: every env)


_ALL = (
    Algorithm("pdgn", "P-DGN", "param", kernels=True, trr=True),
    Algorithm("pdgn-r", "P-DGN-R", "param", kernels=True),
    Algorithm("pdqn", "P-DQN", "param"),
    Algorithm("dqn", "DQN", "dqn"),
    Algorithm("os-scripted", "OS-scripted", "scripted", learns=False, envs=("engagement",)),
    Algorithm("random", "Random", "random", learns=False),
    # spread's references (envs_jax/spread_scripted.py): the floor and a controller that does not
    # coordinate, read against in the learnability ladder (experiments/spread_ladder.py)
    Algorithm("still", "Stand still", "scripted", learns=False, envs=("spread",)),
    Algorithm(
        "nearest-landmark",
        "Nearest-landmark controller",
        "scripted",
        learns=False,
        envs=("spread",),
    ),
    # Bester, James & Konidaris 2019's P-DQN and MP-DQN (agents_bester.py; docs/design.md): their
    # deterministic parameter network, inverting gradients and exploration, not the P-DGN
    # paper's Gaussian-head P-DQN baseline (`pdqn`)
    Algorithm("bester-pdqn", "P-DQN (Bester)", "bester"),
    Algorithm("bester-mpdqn", "MP-DQN (Bester)", "bester"),
    # cycraig/MP-DQN's own PyTorch code, run by benchmarks/pamdp_original.py into run directories
    # of our format (docs/pamdp-original.md): reported like any algorithm, never trained here;
    # its P-DQN (--algo pdqn), two ablations of its loop (--act-after-update,
    # --time-limit-bootstraps), its agent and loop on our env (--our-env, --our-env64) and our
    # agent in its loop (--our-agent)
    Algorithm("original-mpdqn", "MP-DQN (original code)", None),
    Algorithm("original-pdqn", "P-DQN (original code)", None),
    Algorithm("original-mpdqn-act-after", "MP-DQN (original, acting after the update)", None),
    Algorithm("original-mpdqn-tl-boot", "MP-DQN (original, time limit bootstraps)", None),
    Algorithm("original-mpdqn-our-env", "MP-DQN (original, on our env)", None),
    Algorithm("original-mpdqn-our-env64", "MP-DQN (original, on our env in float64)", None),
    Algorithm("original-mpdqn-our-agent", "MP-DQN (ours, in the original's loop)", None),
    Algorithm(
        "original-mpdqn-our-agent-their-init", "MP-DQN (ours from their weights, their loop)", None
    ),
)
ALGORITHMS = {a.name: a for a in _ALL}
# what `pdgn train --algo` takes
TRAINABLE = tuple(a.name for a in _ALL if a.agent is not None)


def display_name(algo: str) -> str:
    return ALGORITHMS[algo].display if algo in ALGORITHMS else algo
