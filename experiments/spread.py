"""Presets for the modified simple spread (paper §4.2, Table 4 -> Table 5).

`paper` is Table 4 as printed (plus the SPEC's decisions where the paper is silent). The others
depart from it only to fit a 2-core CPU; each departure is listed where it is made.
"""

ALGORITHMS = ("pdgn", "pdqn", "dqn")  # the columns of Table 5
# env settings that change only what the agents observe (the report keeps the paper's scale)
OBSERVATION_SETTINGS = ("landmark_order", "observed_landmarks")

# Table 5 as published: final test reward of 5 runs of 5000 episodes each; `pdgn report` sets it
# beside ours. tests/test_report.py checks it against experiments/paper_tables.json.
PAPER_TABLE = {
    "table": "Table 5",
    "episodes": 5000,
    "results": {
        "pdgn": dict(mean=-25.49, std=1.69, best=-22.79, median=-25.85, worst=-27.29),
        "pdqn": dict(mean=-26.88, std=0.75, best=-26.09, median=-26.78, worst=-28.03),
        "dqn": dict(mean=-32.15, std=3.35, best=-29.68, median=-30.81, worst=-38.65),
    },
}

PAPER = {
    "episodes": 5000,
    "warmup_episodes": 800,
    "epoch": 5,
    "batch_size": 512,
    "buffer_size": 100_000,
    "lr_critic": 1e-2,
    "lr_actor": 1e-3,
    "eps_start": 1.0,
    "eps_decay": 2e-4,
    "eps_end": 0.1,
    "gamma": 0.9,
    "tau": 0.01,
    "trr_lambda": 0.03,
    "n_heads": 8,
    # §4.2: encoder 18→32→64, conv 64→64 (64 hidden), policy 192→1024→256→5, critic 23→256,128,256→5
    "encoder_hidden": (32,),
    "encoder_out": 64,
    "conv_hidden": 64,
    "n_conv": 2,
    "policy_hidden": (1024, 256),
    "critic_hidden": (256, 128, 256),
    "env_overrides": {},  # Table 4's env settings are the spread env's defaults
}

# Bester, James & Konidaris 2019's own recipe (experiments/bester_protocol.py's LEARNER and
# their Platform networks): one gradient step per env step once 500 transitions are held,
# constant step sizes 1e-3 / 1e-4, τ 0.1 / 0.001, one hidden layer of 128.
BESTER_ON_SPREAD = {
    "update_schedule": "step",
    "warmup_episodes": 0,
    "warmup_transitions": 500,
    "lr_critic": 1e-3,
    "lr_actor": 1e-4,
    "lr_schedule": "constant",
    "tau": 0.1,
    "tau_actor": 0.001,
    "max_grad_norm": 10.0,
    "critic_hidden": (128,),
    "policy_hidden": (128,),
}
# A fixed reference (stand still, the nearest-landmark controller): one episode, then its final
# evaluation on 1000 greedy episodes per seed.
LADDER_REFERENCE = {
    "episodes": 1,
    "warmup_episodes": 0,
    "eval_every": 1,
    "final_eval_episodes": 1000,
    "chunk_episodes": 1,
    "ckpt_every": 1,
}

# What `tuned` and `ladder` share: batch, evaluations (a seed's final number is the mean of 100
# greedy episodes after training: the 10-episode evaluations swing by ±3 points, they are kept
# for the curves) and each algorithm's recipe.
_RECIPE = {
    "batch_size": 128,
    "eval_every": 25,
    "final_eval_episodes": 100,
    "chunk_episodes": 25,
    "algo_overrides": {
        # multipass: Q_k sees kind k's parameter only (the diagnosis' first finding)
        "pdgn": {"multipass": True, "lr_critic": 1e-3, "lr_actor": 1e-4},
        "pdqn": {"multipass": True, "lr_critic": 1e-3, "lr_actor": 1e-4},
        "dqn": {"lr_critic": 3e-4},
        "bester-mpdqn": BESTER_ON_SPREAD,
        "still": LADDER_REFERENCE,
        "nearest-landmark": LADDER_REFERENCE,
    },
}

PRESETS = {
    "paper": PAPER,
    # About 45 minutes for 5 seeds of P-DGN, P-DQN and DQN on a 2-core CPU (docs/results.md has
    # the measured time). Same env, networks, step sizes, γ, τ, λ and heads as the paper; shorter:
    "quick": {
        **PAPER,
        "episodes": 2500,  # paper 5000
        "warmup_episodes": 400,  # paper 800: the same 16 % of the run collected before learning
        "batch_size": 128,  # paper 512: a quarter of the update cost
        "eps_decay": 4e-4,  # ε reaches 0.1 at 90 % of the run, as 2e-4 does over 5000
        "lr_kappa": 5000.0,  # half the paper's updates: the step sizes decay over the same share
        "eval_every": 25,
        "chunk_episodes": 25,
        "ckpt_every": 250,
    },
    # The recipe of docs/diagnosis-spread.md (issue 18's ladder): the quick preset's networks, γ,
    # τ, λ, heads and batch on a 1000-episode schedule scaled as quick's is (warm-up 20 %, ε
    # reaching 0.1 at 90 %, κ = 2 × episodes), with
    # - each agent's two nearest landmarks, nearest first, in its observation (the ladder's
    #   finding: with the landmarks in the env's order no learner learns to pick its nearest one;
    #   the choice of 2, not 1 or 5, was made with DQN on seeds 0-2, 600 episodes);
    # - MP-DQN's multi-pass critic for the parametrised learners and each algorithm's best step
    #   sizes (the sweeps of docs/diagnosis-spread.md, 4 points × 2 seeds at 750 episodes);
    # - Bester et al.'s MP-DQN with its own recipe, and the final number of a seed the mean of
    #   100 greedy episodes; the references evaluated on 1000.
    "tuned": {
        **PAPER,
        **_RECIPE,
        "episodes": 1000,  # quick 2500, paper 5000
        "warmup_episodes": 200,
        "eps_decay": 1e-3,  # ε reaches 0.1 at episode 900
        "lr_kappa": 2000.0,
        "ckpt_every": 250,
        "env_overrides": {"landmark_order": "nearest", "observed_landmarks": 2},
    },
    # The learnability ladder's budget (experiments/spread_ladder.py, docs/diagnosis-spread.md):
    # the same recipe on a 600-episode screening schedule, in the paper's observation (the
    # ladder's `--set env.…` gives it another).
    "ladder": {
        **PAPER,
        **_RECIPE,
        "episodes": 600,
        "warmup_episodes": 120,
        "eps_decay": 1 / 540,  # ε reaches 0.1 at episode 486 (81 % of the run)
        "lr_kappa": 1200.0,
        "ckpt_every": 300,
    },
    "smoke": {
        **PAPER,
        # seconds, for tests: tiny networks and budget
        "episodes": 6,
        "warmup_episodes": 2,
        "epoch": 2,
        "batch_size": 8,
        "buffer_size": 500,
        "eps_decay": 0.1,
        "encoder_hidden": (8,),
        "encoder_out": 8,
        "conv_hidden": 8,
        "n_heads": 2,
        "policy_hidden": (16,),
        "critic_hidden": (16,),
        "eval_every": 3,
        "eval_episodes": 2,
        "chunk_episodes": 3,
        "ckpt_every": 3,
    },
}
