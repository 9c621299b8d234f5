"""Presets for target engagement (paper §4.1, Table 2 -> Table 3).

`paper` is Table 2 as printed (plus the SPEC's decisions where the paper is silent). The others
shrink the problem to fit a 2-core CPU; each departure is listed where it is made.
"""

ALGORITHMS = ("pdgn", "pdgn-r", "pdqn", "dqn", "os-scripted")  # Table 3 + the classical baseline

# Table 3 as published: final test reward of 5 runs of 18 000 episodes each; `pdgn report` sets
# it beside ours. tests/test_report.py checks it against experiments/paper_tables.json.
PAPER_TABLE = {
    "table": "Table 3",
    "episodes": 18000,
    "results": {
        "pdgn": dict(mean=-276.81, std=47.96, best=-215.62, median=-281.91, worst=-333.35),
        "pdgn-r": dict(mean=-498.10, std=82.41, best=-406.17, median=-494.84, worst=-623.81),
        "pdqn": dict(mean=-1512.91, std=671.16, best=-390.05, median=-1452.45, worst=-2214.00),
        "dqn": dict(mean=-1401.83, std=1348.70, best=-173.96, median=-968.22, worst=-4029.81),
    },
}

PAPER = {
    "episodes": 18_000,
    "warmup_episodes": 250,
    "epoch": 5,
    "batch_size": 512,
    "buffer_size": 100_000,
    # each observation kept once: 1.25 frames per transition (3.2 -> 2.0 GiB per seed, results
    # unchanged). Enough here: an episode stores >= 15 steps (900 target HP, <= 60 hits per
    # step) in <= 3 runs (mission rallies), at most 1/5 run per step (replay_memory.md)
    "replay_min_run": 4,
    "lr_critic": 5e-3,
    "lr_actor": 5e-4,
    "eps_start": 1.0,
    "eps_decay": 1e-4,
    "eps_end": 0.1,
    "gamma": 0.9,
    "tau": 0.01,
    "trr_lambda": 0.03,
    "n_heads": 8,
    # §4.1.3: encoder 65→512→128, conv 128→128 (128 hidden), policy 384→1024→256→3,
    # critic 68→256,512,512,512,256,128→3
    "encoder_hidden": (512,),
    "encoder_out": 128,
    "conv_hidden": 128,
    "n_conv": 2,
    "policy_hidden": (1024, 256),
    "critic_hidden": (256, 512, 512, 512, 256, 128),
    "eval_every": 50,
    "eval_episodes": 4,
    "chunk_episodes": 10,
    "ckpt_every": 250,
    "env_overrides": {},  # Table 2's simulation settings are the engagement env's defaults
}

# A smaller engagement that a 2-core CPU trains in about an hour for 5 seeds of every algorithm:
# 15 UAVs (5 per type) against 3 targets with HP and demand scaled down with N, 200 steps, and
# networks and batch a quarter of the paper's width. Still hybrid, still dynamic topology.
_SMALL_ENV = {
    "num_agents": 15,
    "target_hp": (50, 20, 20),
    "demand": (3, 4, 5),
    "num_obstacles": 2,
    "map_size": 30.0,
    "max_steps": 200,
    "target_spawn_dist": 10.0,  # 15 m leaves no room for targets on a 30 m map
}

PRESETS = {
    "paper": PAPER,
    "quick": {
        **PAPER,
        "episodes": 1500,  # paper 18 000
        "warmup_episodes": 50,
        "batch_size": 64,  # paper 512 (each transition holds all N agents)
        "buffer_size": 20_000,
        "eps_decay": 6e-4,  # ε reaches 0.1 at 90 % of the run, as 1e-4 does over 9000 episodes
        "lr_kappa": 2000.0,
        "encoder_hidden": (128,),
        "encoder_out": 32,
        "conv_hidden": 32,
        "policy_hidden": (256, 64),
        "critic_hidden": (128, 128, 64),
        "eval_every": 50,
        "eval_episodes": 4,
        "chunk_episodes": 10,
        "ckpt_every": 100,
        "env_overrides": _SMALL_ENV,
    },
    "smoke": {
        **PAPER,
        # seconds, for tests: a tiny engagement and tiny networks
        "episodes": 4,
        "warmup_episodes": 2,
        "epoch": 2,
        "batch_size": 4,
        "buffer_size": 200,
        "eps_decay": 0.2,
        "encoder_hidden": (8,),
        "encoder_out": 8,
        "conv_hidden": 8,
        "n_heads": 2,
        "policy_hidden": (16,),
        "critic_hidden": (16,),
        "eval_every": 2,
        "eval_episodes": 1,
        "chunk_episodes": 2,
        "ckpt_every": 2,
        "env_overrides": {
            "num_agents": 6,
            "target_hp": (3, 2),
            "num_targets": 2,
            "demand": (1, 2),
            "num_obstacles": 1,
            "map_size": 20.0,
            "max_steps": 20,
        },
    },
}
