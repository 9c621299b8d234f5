"""Presets for Platform (Masson et al. 2016) with Bester, James & Konidaris 2019's protocol.

`paper` is their run script's defaults (cycraig/MP-DQN `run_platform_pdqn.py`): 20 000 training
episodes, one gradient step per env step after 500 transitions, then 1000 greedy evaluation
episodes per seed, whose mean return is the number reported. `quick` is a first look, `smoke`
seconds for tests. Their agents are `bester-mpdqn` (MP-DQN, the published 0.987) and
`bester-pdqn` (P-DQN); `pdqn` and `pdgn` are the P-DGN paper's learners (Gaussian parameter
head, Table 4 networks, step sizes and τ) on the same domain protocol (episodes, update schedule,
replay, batch, γ, ε), so a difference between the two P-DQNs is a difference of the learner.
"""

import json
from pathlib import Path

ALGORITHMS = ("bester-mpdqn", "bester-pdqn", "pdqn", "pdgn")
METRIC = ("test_reward", "return")

_PUBLISHED = json.loads((Path(__file__).with_name("pamdp_published.json")).read_text())

# What Bester et al. publish (experiments/pamdp_published.json: only MP-DQN's number could be
# found); the target is the issue's, fixed before any run: MP-DQN's mean over >= 10 seeds of the
# final mean return (1000 greedy episodes per seed) >= 0.95.
PAPER_TABLE = {
    "table": "results table (Platform)",
    "source": _PUBLISHED["source"],
    "episodes": _PUBLISHED["protocol"]["training_episodes"]["platform"],
    "runs": None,
    "digits": 3,
    "note": "Only MP-DQN's published mean could be found (experiments/pamdp_published.json).",
    "results": {k: v for k, v in _PUBLISHED["results"]["platform"].items() if isinstance(v, dict)},
    "targets": {"bester-mpdqn": {"mean_at_least": 0.95, "seeds": 10, "published": 0.987}},
}

# run_platform_pdqn.py's initial action-parameters [3, 10, 400] (run, hop, leap) in the
# parameter network's [−1, 1] units: 2 (x − low) / (high − low) − 1 with ranges 30, 720, 430
_INITIAL = tuple(2 * x / span - 1 for x, span in ((3.0, 30.0), (10.0, 720.0), (400.0, 430.0)))

DOMAIN = {  # the protocol every algorithm shares here
    "episodes": 20_000,
    "update_schedule": "step",
    "warmup_episodes": 0,
    "warmup_transitions": 500,  # initial_memory_threshold
    "batch_size": 128,
    "buffer_size": 10_000,  # replay_memory_size
    "gamma": 0.9,
    "reward_scale": 1.0,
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
    "lr_actor": 1e-4,  # learning_rate_actor_param
    "lr_schedule": "constant",
    "tau": 0.1,  # tau_actor
    "tau_actor": 0.001,  # tau_actor_param
    "max_grad_norm": 10.0,  # clip_grad
    "critic_hidden": (128,),  # layers
    "policy_hidden": (128,),
    "param_init": _INITIAL,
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
