"""The learnability ladder on the modified simple spread (issue 18, docs/diagnosis-spread.md).

Each rung is a smaller version of the paper's task, from one agent steering to one landmark up
to the paper's five agents and five landmarks; every learner (LEARNERS) trains on every rung
with the same recipe (experiments/spread.py's `ladder` preset), beside two fixed references
(REFERENCES: standing still and the nearest-landmark controller, evaluated on 1000 episodes per
seed). The report reads each learner on each rung as the controller's share of the gap,
g = (R − R_still) / (R_ctrl − R_still): 0 is standing still, 1 the controller. Plain data,
importable without JAX.

    make ladder SEEDS=3          # pdgn ladder --seeds 3 (--env spread, --out runs/spread-ladder)
"""

ENV = "spread"
LEARNERS = ("pdgn", "pdqn", "dqn", "bester-mpdqn")
REFERENCES = ("still", "nearest-landmark")  # g = 0 and g = 1
PRESET = "ladder"

_LOCAL = {"w_base": 0.0, "w_local": 1.0}  # the reward: minus my distance to my nearest landmark
# name -> the rung: what it asks of a learner, its env settings (experiments/<env>_ladder.py's
# format: pdgn_jax/commands/ladder.py); in order, each one step up
RUNGS = {
    "a1-l1": {
        "does": "steer to one landmark (paper reward mix)",
        "env": {"num_agents": 1, "num_landmarks": 1},
    },
    "a1-l2-local": {
        "does": "pick the nearer of two",
        "env": {"num_agents": 1, "num_landmarks": 2, **_LOCAL},
    },
    "a1-l5-local": {
        "does": "pick the nearest of five",
        "env": {"num_agents": 1, "num_landmarks": 5, **_LOCAL},
    },
    "a5-l5-local": {
        "does": "five agents, each its own nearest landmark (collisions push)",
        "env": {**_LOCAL},
    },
    "paper": {"does": "the paper's spread: cover every landmark, avoid collisions", "env": {}},
}
# the target, fixed before any run: P-DGN's g >= 0.8 on every rung
TARGET = {"algo": "pdgn", "g_at_least": 0.8}
