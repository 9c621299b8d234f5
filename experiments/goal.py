"""Presets for Robot Soccer Goal (Masson et al. 2016) with Bester, James & Konidaris 2019's
protocol.

`paper` is their run script's defaults (cycraig/MP-DQN `run_goal_pdqn.py`): 20 000 training
episodes, one gradient step per env step after 128 transitions, rewards scaled by 1/50 for
learning, then 1000 greedy evaluation episodes per seed; the number reported is P(goal), the
share of those episodes that score (their P(S): return == 50). `quick` is a first look, `smoke`
seconds for tests. `pdqn` and `pdgn` are the P-DGN paper's learners on the same domain protocol
(see experiments/platform.py).
"""

import json
from pathlib import Path

ALGORITHMS = ("bester-mpdqn", "bester-pdqn", "pdqn", "pdgn")
METRIC = ("test_success", "P(goal)")

_PUBLISHED = json.loads((Path(__file__).with_name("pamdp_published.json")).read_text())

# The target is the issue's, fixed before any run: MP-DQN's mean over >= 10 seeds of the final
# P(goal) (1000 greedy episodes per seed) >= 0.70 (published 0.789).
PAPER_TABLE = {
    "table": "results table (Robot Soccer Goal)",
    "source": _PUBLISHED["source"],
    "episodes": _PUBLISHED["protocol"]["training_episodes"]["goal"],
    "runs": None,
    "digits": 3,
    "note": "Only MP-DQN's published P(goal) could be found (experiments/pamdp_published.json).",
    "results": {k: v for k, v in _PUBLISHED["results"]["goal"].items() if isinstance(v, dict)},
    "targets": {"bester-mpdqn": {"mean_at_least": 0.70, "seeds": 10, "published": 0.789}},
}

# run_goal_pdqn.py's pass-through layer (scale_actions=True), in the parameter network's [−1, 1]
# units on the 17 scaled features: kick-to x, y follow the ball (features 10, 11) and the keeper
# direction (14, 15); the shots start at the goal's far corners.
_W = [[0.0] * 17 for _ in range(4)]
for col, kx, ky in ((10, 0.5, 0.0), (11, 0.0, 0.8333333333333333), (14, 0.0625, 0.0)):
    _W[0][col], _W[1][col] = kx, ky
_W[1][15] = 0.1111111111111111
PARAM_INIT = (-0.375, 0.0, 0.857346647646219686, -0.857346647646219686)
PARAM_INIT_WEIGHTS = tuple(tuple(row) for row in _W)

DOMAIN = {  # the protocol every algorithm shares here
    "episodes": 20_000,
    "update_schedule": "step",
    "warmup_episodes": 0,
    "warmup_transitions": 128,  # initial_memory_threshold
    "batch_size": 128,
    "buffer_size": 20_000,  # replay_memory_size
    "gamma": 0.95,
    "reward_scale": 1.0 / 50.0,
    "eps_start": 1.0,
    "eps_decay": 0.99 / 1000,  # linear over epsilon_steps = 1000 episodes ...
    "eps_end": 0.01,  # ... to epsilon_final
    "eval_every": 500,
    "eval_episodes": 20,
    "final_eval_episodes": 1000,  # evaluation_episodes
    "chunk_episodes": 500,
    "ckpt_every": 2000,
    "env_overrides": {},
}

BESTER = {  # the learner of their run script
    "lr_critic": 1e-3,  # learning_rate_actor (their Q-network is the "actor")
    "lr_actor": 1e-5,  # learning_rate_actor_param
    "lr_schedule": "constant",
    "tau": 0.1,  # tau_actor
    "tau_actor": 0.001,  # tau_actor_param
    "max_grad_norm": 1.0,  # clip_grad
    "critic_hidden": (256,),  # layers
    "policy_hidden": (256,),
    "q_out_init_std": 1e-5,  # output_layer_init_std of both networks
    "param_out_init_std": 1e-5,
    "param_init": PARAM_INIT,
    "param_init_weights": PARAM_INIT_WEIGHTS,
}

PAPER = {
    **DOMAIN,
    "algo_overrides": {"bester-mpdqn": BESTER, "bester-pdqn": BESTER},
}

PRESETS = {
    "paper": PAPER,
    "quick": {
        **PAPER,
        "episodes": 3000,  # theirs 20 000: a first look at the learning curves
        "eval_every": 250,
        "final_eval_episodes": 200,
        "chunk_episodes": 250,
        "ckpt_every": 1000,
    },
    "smoke": {
        **PAPER,
        "episodes": 6,
        "warmup_transitions": 8,
        "batch_size": 8,
        "buffer_size": 200,
        "encoder_hidden": (8,),
        "encoder_out": 8,
        "conv_hidden": 8,
        "n_heads": 2,
        "policy_hidden": (16,),
        "critic_hidden": (16,),
        "eval_every": 3,
        "eval_episodes": 2,
        "final_eval_episodes": 3,
        "chunk_episodes": 3,
        "ckpt_every": 3,
        "algo_overrides": {
            a: {**BESTER, "critic_hidden": (16,), "policy_hidden": (16,)}
            for a in ("bester-mpdqn", "bester-pdqn")
        },
    },
}
