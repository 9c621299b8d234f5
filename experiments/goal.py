"""Presets for Robot Soccer Goal (Masson et al. 2016) with Bester, James & Konidaris 2019's
protocol.

`paper` is their run script's defaults (cycraig/MP-DQN `run_goal_pdqn.py`): 20 000 training
episodes, one gradient step per env step after 128 transitions, rewards scaled by 1/50 for
learning, then 1000 greedy evaluation episodes per seed; the number reported is P(goal), the
share of those episodes that score (their P(S): return == 50). `quick` is a first look, `smoke`
seconds for tests (experiments/bester_protocol.py). `pdqn` and `pdgn` are the P-DGN paper's
learners on the same domain protocol (see experiments/platform.py), and `ladder` and `tuned`
are Platform's (docs/diagnosis-pamdp.md).
"""

from experiments.bester_protocol import presets, published_table

ALGORITHMS = ("bester-mpdqn", "bester-pdqn", "pdqn", "pdgn")
METRIC = ("test_success", "P(goal)")
# the target: MP-DQN's mean final P(goal) over >= 10 seeds >= 0.70 (published 0.789)
PAPER_TABLE = published_table("goal", "Robot Soccer Goal", 0.70)

# run_goal_pdqn.py's pass-through layer (scale_actions=True), in the parameter network's [−1, 1]
# units on the 17 scaled features: kick-to x, y follow the ball (features 10, 11) and the
# keeper direction (14, 15); the shots start at the goal's far corners.
_W = [[0.0] * 17 for _ in range(4)]
_W[0][10], _W[0][14] = 0.5, 0.0625
_W[1][11], _W[1][15] = 0.8333333333333334, 0.1111111111111111
PARAM_INIT = (-0.375, 0.0, 0.857346647646219686, -0.857346647646219686)
PARAM_INIT_WEIGHTS = tuple(tuple(row) for row in _W)

PRESETS = presets(
    domain={
        "warmup_transitions": 128,  # initial_memory_threshold
        "buffer_size": 20_000,  # replay_memory_size
        "gamma": 0.95,
        "reward_scale": 1.0 / 50.0,
    },
    learner={
        "lr_actor": 1e-5,  # learning_rate_actor_param
        "max_grad_norm": 1.0,  # clip_grad
        "critic_hidden": (256,),  # layers
        "policy_hidden": (256,),
        "q_out_init_std": 1e-5,  # output_layer_init_std of both networks
        "param_out_init_std": 1e-5,
        "param_init": PARAM_INIT,
        "param_init_weights": PARAM_INIT_WEIGHTS,
    },
)
