"""What experiments/platform.py and experiments/goal.py share: Bester, James & Konidaris 2019's
protocol as presets, and their published table (experiments/pamdp_published.json) with the
target the report judges. Not an experiment itself: each domain's file holds its own numbers."""

import json
from pathlib import Path

BESTER_ALGOS = ("bester-mpdqn", "bester-pdqn")
# cycraig/MP-DQN's own code under the same protocol (benchmarks/pamdp_original.py writes its
# runs; not trainable here): it gets the learner's settings so that the report's "changed from
# the preset" column shows where its config.json departs from bester-mpdqn's
ORIGINAL_ALGOS = (
    "original-mpdqn",
    "original-pdqn",
    "original-mpdqn-act-after",
    "original-mpdqn-tl-boot",
)
PUBLISHED = json.loads((Path(__file__).with_name("pamdp_published.json")).read_text())

COMMON = {  # their run scripts' schedule, evaluation and exploration, on both domains
    "episodes": 20_000,
    "update_schedule": "step",  # one gradient step per env step ...
    "warmup_episodes": 0,  # ... once the replay holds warmup_transitions
    "batch_size": 128,
    "eps_start": 1.0,
    "eps_decay": 0.99 / 1000,  # linear over epsilon_steps = 1000 episodes ...
    "eps_end": 0.01,  # ... to epsilon_final
    "eval_every": 500,  # ours, for the learning curves; theirs evaluate only after training
    "eval_episodes": 20,
    "final_eval_episodes": 1000,  # evaluation_episodes
    "chunk_episodes": 500,
    "ckpt_every": 2000,
    "env_overrides": {},
}

LEARNER = {  # their agents' optimisation, on both domains
    "lr_critic": 1e-3,  # learning_rate_actor (their Q-network is the "actor")
    "lr_schedule": "constant",
    "tau": 0.1,  # tau_actor
    "tau_actor": 0.001,  # tau_actor_param
}


# The P-DGN paper's learners on these domains, what the learner ladders found
# (experiments/platform_ladder.py, experiments/goal_ladder.py, docs/diagnosis-pamdp.md):
# everything of theirs (Gaussian head, step sizes and their Robbins–Monro decay, τ, TRR,
# relation kernels, P-DQN's one-pass critic) but Table 4's widths, which stop learning on
# Platform; the networks are Bester's widths instead (the critic one hidden layer, the actor
# obs → encoder → head), and the head's pre-squash mean is held out of tanh's flat tails by a
# small penalty (mean_reg; P-DGN's mean ran to ±30…280 on both domains without it).
TUNED_ALGOS = ("pdgn", "pdgn-r", "pdqn")
TUNED_MEAN_REG = 1e-3


def tuned_learner(learner: dict) -> dict:
    width = learner["policy_hidden"][0]
    return {
        "critic_hidden": learner["critic_hidden"],
        "encoder_hidden": (),
        "encoder_out": width,
        "policy_hidden": (),
        "mean_reg": TUNED_MEAN_REG,
    }


def presets(domain: dict, learner: dict) -> dict:
    """paper (their protocol: COMMON + the domain's settings; Bester's agents get their learner,
    the P-DGN paper's `pdqn` and `pdgn` keep their own), quick (a first look), ladder (the
    learner ladder's 5000 episodes), tuned (paper with the ladder's recipe for the paper's
    learners) and smoke (tests)."""
    bester = {**LEARNER, **learner}
    paper = {
        **COMMON,
        **domain,
        "algo_overrides": {a: bester for a in (*BESTER_ALGOS, *ORIGINAL_ALGOS)},
    }
    tiny = {"critic_hidden": (16,), "policy_hidden": (16,)}
    quick = {
        **paper,
        "episodes": 3000,  # theirs 20 000: a first look at the learning curves
        "eval_every": 250,
        "final_eval_episodes": 200,
        "chunk_episodes": 250,
        "ckpt_every": 1000,
    }
    return {
        "paper": paper,
        "quick": quick,
        # the learner ladder's budget (experiments/<env>_ladder.py): where MP-DQN has learned
        "ladder": {**quick, "episodes": 5000},
        # their protocol with the paper's learners on the ladder's recipe (TUNED_ALGOS)
        "tuned": {
            **paper,
            "algo_overrides": {
                **paper["algo_overrides"],
                **{a: tuned_learner(learner) for a in TUNED_ALGOS},
            },
        },
        "smoke": {
            **paper,
            "episodes": 6,
            "warmup_transitions": 8,
            "batch_size": 8,
            "buffer_size": 200,
            "encoder_hidden": (8,),
            "encoder_out": 8,
            "conv_hidden": 8,
            "n_heads": 2,
            **tiny,
            "eval_every": 3,
            "eval_episodes": 2,
            "final_eval_episodes": 3,
            "chunk_episodes": 3,
            "ckpt_every": 3,
            "algo_overrides": {a: {**bester, **tiny} for a in BESTER_ALGOS},
        },
    }


def published_table(env: str, title: str, target: float) -> dict:
    """Their published results for `env` (only what could be found) and the issue's target for
    MP-DQN, fixed before any run: the mean over >= 10 seeds of the final number >= target."""
    results = PUBLISHED["results"][env]
    return {
        "table": f"results table ({title})",
        "source": PUBLISHED["source"],
        "episodes": PUBLISHED["protocol"]["training_episodes"][env],
        "runs": None,  # not in the text we could read
        "digits": 3,
        "note": "Only MP-DQN's published number could be found (experiments/pamdp_published.json).",
        "results": {k: v for k, v in results.items() if isinstance(v, dict)},
        "targets": {
            "bester-mpdqn": {
                "mean_at_least": target,
                "seeds": 10,
                "published": results["bester-mpdqn"]["mean"],
            }
        },
    }
