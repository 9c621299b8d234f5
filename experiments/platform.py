"""Presets for Platform (Masson et al. 2016) with Bester, James & Konidaris 2019's protocol.

`paper` is their run script's defaults (cycraig/MP-DQN `run_platform_pdqn.py`): 20 000 training
episodes, one gradient step per env step after 500 transitions, then 1000 greedy evaluation
episodes per seed, whose mean return is the number reported. `quick` is a first look, `smoke`
seconds for tests (experiments/bester_protocol.py). Their agents are `bester-mpdqn` (MP-DQN, the
published 0.987) and `bester-pdqn` (P-DQN); `pdqn` and `pdgn` are the P-DGN paper's learners
(Gaussian parameter head, Table 4 networks, step sizes and τ) on the same domain protocol
(episodes, update schedule, replay, batch, γ, ε), so a difference between the two P-DQNs is a
difference of the learner. `ladder` (5000 episodes) is the learner ladder's budget
(experiments/platform_ladder.py); `tuned` gives the paper's learners Bester's widths, what that
ladder found (docs/diagnosis-pamdp.md).
"""

from experiments.bester_protocol import presets, published_table

ALGORITHMS = ("bester-mpdqn", "bester-pdqn", "pdqn", "pdgn")
METRIC = ("test_reward", "return")
# the target: MP-DQN's mean final return over >= 10 seeds >= 0.95 (published 0.987)
PAPER_TABLE = published_table("platform", "Platform", 0.95)

# run_platform_pdqn.py's initial action-parameters [3, 10, 400] (run, hop, leap) in the
# parameter network's [−1, 1] units: 2 (x − low) / (high − low) − 1 with ranges 30, 720, 430
_INITIAL = tuple(2 * x / span - 1 for x, span in ((3.0, 30.0), (10.0, 720.0), (400.0, 430.0)))

PRESETS = presets(
    domain={
        "warmup_transitions": 500,  # initial_memory_threshold
        "buffer_size": 10_000,  # replay_memory_size
        "gamma": 0.9,
        "reward_scale": 1.0,
    },
    learner={
        "lr_actor": 1e-4,  # learning_rate_actor_param
        "max_grad_norm": 10.0,  # clip_grad
        "critic_hidden": (128,),  # layers
        "policy_hidden": (128,),
        "param_init": _INITIAL,  # the pass-through bias; its weights are zeros
    },
)
