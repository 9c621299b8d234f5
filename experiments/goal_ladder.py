"""The learner ladder on Robot Soccer Goal (issue 19, docs/diagnosis-pamdp.md): from Bester et
al.'s agents with their recipe (`bester-mpdqn` and `bester-pdqn`, which learn Goal) to the P-DGN
paper's P-DQN (`pdqn`, P(goal) 0.05 at 3000 episodes) and P-DGN (0.002), one ingredient per rung,
on the same domain protocol (experiments/bester_protocol.py) and the `quick` preset's 3000
episodes, where our MP-DQN has P(goal) 0.58 over 10 seeds.

Goal's recipe differs from Platform's in two ways the rungs test first: the parameter network's
step size is 1e-5 (Platform 1e-4; the paper 1e-3), and the pass-through layer is a whole linear
map of the state (experiments/goal.py: the kick follows the ball, the shots start at the goal's
far corners), not a bias. The report reads every rung against the rung it comes from, with the
rule of experiments/platform_ladder.py (costs: p < 0.05 and the mean falls). Plain data.

    make ladder LADDER=goal SEEDS=5   # pdgn ladder --env goal --seeds 5
"""

from experiments.goal import PRESETS

ENV = "goal"
LEARNERS = ("bester-pdqn", "bester-mpdqn", "pdqn", "pdgn")
REFERENCES = ()  # the measure is P(goal) itself
PRESET = "quick"

_BESTER = PRESETS["paper"]["algo_overrides"]["bester-pdqn"]  # their Goal learner
_PAPER_LR = {"lr_critic": 1e-2, "lr_actor": 1e-3}  # Table 4
# Bester's Goal optimisation on the P-DGN paper's learner: their step sizes, constant, their
# Q-network's τ and clipping (ParamAgent has one τ), their 256-wide networks (obs → 256 → head)
_BESTER_ON_PDQN = {
    "lr_critic": _BESTER["lr_critic"],
    "lr_actor": _BESTER["lr_actor"],
    "lr_schedule": "constant",
    "tau": _BESTER["tau"],
    "max_grad_norm": _BESTER["max_grad_norm"],
    "critic_hidden": _BESTER["critic_hidden"],
    "encoder_hidden": (),
    "encoder_out": _BESTER["policy_hidden"][0],
    "policy_hidden": (),
}
# the paper's optimisation (its defaults) on Bester's widths: the tuned preset's networks
_WIDE = {k: _BESTER_ON_PDQN[k] for k in ("critic_hidden", "encoder_hidden", "encoder_out")}
_WIDE["policy_hidden"] = ()
# Bester's pass-through layer on the paper's Gaussian head (learner/pass_through.py): its mode
# starts at their initial parameters, its mean's output kernel at their N(0, 1e-5²)
_PASS_THROUGH = {k: _BESTER[k] for k in ("param_init", "param_init_weights", "param_out_init_std")}

RUNGS = {
    "bester": {"does": "Bester's P-DQN, their Goal recipe", "algo": "bester-pdqn"},
    "mpdqn": {
        "does": "Bester's MP-DQN, their recipe: + the multi-pass Q-network",
        "from": "bester",
        "algo": "bester-mpdqn",
    },
    "no-pass-through": {
        "does": "Bester's P-DQN without the pass-through layer (W = 0, b = 0)",
        "from": "bester",
        "algo": "bester-pdqn",
        "set": {"param_init": (), "param_init_weights": ()},
    },
    "lr": {
        "does": "Bester's P-DQN with the paper's step sizes (1e-2 / 1e-3, constant)",
        "from": "bester",
        "algo": "bester-pdqn",
        "set": {**_PAPER_LR},
    },
    "pdqn-bester-opt": {
        "does": "the paper's P-DQN head (no pass-through) with Bester's Goal optimisation",
        "from": "bester",
        "algo": "pdqn",
        "set": {**_BESTER_ON_PDQN},
    },
    "pdqn-wide": {
        "does": "the paper's P-DQN (head, step sizes, decay, τ) on Bester's 256-wide networks",
        "from": "pdqn-bester-opt",
        "algo": "pdqn",
        "set": {**_WIDE},
    },
    "pdgn-wide": {
        "does": "P-DGN (relation kernels over N = 1, TRR) on 256-wide networks: the tuned preset",
        "from": "pdqn-wide",
        "algo": "pdgn",
        "set": {**_WIDE},
    },
    # the pass-through on the paper's head, with Bester's optimisation and with the paper's
    "pdqn-bester-opt-pass-through": {
        "does": "the paper's P-DQN head with Bester's optimisation + their pass-through layer",
        "from": "pdqn-bester-opt",
        "algo": "pdqn",
        "set": {**_BESTER_ON_PDQN, **_PASS_THROUGH},
    },
    "pdqn-wide-pass-through": {
        "does": "the paper's P-DQN on 256-wide networks + Bester's pass-through layer",
        "from": "pdqn-wide",
        "algo": "pdqn",
        "set": {**_WIDE, **_PASS_THROUGH},
    },
    "pdgn-wide-pass-through": {
        "does": "P-DGN on 256-wide networks + Bester's pass-through layer",
        "from": "pdgn-wide",
        "algo": "pdgn",
        "set": {**_WIDE, **_PASS_THROUGH},
    },
    # a penalty on the pre-squash mean (mean_reg · mean(μ²)), which keeps it out of tanh's flat
    # tails: P-DGN's mean ran to ±30…260 there, its parameters at the bounds (the doc's probe)
    "pdgn-wide-mean-reg": {
        "does": "P-DGN on 256-wide networks + a 1e-3 penalty on the pre-squash mean",
        "from": "pdgn-wide",
        "algo": "pdgn",
        "set": {**_WIDE, "mean_reg": 1e-3},
    },
    "pdqn-wide-mean-reg": {
        "does": "the paper's P-DQN on 256-wide networks + a 1e-3 penalty on the pre-squash mean",
        "from": "pdqn-wide",
        "algo": "pdqn",
        "set": {**_WIDE, "mean_reg": 1e-3},
    },
}
TARGET = None  # no target on the ladder: it measures; the tuned preset carries the targets
