"""Training configuration: one frozen dataclass, the paper's names and units (SPEC §4).

Defaults are the spread paper config (Table 4, §4.2). Each env's presets (paper, quick, smoke) live
in `experiments/<env>.py`; `--set key=value` overrides any field, `--set env.key=value` any env
setting. Derived sizes are properties, never written back.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
from typing import Any

from envs_jax.core import ConfigError, apply_overrides
from pdgn_jax.algorithms import ALGORITHMS, TRAINABLE

# the names (pdgn_jax/algorithms.py holds them and what each is)
ALGOS = TRAINABLE
BESTER_ALGOS = tuple(a for a in TRAINABLE if ALGORITHMS[a].agent == "bester")
FIXED_POLICIES = tuple(a for a in TRAINABLE if not ALGORITHMS[a].learns)  # evaluated, not trained
# Algorithms that exist for one env only: checked in validate, so `train` refuses them before it
# writes a run directory (the Olfati–Saber controller steers the engagement env's UAVs).
ALGO_ENVS = {a: ALGORITHMS[a].envs for a in TRAINABLE if ALGORITHMS[a].envs}
# the env controllers an ε event may follow (explore_guide), and the agents that can follow one
GUIDES = tuple(a for a in TRAINABLE if ALGORITHMS[a].agent == "scripted")
GUIDED = tuple(a for a in TRAINABLE if ALGORITHMS[a].agent == "param")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    env: str = "spread"
    env_overrides: tuple[tuple[str, Any], ...] = ()  # (name, value) pairs: kept hashable
    algo: str = "pdgn"
    preset: str = "paper"

    # schedule (Table 4: episode_max, warm-up from §4.2, epoch, S, BUFFER_SIZE)
    episodes: int = 5000
    warmup_episodes: int = 800  # collect only, no updates
    epoch: int = 5  # gradient steps after every episode past warm-up ("episode" schedule)
    batch_size: int = 512  # S, transitions (each holds all N agents)
    buffer_size: int = 100_000  # transitions per seed
    # The replay keeps each observation once (o′ is the next stored step's o) in a ring of
    # ~buffer_size·(1 + 1/replay_min_run) frames (replay.py): 1 holds any episodes; k holds runs
    # (an episode's stored steps, or its part between mission rallies) of >= k steps, and
    # shorter ones while rare; past that the run stops with a one-line error. Memory only:
    # results are the same bits whatever it is.
    replay_min_run: int = 1
    # When the gradient steps happen. "episode" (Algorithm 1): collect a whole max_steps episode,
    # then `epoch` steps. "step" (Bester et al.): one gradient step after every env step once the
    # replay holds max(warmup_transitions, batch_size) transitions (and past warmup_episodes),
    # the episode ending at its true end (a while loop, not a max_steps scan).
    update_schedule: str = "episode"
    warmup_transitions: int = 0  # "step": their initial_memory_threshold
    reward_scale: float = 1.0  # multiplies the rewards stored in the replay, not the logged ones

    # optimisation (Adam; two-timescale Robbins–Monro step sizes, §3.4.4)
    lr_critic: float = 1e-2  # α_critic
    lr_actor: float = 1e-3  # α_actor
    lr_schedule: str = "robbins_monro"  # or "constant" (ablation)
    lr_kappa: float = 10_000.0  # κ: gradient steps over which the rates halve-ish
    lr_critic_power: float = 0.6  # α_c(k) = α_c / (1 + k/κ)^0.6
    lr_actor_power: float = 1.0  # α_a(k) = α_a / (1 + k/κ)^1.0, so α_a/α_c → 0
    max_grad_norm: float = 10.0  # global-norm clipping; 0 disables (paper silent)
    gamma: float = 0.9
    # TD targets n steps ahead: Σ_{j<m} γ^j r_{t+j} + γ^m·max_k Q′(o_{t+m}), m ≤ n cut at the
    # episode's end and the newest stored step; 1 = Eq. 1's one-step target (the paper's).
    # Uncorrected for the behaviour policy, as Rainbow's (replay.NStepTransition)
    n_step: int = 1
    tau: float = 0.01  # soft target update after every gradient step (Bester: the Q-network's)
    tau_actor: float = 0.001  # Bester's agents only: the parameter network's τ (tau_actor_param)

    # exploration (linear ε per episode, counted from episode 0)
    eps_start: float = 1.0
    eps_decay: float = 2e-4
    eps_end: float = 0.1
    # "" (SPEC §4): an ε event draws the kind and parameters uniformly. A fixed controller of
    # the env (GUIDES: os-scripted, still, nearest-landmark): an ε event takes that controller's
    # kind and parameters for the agent with probability explore_guide_share, else the uniform
    # ones; the replay then holds the controller's actions to learn from (the paper has no
    # such thing; pdgn, pdgn-r and pdqn only). docs/diagnosis-engagement.md
    explore_guide: str = ""
    explore_guide_share: float = 0.5

    # P-DGN (§3.4): relation kernels, TRR
    trr_lambda: float = 0.03  # λ; pdgn-r forces 0
    trr_target: str = "online"  # G(o', C; θ) from the online or the target actor
    trr_direction: str = "forward"  # forward: KL(G_t ‖ G_t+1); reverse: KL(G_t+1 ‖ G_t)
    n_heads: int = 8  # M_att
    n_conv: int = 2  # relation kernels; pdqn forces 0
    encoder_hidden: tuple[int, ...] = (32,)
    encoder_out: int = 64
    conv_hidden: int = 64  # width of the attention (all heads together)
    policy_hidden: tuple[int, ...] = (1024, 256)
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    # λ_μ·mean(μ²) on the Gaussian head's pre-squash mean in the actor loss; 0 = off (the
    # paper's). Keeps μ out of tanh's flat tails, where the actor's gradient vanishes
    # (docs/diagnosis-pamdp.md, the Goal ladder)
    mean_reg: float = 0.0
    actor_loss_sample: bool = True  # Eq. 7 on reparametrised samples (False: on the mean)
    critic_hidden: tuple[int, ...] = (256, 128, 256)
    multipass: bool = False  # MP-DQN critic (one masked pass per kind)
    dqn_bins: int = 5  # DQN: parameter values per kind that has a parameter

    # Bester et al.'s agents (bester-pdqn, bester-mpdqn); their Q-network is critic_hidden
    # wide, their parameter network policy_hidden, lr_critic / lr_actor their step sizes.
    # The frozen pass-through layer x += W·s + b, in the parameter network's [−1, 1] units
    # (learner/pass_through.py). The paper's Gaussian head (pdgn, pdgn-r, pdqn) takes it too,
    # off by default: given either, its mode starts at W·s + b and its mean's output kernel is
    # drawn N(0, param_out_init_std²) instead of Kaiming.
    param_init: tuple[float, ...] = ()  # b, one number per parameter column (P); () = zeros
    param_init_weights: tuple[tuple[float, ...], ...] = ()  # W f[P][obs_dim]; () = zeros
    param_out_init_std: float = 1e-4  # output-layer kernel ~ N(0, std²); 0 = zeros, as theirs
    q_out_init_std: float = 0.0  # Q output-layer kernel ~ N(0, std²); 0 = PyTorch's default
    ou_noise: bool = True  # OU noise on the chosen kind's parameters; ε events keep them
    ou_theta: float = 0.15  # OU mean reversion (μ = 0), per step, never reset (as theirs)
    ou_sigma: float = 1e-4  # OU step noise, in [−1, 1] parameter units

    # evaluation, chunks, checkpoints
    eval_every: int = 20  # episodes between greedy evaluations
    eval_episodes: int = 10  # greedy episodes averaged per evaluation
    final_eval_episodes: int = 0  # greedy episodes of the last episode's evaluation; 0 = same
    chunk_episodes: int = 20  # episodes per compiled call (Python logs in between)
    # How the seeds' gradient steps share one program. "map": each seed's updates in turn
    # (lax.map; collection and evaluation stay vmapped), so XLA:CPU sees one seed's 2-D matmuls;
    # "vmap": every matmul batched over seeds, which XLA:CPU runs ~8% slower here (paper config,
    # 2 cores: 5 seeds at 0.99x vs 0.92x the speed of 5 one-seed runs) but an accelerator favours.
    # "auto": the backend's choice, map on CPU and vmap on GPU/TPU (seed_axis_for). Same results
    # up to float rounding; docs/benchmarks/bench_train.md measures both. Under the "step"
    # schedule the seeds' env steps are vmapped in lock step either way and "map" runs each
    # seed's gradient step in turn (step_chunk.py).
    seed_axis: str = "auto"
    ckpt_every: int = 500  # episodes between checkpoints
    ckpt_keep: int = 3

    def validate(self) -> None:
        """Refuse settings that make no sense, with a one-line ConfigError naming the field.

        Rules: every float finite; lr_critic, lr_actor, lr_kappa, reward_scale > 0; lr_*_power,
        max_grad_norm (0 disables), trr_lambda, mean_reg, eps_decay, param_out_init_std,
        q_out_init_std, ou_theta, ou_sigma >= 0; eps_start, eps_end, explore_guide_share in [0, 1];
        explore_guide a controller of the env (GUIDES) on pdgn, pdgn-r or pdqn; 0 < gamma < 1;
        0 < tau, tau_actor <= 1; log_std_min < log_std_max; counts and widths >= 1 (warmup_episodes,
        warmup_transitions, final_eval_episodes, n_conv >= 0; dqn_bins >= 2; conv_hidden divisible
        by n_heads); warmup_transitions <= buffer_size (else no update ever starts);
        param_init_weights rows of one length; bester-pdqn not multipass (that is bester-mpdqn);
        an algorithm bound to one env (ALGO_ENVS) only on that env. Shapes that need the env
        (param_init: P numbers, param_init_weights: P × obs_dim) are checked by the agent.
        """
        if self.algo not in ALGOS:
            raise ConfigError(f"unknown algo {self.algo!r}; valid: {', '.join(ALGOS)}")
        self._check_env(self.algo, f"algo {self.algo}")
        choices = {
            "lr_schedule": ("robbins_monro", "constant"),
            "trr_target": ("online", "target"),
            "trr_direction": ("forward", "reverse"),
            "seed_axis": ("auto", "map", "vmap"),
            "update_schedule": ("episode", "step"),
        }
        for name, valid in choices.items():
            if getattr(self, name) not in valid:
                raise ConfigError(f"{name}={getattr(self, name)!r}; valid: {', '.join(valid)}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{f.name}={value} must be a finite number")
        positive = ["episodes", "epoch", "batch_size", "buffer_size", "eval_every"]
        positive += ["eval_episodes", "chunk_episodes", "ckpt_every", "ckpt_keep", "n_heads"]
        positive += ["encoder_out", "conv_hidden", "replay_min_run", "n_step"]
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}={getattr(self, name)} must be >= 1")
        for name in ("encoder_hidden", "policy_hidden", "critic_hidden"):
            if any(width < 1 for width in getattr(self, name)):
                raise ConfigError(f"{name}={getattr(self, name)}: every layer width must be >= 1")
        bounds = {  # name: (lowest, highest, lowest allowed itself)
            "warmup_episodes": (0, math.inf, True),
            "warmup_transitions": (0, math.inf, True),
            "final_eval_episodes": (0, math.inf, True),
            "reward_scale": (0.0, math.inf, False),  # 0 would erase the learning signal
            "param_out_init_std": (0.0, math.inf, True),
            "q_out_init_std": (0.0, math.inf, True),
            "ou_theta": (0.0, math.inf, True),
            "ou_sigma": (0.0, math.inf, True),
            "tau_actor": (0.0, 1.0, False),
            "n_conv": (0, math.inf, True),
            "dqn_bins": (2, math.inf, True),
            "lr_critic": (0.0, math.inf, False),  # a step size of 0 never learns
            "lr_actor": (0.0, math.inf, False),
            "lr_kappa": (0.0, math.inf, False),  # divides the update count
            "lr_critic_power": (0.0, math.inf, True),  # negative: rates that grow
            "lr_actor_power": (0.0, math.inf, True),
            "max_grad_norm": (0.0, math.inf, True),
            "trr_lambda": (0.0, math.inf, True),  # a weight on a KL: negative rewards divergence
            "mean_reg": (0.0, math.inf, True),  # negative would push μ into the tails
            "eps_start": (0.0, 1.0, True),  # probabilities
            "eps_end": (0.0, 1.0, True),
            "eps_decay": (0.0, math.inf, True),
            "explore_guide_share": (0.0, 1.0, True),
            "tau": (0.0, 1.0, False),
        }
        for name, (low, high, closed) in bounds.items():
            value = getattr(self, name)
            if value < low or (value == low and not closed) or value > high:
                where = f"{'>=' if closed else '>'} {low}"
                raise ConfigError(
                    f"{name}={value} must be {where}"
                    + (f" and <= {high}" if high < math.inf else "")
                )
        if not 0.0 < self.gamma < 1.0:  # discounted returns must be bounded
            raise ConfigError(f"gamma={self.gamma}: need 0 < gamma < 1")
        if self.warmup_transitions > self.buffer_size:
            raise ConfigError(
                f"warmup_transitions={self.warmup_transitions} exceeds buffer_size="
                f"{self.buffer_size}: the replay never holds that many, no update would start"
            )
        if len({len(row) for row in self.param_init_weights}) > 1:
            raise ConfigError("param_init_weights: every row must have the same length (obs_dim)")
        if self.explore_guide:
            self._validate_guide()
        if self.algo == "bester-pdqn" and self.multipass:
            raise ConfigError("bester-pdqn is single-pass; the multi-pass agent is bester-mpdqn")
        if self.conv_hidden % self.n_heads:
            raise ConfigError(f"conv_hidden={self.conv_hidden} must divide by n_heads")
        if self.log_std_min >= self.log_std_max:
            raise ConfigError(
                f"log_std_min={self.log_std_min} must be < log_std_max={self.log_std_max}"
            )

    def _check_env(self, algo: str, what: str) -> None:
        """An algorithm bound to some envs (ALGO_ENVS) only on one of them."""
        envs = ALGO_ENVS.get(algo)
        if envs and self.env not in envs:
            raise ConfigError(f"{what} needs env {' or '.join(envs)}, not {self.env!r}")

    def _validate_guide(self) -> None:
        guide = self.explore_guide
        if guide not in GUIDES:
            raise ConfigError(f"explore_guide={guide!r}; valid: a controller, {', '.join(GUIDES)}")
        self._check_env(guide, f"explore_guide={guide}")
        if self.algo not in GUIDED:
            raise ConfigError(
                f"explore_guide is for {', '.join(GUIDED)} (their ε events), not {self.algo}"
            )

    # derived (per algorithm) settings
    @property
    def relation_kernels(self) -> int:
        """Relation kernels in the actor: P-DQN's actor has none (nor has Bester et al.'s)."""
        return self.n_conv if ALGORITHMS[self.algo].kernels else 0

    @property
    def trr_weight(self) -> float:
        """λ of Eq. 4: P-DGN-R is P-DGN with λ = 0; P-DQN has no attention to regularise."""
        return self.trr_lambda if ALGORITHMS[self.algo].trr else 0.0

    @property
    def final_evaluations(self) -> int:
        """Greedy episodes of the evaluation after the last episode (Bester et al.: 1000)."""
        return self.final_eval_episodes or self.eval_episodes

    @property
    def learns(self) -> bool:
        return self.algo not in FIXED_POLICIES

    def seed_axis_for(self, backend: str) -> str:
        """The seed axis a program for `backend` (`jax.default_backend()`: "cpu", "gpu", "tpu")
        is built with: "map" or "vmap" as set; "auto" is "map" on XLA:CPU, where one seed's 2-D
        matmuls beat batched ones, and "vmap" on an accelerator, built for the batched ones. The
        one place "auto" is decided: the trainer builds with it, the runner logs it and writes
        it into timing.jsonl; config.json keeps "auto", so a run directory moves between
        machines (docs/design.md)."""
        if self.seed_axis != "auto":
            return self.seed_axis
        return "map" if backend == "cpu" else "vmap"

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["env_overrides"] = dict(self.env_overrides)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrainConfig:
        """The config of a run's config.json (its "seeds" popped by the caller); a key this
        version does not know is an error, not dropped: the run was made by other code."""
        d = dict(d)
        env_overrides = _tuplify(sorted(d.pop("env_overrides", {}).items()))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(
                f"config.json has unknown setting(s) {', '.join(unknown)}: written by another "
                "version of pdgn-jax?"
            )
        config = apply_overrides(cls(), d, "train")
        # JSON turns tuples into lists: restore the env overrides' tuples too
        return dataclasses.replace(config, env_overrides=env_overrides)


def same_run(stored: TrainConfig, config: TrainConfig) -> bool:
    """Whether `config` asks for the run whose config.json holds `stored`: equal in every setting
    but `seed_axis`, which lays the seeds out in the program and changes no number beyond float
    rounding. So a run written when "map" was the default, or begun on another backend, goes on
    under today's "auto"; it keeps its own seed_axis (as `pdgn train --resume` does)."""
    return dataclasses.replace(stored, seed_axis=config.seed_axis) == config


def _tuplify(pairs):
    return tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in pairs)


def parse_value(text: str) -> Any:
    """A `--set` value: JSON (numbers, true/false, [lists], "strings") or a bare string;
    `a,b,c` is a list, and so is `a,` (a one-element list: a trailing comma makes it one)."""
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        return float(text)  # a number, so validate says "must be finite", not "not a float"
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        if "," in text:
            items = text.split(",")
            if len(items) > 1 and not items[-1].strip():
                items = items[:-1]
            return [parse_value(t) for t in items]
        return text


def parse_sets(items: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """`key=value` strings -> (train overrides, env overrides); env keys are `env.key=value`."""
    train, env = {}, {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"malformed --set {item!r}; expected key=value")
        target = env if key.startswith("env.") else train
        target[key.removeprefix("env.")] = parse_value(value.strip())
    return train, env


def load_preset(env: str, preset: str, algo: str) -> dict[str, Any]:
    """The settings of `experiments/<env>.py` for `algo` under `preset` (its PRESETS entry with
    the per-algorithm `algo_overrides` applied), including `env_overrides` as a dict."""
    from experiments import preset_settings

    try:
        module = importlib.import_module(f"experiments.{env}")
    except ModuleNotFoundError:
        raise ConfigError(f"env {env!r} has no experiments/{env}.py with presets") from None
    if preset not in module.PRESETS:
        valid = ", ".join(module.PRESETS)
        raise ConfigError(f"unknown preset {preset!r} for {env}; valid: {valid}")
    return preset_settings(env, preset, algo)


def resolve(
    env: str,
    algo: str,
    preset: str = "paper",
    train_overrides: dict[str, Any] | None = None,
    env_overrides: dict[str, Any] | None = None,
) -> TrainConfig:
    """The config for (env, algo, preset): the preset of experiments/<env>.py, then its
    per-algorithm settings (`algo_overrides`), then the user's overrides; validated, with the env
    overrides checked by building the env once."""
    import envs_jax

    if env not in envs_jax.names():
        raise ConfigError(f"unknown env {env!r}; valid: {', '.join(envs_jax.names())}")
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")
    train_overrides = dict(train_overrides or {})
    for key in ("env", "algo", "preset", "env_overrides"):
        if key in train_overrides:
            raise ConfigError(f"set {key} with its own option, not --set")
    base = load_preset(env, preset, algo)
    merged_env = dict(base.pop("env_overrides", {}))
    base.update(train_overrides)
    merged_env.update(env_overrides or {})
    envs_jax.make(env, **merged_env)  # validates the env overrides
    config = apply_overrides(
        TrainConfig(), {**base, "env": env, "algo": algo, "preset": preset}, "train"
    )
    return dataclasses.replace(config, env_overrides=_tuplify(sorted(merged_env.items())))


def make_env(config: TrainConfig):
    import envs_jax

    return envs_jax.make(config.env, **dict(config.env_overrides))
