"""The learner ladder on Platform (issue 19, docs/diagnosis-pamdp.md): from Bester et al.'s
P-DQN with their recipe (`bester-pdqn`, which learns) to the P-DGN paper's P-DQN (`pdqn`, which
stalls), one ingredient per rung, on the same domain protocol (experiments/bester_protocol.py:
one gradient step per env step, replay, batch 128, γ, ε) and the `ladder` preset's 5000 episodes.

The main path changes one thing at a time, each rung on top of the one it comes `from`; the side
rungs (from `bester`) split the last step, the parameter head, into its parts; the last three
add the multi-pass critic (Bester's MP-DQN, which learns) to Bester's learner, to the paper's
P-DQN, and then P-DGN's relation kernels and TRR. The report reads
every rung against the rung it comes from: the change of the mean final return, its bootstrap
CI, and a two-sided Mann–Whitney p; an ingredient *costs* when p < 0.05 and the mean falls (the
rule, fixed before any run). Plain data, importable without JAX.

    make ladder LADDER=platform SEEDS=5   # pdgn ladder --env platform --seeds 5
"""

ENV = "platform"
LEARNERS = ("bester-pdqn", "bester-mpdqn", "pdqn", "pdgn")
REFERENCES = ()  # the measure is the return itself (0 = nothing, 1 = the goal reached)
PRESET = "ladder"

# the P-DGN paper's settings (Table 4 and §3.4.4; pdgn_jax/config.py's defaults)
_PAPER_LR = {"lr_critic": 1e-2, "lr_actor": 1e-3}
_PAPER_TAU = {"tau": 0.01, "tau_actor": 0.01}
# Table 4's widths on Bester's networks: the Q-network as the critic; the parameter network as
# the actor's encoder (32 → 64) and policy trunk (1024, 256) one after the other
_PAPER_WIDTHS = {"critic_hidden": (256, 128, 256), "policy_hidden": (32, 64, 1024, 256)}
# Bester's optimisation on the P-DGN paper's learner: their step sizes, constant, their Q-network's
# τ (ParamAgent has one τ for both networks), their 128-wide networks (obs → 128 → the head)
_BESTER_ON_PDQN = {
    "lr_critic": 1e-3,
    "lr_actor": 1e-4,
    "lr_schedule": "constant",
    "tau": 0.1,
    "critic_hidden": (128,),
    "encoder_hidden": (),
    "encoder_out": 128,
    "policy_hidden": (),
}

# the paper's optimisation on Bester's 128-wide networks
_SMALL = {k: _BESTER_ON_PDQN[k] for k in ("critic_hidden", "encoder_hidden", "encoder_out")}
_SMALL["policy_hidden"] = ()

# name -> the rung: what changes, the rung it comes from, its algorithm and settings (`set`, as
# --set; `env`, env settings). In order: the main path, then the side rungs.
RUNGS = {
    "bester": {"does": "Bester's P-DQN, their recipe", "algo": "bester-pdqn"},
    "lr": {
        "does": "+ the paper's step sizes (1e-2 / 1e-3, constant)",
        "from": "bester",
        "algo": "bester-pdqn",
        "set": {**_PAPER_LR},
    },
    "lr-decay": {
        "does": "+ their Robbins–Monro decay (κ = 10 000)",
        "from": "lr",
        "algo": "bester-pdqn",
        "set": {**_PAPER_LR, "lr_schedule": "robbins_monro"},
    },
    "tau": {
        "does": "+ the paper's τ = 0.01 for both networks",
        "from": "lr-decay",
        "algo": "bester-pdqn",
        "set": {**_PAPER_LR, "lr_schedule": "robbins_monro", **_PAPER_TAU},
    },
    "widths": {
        "does": "+ Table 4's widths",
        "from": "tau",
        "algo": "bester-pdqn",
        "set": {**_PAPER_LR, "lr_schedule": "robbins_monro", **_PAPER_TAU, **_PAPER_WIDTHS},
    },
    "pdqn": {
        "does": "the paper's P-DQN: + its Gaussian head, sampled actor loss and exploration",
        "from": "widths",
        "algo": "pdqn",
    },
    # the head's parts, each alone on Bester's recipe
    "no-pass-through": {
        "does": "Bester's, without the pass-through initialisation of the parameters",
        "from": "bester",
        "algo": "bester-pdqn",
        "set": {"param_init": ()},
    },
    "no-ou": {
        "does": "Bester's, uniform parameters on ε events and no OU noise",
        "from": "bester",
        "algo": "bester-pdqn",
        "set": {"ou_noise": False},
    },
    "pdqn-bester-opt": {
        "does": "the paper's P-DQN with Bester's step sizes, τ 0.1 and 128 widths",
        "from": "bester",
        "algo": "pdqn",
        "set": {**_BESTER_ON_PDQN},
    },
    # the critic: one pass over every kind's parameters (P-DQN) or one masked pass per kind
    # (MP-DQN), on Bester's learner and on the paper's
    "mpdqn": {
        "does": "Bester's MP-DQN, their recipe: + the multi-pass Q-network",
        "from": "bester",
        "algo": "bester-mpdqn",
    },
    "pdqn-multipass": {
        "does": "the paper's P-DQN + the multi-pass critic",
        "from": "pdqn",
        "algo": "pdqn",
        "set": {"multipass": True},
    },
    "pdgn-multipass": {
        "does": "P-DGN (relation kernels over N = 1, TRR) + the multi-pass critic",
        "from": "pdqn-multipass",
        "algo": "pdgn",
        "set": {"multipass": True},
    },
    # the paper's learners on the paper's optimisation with Bester's 128-wide networks, and on
    # Bester's optimisation
    "pdqn-small": {
        "does": "the paper's P-DQN (head, step sizes, decay, τ) on 128-wide networks",
        "from": "tau",
        "algo": "pdqn",
        "set": {**_SMALL},
    },
    "pdgn-small": {
        "does": "P-DGN (relation kernels over N = 1, TRR) on 128-wide networks",
        "from": "pdqn-small",
        "algo": "pdgn",
        "set": {**_SMALL},
    },
    "pdgn-bester-opt": {
        "does": "P-DGN (relation kernels over N = 1, TRR) with Bester's optimisation",
        "from": "pdqn-bester-opt",
        "algo": "pdgn",
        "set": {**_BESTER_ON_PDQN},
    },
    "pdgn-bester-opt-multipass": {
        "does": "P-DGN with Bester's optimisation + the multi-pass critic",
        "from": "pdgn-bester-opt",
        "algo": "pdgn",
        "set": {**_BESTER_ON_PDQN, "multipass": True},
    },
    # the Goal ladder's mean penalty (mean_reg · mean(μ²) on the pre-squash mean), here
    "pdqn-small-mean-reg": {
        "does": "the paper's P-DQN on 128-wide networks + a 1e-3 penalty on the pre-squash mean",
        "from": "pdqn-small",
        "algo": "pdqn",
        "set": {**_SMALL, "mean_reg": 1e-3},
    },
    "pdgn-small-mean-reg": {
        "does": "P-DGN on 128-wide networks + a 1e-3 penalty on the pre-squash mean",
        "from": "pdgn-small",
        "algo": "pdgn",
        "set": {**_SMALL, "mean_reg": 1e-3},
    },
}
TARGET = None  # no target on the ladder: it measures; the tuned preset carries the targets
