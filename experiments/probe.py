"""Presets for the probe env (envs_jax/probe.py): a one-step bandit with a known optimum, used to
check that an algorithm learns the best kind and parameter, and with env override max_steps=2 a
bandit paid one step late, to check the bootstrapped value γ·2r*. Not a paper table."""

ALGORITHMS = ("pdgn", "pdqn", "dqn")

_BASE = {
    "warmup_episodes": 20,
    "epoch": 5,
    "batch_size": 64,
    "buffer_size": 5000,
    "lr_critic": 3e-3,
    "lr_actor": 1e-3,
    "lr_schedule": "constant",
    "eps_decay": 2e-3,
    "encoder_hidden": (16,),
    "encoder_out": 16,
    "conv_hidden": 16,
    "n_heads": 2,
    "policy_hidden": (32,),
    "critic_hidden": (32, 32),
    "eval_every": 50,
    "eval_episodes": 8,
    "chunk_episodes": 100,
    "ckpt_every": 100,
    "env_overrides": {},
}

PRESETS = {
    "paper": {**_BASE, "episodes": 600},
    "quick": {**_BASE, "episodes": 600},
    "smoke": {**_BASE, "episodes": 6, "warmup_episodes": 2, "eval_every": 3, "chunk_episodes": 3},
}
