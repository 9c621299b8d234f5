"""cycraig/MP-DQN's own agents on cycraig/gym-platform and gym-goal, written as our run directories.

Not project code: a benchmark that runs Bester, James & Konidaris 2019's PyTorch code beside ours
(docs/pamdp-original.md). It runs in its own venv (`make install-original`: gym 0.26.2, numpy < 2,
pygame, click, torch CPU), never imports pdgn_jax, and reads the original code from checkouts whose
paths it is given:

    .venv-orig/bin/python benchmarks/pamdp_original.py train --env platform --seed 0 \\
        --out runs/pamdp-original/platform/seed-0 \\
        --mpdqn /work/orig/MP-DQN --gym-platform /work/orig/gym-platform   # or MPDQN_REPO, ...
    .venv-orig/bin/python benchmarks/pamdp_original.py pack runs/pamdp-original/platform \\
        --to docs/results/pamdp-original/platform.npz
    .venv-orig/bin/python benchmarks/pamdp_original.py unpack \\
        docs/results/pamdp-original/platform.npz --out runs/platform-paper/original-mpdqn
    .venv/bin/pdgn report runs/platform-paper      # ours beside theirs

`train` is their run script (`run_platform_pdqn.py` / `run_goal_pdqn.py`) with its defaults, read
from the script itself: the same agent, wrappers (their observation and action scalings, applied
through their own wrapper classes), pass-through initialisation, reward scale, episode loop (a_{t+1}
chosen before the update on transition t) and, on Platform, the registration's TimeLimit(200),
whose `done` their loop stores as terminal. What is ours: greedy evaluations every `eval_every`
episodes and the final `final_eval_episodes` (experiments/bester_protocol.py's paper preset), on a
separate env instance, with the agent's random state restored afterwards, so evaluating changes
nothing in training. Their code was written for gym 0.10.5; under this venv's gym 0.26.2 its
wrappers' step/reset speak another API, so the env classes are instantiated directly and stepped
by hand (gym 0.10's TimeLimit re-done here), and each env gets `np.random.RandomState(seed)`, as
gym 0.10's seeding gave (gym 0.26's Generator lacks `random_sample`, which Goal's keeper calls).

`truncate` copies a run directory (ours or theirs) cut at an evaluation episode, so that both
sides can be reported at a budget both have reached while the long runs go on. `pack` keeps of
one or more run directories only what `pdgn report` reads (each episode's train reward, the
evaluations, the config, the wall times) in one small .npz; `unpack` writes it back
as one run directory of our format (docs/run-format.md) with algo `original-mpdqn`.
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import math
import os
import sys
import time
from pathlib import Path

ALGO = "original-mpdqn"  # pdgn_jax/algorithms.py: "MP-DQN (original code)"
# --algo: their agent class; the run's algo name ("original-pdqn": "P-DQN (original code)")
AGENTS = {"mpdqn": ALGO, "pdqn": "original-pdqn"}
# Ablations of their loop's two structural differences from ours (docs/pamdp-original.md): the
# flag, the variant key, the algo suffix its runs are reported under
VARIANTS = {
    "--act-after-update": ("act_after_update", "act-after"),  # a_{t+1} after learning from t
    "--time-limit-bootstraps": ("time_limit_bootstraps", "tl-boot"),  # Platform's t = 200
    # the env-side ablations: their agent and loop on our Platform, float32 / float64
    # (benchmarks/pamdp_our_env.py; needs the hybrid venv, make install-hybrid)
    "--our-env": ("our_env", "our-env"),
    "--our-env64": ("our_env64", "our-env64"),
    # the agent-side one: our bester-mpdqn agent in their loop, replay and env
    # (benchmarks/pamdp_our_agent.py; the hybrid venv too)
    "--our-agent": ("our_agent", "our-agent"),
    # ... starting from their agent's initial weights (the same seed's), loaded into ours
    "--our-agent-their-init": ("our_agent_their_init", "our-agent-their-init"),
}
# experiments/bester_protocol.py COMMON: the evaluation of our `paper` preset, matched here
PROTOCOL = {"episodes": 20_000, "eval_every": 500, "eval_episodes": 20, "final_eval_episodes": 1000}
# the checkouts: flag, environment variable, a file that must be there
REPOS = {
    "mpdqn": ("MPDQN_REPO", "agents/pdqn_multipass.py"),
    "gym_platform": ("GYM_PLATFORM_REPO", "gym_platform/envs/platform_env.py"),
    "gym_goal": ("GYM_GOAL_REPO", "gym_goal/envs/goal_env.py"),
}
SCRIPTS = {"platform": "run_platform_pdqn.py", "goal": "run_goal_pdqn.py"}
# their episode loops: `for j in range(max_steps)`; Platform's TimeLimit(200) ends it first
LOOP_STEPS = {"platform": 250, "goal": 150}
TIME_LIMIT = {"platform": 200, "goal": None}  # gym 0.10 registration's max_episode_steps


class Problem(Exception):
    """A one-line error for the user (a missing checkout, a bad file)."""


def checkout(args, name: str) -> Path:
    """The checkout `name` from its flag or environment variable, checked to be one."""
    var, probe = REPOS[name]
    given = getattr(args, name, None) or os.environ.get(var)
    flag = "--" + name.replace("_", "-")
    if not given:
        raise Problem(f"no {name.replace('_', '-')} checkout: pass {flag} DIR or set {var}")
    path = Path(given).expanduser().resolve()
    if not (path / probe).is_file():
        raise Problem(f"{flag} {given}: no {probe} there (not a checkout of it?)")
    return path


def enter(args, names) -> list[Path]:
    """The checkouts `names` (see `checkout`) made importable, first on sys.path, with pygame
    headless; what every script here that imports their code does first."""
    repos = [checkout(args, n) for n in names]
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    sys.path[:0] = [str(r) for r in repos]
    return repos


def load_checkpoint(path) -> dict:
    """A checkpoint.pkl of `train`, read from another script: the pickle names this module's
    classes as `__main__`'s, since `train` runs as the main script."""
    import pickle

    import __main__

    stand_ins()
    __main__.Domain, __main__.RecordingLoss = Domain, RecordingLoss
    with open(path, "rb") as f:
        return pickle.load(f)


# ---------------------------------------------------------------------------------------------
# their code, wired as their run script wires it


def stand_ins() -> None:
    """What their modules import but never use here: gym 0.10's Monitor (gone from gym 0.26) and
    numba (common/goal_domain.py imports agents.basis, the Q-PAMDP Fourier basis, for nothing
    that MP-DQN uses); stand-ins only where the real one is missing."""
    import importlib.util
    import types

    import gym.wrappers

    gym.wrappers.Monitor = getattr(gym.wrappers, "Monitor", None)
    if "numba" not in sys.modules and importlib.util.find_spec("numba") is None:
        numba = types.ModuleType("numba")

        def jit(*args, **kwargs):  # @jit and @jit(...): the function itself
            return args[0] if args and callable(args[0]) else (lambda f: f)

        numba.jit = numba.njit = jit
        sys.modules["numba"] = numba


def script_defaults(mpdqn: Path, env: str) -> dict:
    """The click defaults of their run script, read from the script itself."""
    import importlib

    stand_ins()

    module = importlib.import_module(SCRIPTS[env][:-3])
    out = {}
    for p in module.run.params:
        value = p.default
        if p.name == "layers" and isinstance(value, str):  # ClickPythonLiteralOption
            value = ast.literal_eval(value)
        out[p.name] = value
    return out


class Domain:
    """One env of theirs with their wrappers' observation and action transforms (called as
    functions: their step/reset speak gym 0.10's API), and their agent for it."""

    def __init__(self, env_name: str, seed: int, opts: dict):
        import numpy as np

        self.name, self.opts, self.np = env_name, opts, np
        self.raw = self._make_env(seed)
        self.eval_raw = self._make_env(seed + 1_000_003)  # evaluations: their own noise
        self.observe, self.scale_action, space = self._wrappers(self.raw)
        self.eval_observe, self.eval_scale_action, _ = self._wrappers(self.eval_raw)
        self.obs_space, self.action_space = space

    def __getstate__(self):  # the wrapper functions are rebuilt from the envs on unpickling
        keep = ("observe", "scale_action", "eval_observe", "eval_scale_action", "np")
        return {k: v for k, v in self.__dict__.items() if k not in keep}

    def __setstate__(self, state):
        import numpy as np

        self.__dict__.update(state, np=np)
        self.observe, self.scale_action, _ = self._wrappers(self.raw)
        self.eval_observe, self.eval_scale_action, _ = self._wrappers(self.eval_raw)

    def _make_env(self, seed: int):
        import numpy as np

        if self.name == "platform":
            from gym_platform.envs.platform_env import PlatformEnv

            env = PlatformEnv()
            env.np_random = np.random.RandomState(seed)
            env._update_seeds()
        else:
            from gym_goal.envs.goal_env import GoalEnv

            env = GoalEnv()
            env.np_random = np.random.RandomState(seed)
            env.reset()  # hands the generator to the entities (_update_entity_seeds)
        return env

    def _wrappers(self, env):
        """Their wrapper stack, in their order; returns (observation fn, action fn, spaces)."""
        from common.wrappers import ScaledParameterisedActionWrapper, ScaledStateWrapper

        quiet = _Quiet()
        with quiet:
            if self.name == "platform":
                from common.platform_domain import PlatformFlattenedActionWrapper

                scaled = ScaledStateWrapper(env)
                flat = PlatformFlattenedActionWrapper(scaled)
                actions = ScaledParameterisedActionWrapper(flat)

                def observe(obs):
                    return scaled.observation(obs)[0]

                obs_space, action_space = scaled.observation_space.spaces[0], actions.action_space
            else:
                from common.goal_domain import GoalFlattenedActionWrapper, GoalObservationWrapper

                features = GoalObservationWrapper(env)
                flat = GoalFlattenedActionWrapper(features)
                actions = ScaledParameterisedActionWrapper(flat)
                scaled = ScaledStateWrapper(actions)

                def observe(obs):
                    return scaled.observation(features.observation(obs))[0]

                obs_space, action_space = scaled.observation_space.spaces[0], actions.action_space
        return observe, actions.action, (obs_space, action_space)

    def pad_action(self, act, act_param):
        """Their run script's pad_action: the chosen kind's parameters, zeros elsewhere."""
        np = self.np
        if self.name == "platform":
            params = [np.zeros((1,), dtype=np.float32) for _ in range(3)]
            params[act][:] = act_param
        else:
            params = [np.zeros((2,)), np.zeros((1,)), np.zeros((1,))]
            params[act] = act_param
        return (act, params)

    def make_agent(self, seed: int):
        """run_<env>_pdqn.py's agent with its defaults (multipass=True: MP-DQN)."""
        o = self.opts
        from agents.pdqn import PDQNAgent
        from agents.pdqn_multipass import MultiPassPDQNAgent

        if o["split"] or not o["multipass"]:
            raise Problem("their defaults changed: expected multipass=True, split=False")
        actor_kwargs = {"hidden_layers": o["layers"], "action_input_layer": o["action_input_layer"]}
        param_kwargs = {"hidden_layers": o["layers"], "squashing_function": False}
        if self.name == "platform":
            param_kwargs["output_layer_init_std"] = 0.0001
        else:
            actor_kwargs["output_layer_init_std"] = 1e-5
            param_kwargs["output_layer_init_std"] = 1e-5
        kwargs = dict(
            batch_size=o["batch_size"],
            learning_rate_actor=o["learning_rate_actor"],
            learning_rate_actor_param=o["learning_rate_actor_param"],
            epsilon_steps=o["epsilon_steps"],
            epsilon_final=o["epsilon_final"],
            gamma=o["gamma"],
            tau_actor=o["tau_actor"],
            tau_actor_param=o["tau_actor_param"],
            clip_grad=o["clip_grad"],
            indexed=o["indexed"],
            weighted=o["weighted"],
            average=o["average"],
            random_weighted=o["random_weighted"],
            initial_memory_threshold=o["initial_memory_threshold"],
            use_ornstein_noise=o["use_ornstein_noise"],
            replay_memory_size=o["replay_memory_size"],
            inverting_gradients=o["inverting_gradients"],
            actor_kwargs=actor_kwargs,
            actor_param_kwargs=param_kwargs,
            zero_index_gradients=o["zero_index_gradients"],
            seed=seed,
        )
        agent_class = MultiPassPDQNAgent if o.get("_algo", "mpdqn") == "mpdqn" else PDQNAgent
        with _Quiet():
            agent = agent_class(self.obs_space, self.action_space, **kwargs)
            if o["initialise_params"]:
                agent.set_action_parameter_passthrough_weights(*self.passthrough())
        return agent

    def passthrough(self):
        """run_<env>_pdqn.py's initial pass-through weights and bias (scale_actions=True)."""
        np, o = self.np, self.opts
        if not o["scale_actions"]:
            raise Problem("their defaults changed: expected scale_actions=True")
        if self.name == "platform":
            low = [s.low[0] for s in self.raw.action_space.spaces[1].spaces]
            high = [s.high[0] for s in self.raw.action_space.spaces[1].spaces]
            initial = [3.0, 10.0, 400.0]
            bias = np.array(
                [2.0 * (x - lo) / (hi - lo) - 1.0 for x, lo, hi in zip(initial, low, high)]
            )
            return np.zeros((3, self.obs_space.shape[0])), bias
        kickto = np.array(
            [
                [-0.375, 0.5, 0, 0.0625, 0],
                [0, 0, 0.8333333333333333333, 0, 0.111111111111111111111111],
            ]
        )
        left, right = np.array([0.857346647646219686, 0]), np.array([-0.857346647646219686, 0])
        weights = np.zeros((4, 17))
        weights[0, [10, 11, 14, 15]] = kickto[0, 1:]
        weights[1, [10, 11, 14, 15]] = kickto[1, 1:]
        weights[2, 16], weights[3, 16] = left[1], right[1]
        bias = np.array([kickto[0, 0], kickto[1, 0], left[0], right[0]])
        return weights, bias

    def success(self, env, episode_return: float) -> bool:
        """Platform: the player reached the goal edge; Goal: their P(S), return == 50."""
        if self.name == "platform":
            return bool(env.player.position[0] >= env._right_bound())
        return bool(episode_return == 50.0)


class _Quiet:
    """Their constructors print shapes and spaces; keep stdout for our progress lines."""

    def __enter__(self):
        self._stdout, sys.stdout = sys.stdout, open(os.devnull, "w")

    def __exit__(self, *exc):
        sys.stdout.close()
        sys.stdout = self._stdout


def domain_class(variant: dict):
    """Domain, or with --our-env / --our-env64 one whose envs are ours
    (benchmarks/pamdp_our_env.py, imported only then: it needs jax)."""
    if not (variant.get("our_env") or variant.get("our_env64")):
        return Domain
    import importlib.util

    if importlib.util.find_spec("jax") is None or importlib.util.find_spec("envs_jax") is None:
        raise Problem(
            "--our-env needs jax and envs_jax beside torch: the hybrid venv (make install-hybrid)"
        )
    from pamdp_our_env import OurDomain

    return functools.partial(OurDomain, x64=bool(variant.get("our_env64")))


def our_agent(seed: int, opts: dict, theirs=None):
    """--our-agent: our bester-mpdqn agent behind their agent's interface
    (benchmarks/pamdp_our_agent.py, imported only then: it needs jax); with `theirs` (their
    agent), starting from its weights."""
    import importlib.util

    if importlib.util.find_spec("pdgn_jax") is None:
        raise Problem(
            "--our-agent needs pdgn_jax beside torch: the hybrid venv (make install-hybrid)"
        )
    if opts.get("_algo", "mpdqn") != "mpdqn":
        raise Problem("--our-agent: our MP-DQN only (no --algo pdqn)")
    from pamdp_our_agent import OurAgent

    return OurAgent(seed, opts, theirs)


def episode(domain: Domain, agent, learn: bool, reward_scale: float, variant: dict | None = None):
    """One episode as their run script's loop (learn) or their evaluate() (greedy) runs it:
    a_{t+1} is chosen before agent.step learns from transition t, and Platform's time limit is
    stored as terminal; `variant` (ablations of those two, VARIANTS) changes either.
    -> (return, success, macro-actions)."""
    np, variant = domain.np, variant or {}
    env = domain.raw if learn else domain.eval_raw
    observe = domain.observe if learn else domain.eval_observe
    scale = domain.scale_action if learn else domain.eval_scale_action
    limit = TIME_LIMIT[domain.name]
    state = np.array(observe(env.reset()), dtype=np.float32)
    act, act_param, all_params = agent.act(state)
    total, t = 0.0, 0
    if learn:
        agent.start_episode()
    for _ in range(LOOP_STEPS[domain.name]):
        (next_obs, steps), reward, terminal, _ = env.step(scale(domain.pad_action(act, act_param)))
        t += 1
        ends = terminal or (limit is not None and t >= limit)  # gym 0.10's TimeLimit ends it ...
        if not variant.get("time_limit_bootstraps"):
            terminal = ends  # ... and its done is what their loop stores
        next_state = np.array(observe((next_obs, steps)), dtype=np.float32)
        late = variant.get("act_after_update") and learn
        if not late:
            next_act, next_act_param, next_all = agent.act(next_state)
        if learn:
            agent.step(
                state,
                (act, all_params),
                reward * reward_scale,
                next_state,
                (act, all_params) if late else (next_act, next_all),  # unused by their replay
                terminal,
                steps,
            )
        if late:
            next_act, next_act_param, next_all = agent.act(next_state)
        act, act_param, all_params, state = next_act, next_act_param, next_all, next_state
        total += reward
        if ends:
            break
    if learn:
        agent.end_episode()
    return total, domain.success(env, total), t


def evaluate(domain: Domain, agent, n: int) -> tuple[float, float]:
    """n greedy episodes (their evaluate(): ε = 0, no OU noise) on the evaluation env; the agent's
    random state and exploration are restored, so training goes on as if none had run."""
    saved = (agent.epsilon, agent.epsilon_final, agent.noise, agent.np_random.get_state())
    agent.epsilon, agent.epsilon_final, agent.noise = 0.0, 0.0, None
    runs = [episode(domain, agent, learn=False, reward_scale=1.0) for _ in range(n)]
    agent.epsilon, agent.epsilon_final, agent.noise = saved[:3]
    agent.np_random.set_state(saved[3])
    returns = [r for r, _, _ in runs]
    return float(sum(returns) / n), float(sum(s for _, s, _ in runs) / n)


# ---------------------------------------------------------------------------------------------
# our run-directory format (docs/run-format.md), written without pdgn_jax


def algo_name(variant: dict, agent: str = "mpdqn") -> str:
    """original-mpdqn (original-pdqn), or with a suffix per ablation (reported as an algorithm
    of its own)."""
    tags = (tag for key, tag in VARIANTS.values() if variant.get(key))
    return "-".join([AGENTS[agent], *tags])


def run_config(env: str, seeds: list[int], opts: dict, protocol: dict, variant: dict) -> dict:
    """config.json: ours for the keys both share (so `pdgn report` sets it beside ours), their
    run script's defaults under `original`, the ablations under `variant`."""
    o = opts
    return {
        "env": env,
        "env_overrides": {},
        "algo": algo_name(variant, o.get("_algo", "mpdqn")),
        "preset": "paper",
        "seeds": seeds,
        **protocol,
        "update_schedule": "step",
        "warmup_episodes": 0,
        "warmup_transitions": o["initial_memory_threshold"],
        "batch_size": o["batch_size"],
        "buffer_size": o["replay_memory_size"],
        "gamma": o["gamma"],
        "reward_scale": o.get("reward_scale", 1.0),
        "eps_start": 1.0,
        "eps_decay": (1.0 - o["epsilon_final"]) / o["epsilon_steps"],
        "eps_end": o["epsilon_final"],
        "lr_critic": o["learning_rate_actor"],
        "lr_actor": o["learning_rate_actor_param"],
        "lr_schedule": "constant",
        "tau": o["tau_actor"],
        "tau_actor": o["tau_actor_param"],
        "max_grad_norm": o["clip_grad"],
        "critic_hidden": list(o["layers"]),
        "policy_hidden": list(o["layers"]),
        "original": {"script": SCRIPTS[env], "defaults": o},
        "variant": variant,
    }


def write_json(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    tmp.replace(path)


class RecordingLoss:
    """Their Q loss (F.mse_loss), each value kept for the metrics rows; picklable."""

    def __init__(self, loss):
        self.loss, self.values = loss, []

    def __call__(self, predicted, expected):
        value = self.loss(predicted, expected)
        self.values.append(float(value.detach()))
        return value


def _rows_before(path: Path, episode: int) -> str:
    """The lines of a .jsonl whose episode is before `episode` (a resume drops the rest)."""
    if not path.exists():
        return ""
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["episode"] < episode:
                keep.append(line + "\n")
        except (json.JSONDecodeError, KeyError, TypeError):
            break  # a torn last line
    return "".join(keep)


def train(args) -> int:
    mpdqn, _ = enter(args, ("mpdqn", "gym_platform" if args.env == "platform" else "gym_goal"))
    import pickle

    import numpy as np
    import torch

    torch.set_num_threads(1)
    opts = script_defaults(mpdqn, args.env)
    if args.algo != "mpdqn":  # their PDQNAgent on the same script's defaults
        opts["_algo"] = args.algo
    protocol = dict(PROTOCOL, episodes=args.episodes)
    if args.quick:
        protocol.update(eval_every=args.eval_every, eval_episodes=2, final_eval_episodes=5)
    out = Path(args.out)
    if (out / "summary.json").exists() and not args.force:
        raise Problem(f"{out} holds a finished run (summary.json); --force to overwrite")
    out.mkdir(parents=True, exist_ok=True)
    import fcntl

    lock = open(out / "run.lock", "w")  # one process per run directory, as ours (pdgn.lock)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise Problem(f"{out} is in use by another process (run.lock)") from None
    variant = {key: True for flag, (key, _) in VARIANTS.items() if getattr(args, key)}
    if variant.get("our_env") and variant.get("our_env64"):
        raise Problem("--our-env and --our-env64: one env at a time")
    if (variant.get("our_env") or variant.get("our_env64")) and args.env != "platform":
        raise Problem(f"--our-env: only platform's env of ours is wired here, not {args.env}")
    if variant.get("time_limit_bootstraps") and TIME_LIMIT[args.env] is None:
        raise Problem(f"--time-limit-bootstraps: {args.env} has no time limit of gym's")
    config = run_config(args.env, [args.seed], opts, protocol, variant)
    config["original"]["torch"] = torch.__version__
    checkpoint = out / "checkpoint.pkl"
    if args.force:
        checkpoint.unlink(missing_ok=True)
    if checkpoint.exists():
        # RESUME: everything that draws a random number or learns is in the pickle
        stored = json.loads((out / "config.json").read_text())
        stored.setdefault("variant", {})  # written before the ablations existed
        if stored != json.loads(json.dumps(config)):
            raise Problem(f"{out} holds a run of other settings: another --out, or --force")
        with open(checkpoint, "rb") as f:
            saved = pickle.load(f)
        domain, agent, first, final = (
            saved["domain"],
            saved["agent"],
            saved["episode"],
            saved["final"],
        )
        np.random.set_state(saved["np_global"])
        elapsed = saved["elapsed"]
        if args.stop_at and first >= args.stop_at:
            print(f"{args.env} seed {args.seed}: already at episode {first} (--stop-at)")
            return 0
        print(f"{args.env} seed {args.seed}: resuming at episode {first}", flush=True)
    else:
        np.random.seed(args.seed)  # their run script's global seed
        domain = domain_class(variant)(args.env, args.seed, opts)
        agent = domain.make_agent(args.seed)
        if variant.get("our_agent") or variant.get("our_agent_their_init"):
            agent = our_agent(
                args.seed, opts, agent if variant.get("our_agent_their_init") else None
            )
        agent.loss_func = RecordingLoss(agent.loss_func)
        first, final, elapsed = 0, {}, 0.0
    write_json(out / "config.json", config)
    total, every = protocol["episodes"], protocol["eval_every"]
    for name in ("metrics.jsonl", "timing.jsonl"):  # rows past the checkpoint are recomputed
        (out / name).write_text(_rows_before(out / name, first))
    metrics = open(out / "metrics.jsonl", "a")
    timing = open(out / "timing.jsonl", "a")
    start = time.time() - elapsed
    chunk_start = time.time()
    for i in range(first, total):
        eps = float(agent.epsilon)
        del agent.loss_func.values[:]
        scale = opts.get("reward_scale", 1.0)
        ret, _, steps = episode(domain, agent, learn=True, reward_scale=scale, variant=variant)
        losses = agent.loss_func.values
        row = {
            "episode": i,
            "seed": args.seed,
            "train_reward": float(ret),
            "test_reward": None,
            "test_success": None,
            "epsilon": eps,
            "critic_loss": float(np.mean(losses)) if losses else None,
            "actor_loss": None,  # their update does not return it
            "trr_loss": None,
            "steps": steps,  # macro-actions of the training episode (Platform's limit: 200)
        }
        if i % every == every - 1 or i == total - 1:
            n = protocol["final_eval_episodes"] if i == total - 1 else protocol["eval_episodes"]
            row["test_reward"], row["test_success"] = evaluate(domain, agent, n)
            final = {"reward": row["test_reward"], "success": row["test_success"]}
            now = time.time()
            timing.write(
                json.dumps(
                    {
                        "episode": i,
                        "seconds": now - chunk_start,
                        "episodes_per_s": (i + 1 - max(first, (i // every) * every))
                        / (now - chunk_start),
                        "compile": False,
                        "backend": "cpu-torch",
                        "seed_axis": "none",
                    }
                )
                + "\n"
            )
            chunk_start = now
            print(
                f"{args.env} seed {args.seed} episode {i + 1}: test {row['test_reward']:.3f} "
                f"success {row['test_success']:.2f} eps {eps:.3f} {now - start:.0f} s",
                flush=True,
            )
        metrics.write(json.dumps(row) + "\n")
        if i % every == every - 1 and i < total - 1:
            # CHECKPOINT: rows first (fsynced), then the state that continues after them
            for f in (metrics, timing):
                f.flush()
                os.fsync(f.fileno())
            state = {
                "episode": i + 1,
                "agent": agent,
                "domain": domain,
                "np_global": np.random.get_state(),
                "final": final,
                "elapsed": time.time() - start,
            }
            tmp = checkpoint.with_name(f".{checkpoint.name}.tmp-{os.getpid()}")
            with open(tmp, "wb") as f:
                pickle.dump(state, f)
            tmp.replace(checkpoint)
            if args.stop_at and i + 1 >= args.stop_at:
                print(f"{args.env} seed {args.seed}: stopped at episode {i + 1} (--stop-at)")
                return 0
    metrics.close()
    timing.close()
    wall = time.time() - start
    write_json(
        out / "summary.json",
        {
            "env": args.env,
            "algo": config["algo"],
            "preset": "paper",
            "seeds": [args.seed],
            "episodes_total": total,
            "episodes_done": total,
            "complete": True,
            "status": "finished",
            "final_eval_episode": total - 1,
            "final_test_reward": [final["reward"]],
            "final_test_success": [final["success"]],
            "wall_seconds": wall,
        },
    )
    checkpoint.unlink(missing_ok=True)
    print(f"{args.env} seed {args.seed}: {total} episodes in {wall:.0f} s -> {out}")
    return 0


# ---------------------------------------------------------------------------------------------
# pack / unpack: what the report needs, in one small file


def _runs_below(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.rglob("config.json"))


def _number(x) -> float:
    """A metrics value as a float; null (or a missing key) as NaN."""
    return math.nan if x is None else float(x)


def _value(x: float):
    return None if math.isnan(x) else float(x)


def pack(args) -> int:
    import numpy as np

    dirs = [d for root in args.runs for d in _runs_below(Path(root))]
    if not dirs:
        raise Problem(f"no run directories (config.json) below {', '.join(args.runs)}")
    seeds, train_rewards, evals, walls, config = [], [], [], [], None
    for d in dirs:
        cfg = json.loads((d / "config.json").read_text())
        summary = (
            json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() else {}
        )
        if summary.get("status") != "finished":
            raise Problem(f"{d}: not finished (no summary.json saying so); pack finished runs only")
        shared = {k: v for k, v in cfg.items() if k != "seeds"}
        if shared["algo"].startswith(ALGO):
            shared.setdefault("variant", {})  # written before the ablations existed
        if config is not None and shared != config:
            raise Problem(f"{d}: its config differs from {dirs[0]}'s; pack one setting at a time")
        config = shared
        rows = [json.loads(line) for line in (d / "metrics.jsonl").read_text().splitlines()]
        for seed in cfg["seeds"]:
            mine = sorted((r for r in rows if r["seed"] == seed), key=lambda r: r["episode"])
            if len(mine) != cfg["episodes"]:
                raise Problem(f"{d}: seed {seed} has {len(mine)} of {cfg['episodes']} rows")
            seeds.append(seed)
            train_rewards.append([r["train_reward"] for r in mine])
            evals.append(
                [
                    (r["episode"], r["test_reward"], _number(r.get("test_success")))
                    for r in mine
                    if r["test_reward"] is not None
                ]
            )
            walls.append(_number(summary.get("wall_seconds")))
    if len(set(seeds)) != len(seeds):
        raise Problem(f"seeds {sorted(seeds)} repeat across {', '.join(map(str, dirs))}")
    order = np.argsort(seeds)
    target = Path(args.to)
    target.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        target,
        config=json.dumps(config),
        seeds=np.asarray(seeds)[order],
        train_reward=np.asarray(train_rewards, np.float32)[order],
        evals=np.asarray(evals, np.float64)[
            order
        ],  # [seed, evaluation, (episode, reward, success)]
        wall_seconds=np.asarray(walls, np.float64)[order],
    )
    print(
        f"packed {len(seeds)} seeds of {len(dirs)} run(s) -> {target} "
        f"({target.stat().st_size} bytes)"
    )
    return 0


def unpack(args) -> int:
    import numpy as np

    if not Path(args.packed).is_file():
        raise Problem(f"{args.packed}: no such file")
    data = np.load(args.packed)
    config = json.loads(str(data["config"]))
    seeds = [int(s) for s in data["seeds"]]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", {**config, "seeds": seeds})
    finals, successes = [], []
    with open(out / "metrics.jsonl", "w") as f:
        for k, seed in enumerate(seeds):
            tests = {int(e): (r, s) for e, r, s in data["evals"][k]}
            for episode_, reward in enumerate(data["train_reward"][k]):
                test = tests.get(episode_)
                f.write(
                    json.dumps(
                        {
                            "episode": episode_,
                            "seed": seed,
                            "train_reward": float(reward),
                            "test_reward": None if test is None else float(test[0]),
                            "test_success": None if test is None else _value(test[1]),
                        }
                    )
                    + "\n"
                )
            last = data["evals"][k][-1]
            finals.append(float(last[1]))
            successes.append(_value(float(last[2])))
    total = int(config["episodes"])
    write_json(
        out / "summary.json",
        {
            "env": config["env"],
            "algo": config["algo"],
            "preset": config["preset"],
            "seeds": seeds,
            "episodes_total": total,
            "episodes_done": total,
            "complete": True,
            "status": "finished",
            "final_eval_episode": total - 1,
            "final_test_reward": finals,
            "final_test_success": successes,
            "wall_seconds": [float(w) for w in data["wall_seconds"]],
        },
    )
    print(f"unpacked {len(seeds)} seeds -> {out}")
    return 0


def _rows(path: Path) -> list[dict]:
    """The rows of a .jsonl up to a torn last line (a run still going); [] if there is none."""
    rows = []
    for line in path.read_text().splitlines() if path.exists() else []:
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return rows


def truncate(args) -> int:
    """A copy of a run directory (ours or theirs) cut after episode `--at` − 1, an evaluation
    episode: a budget both sides have reached, for `pdgn report` while the long runs go on. Its
    final number is that evaluation (eval_episodes greedy episodes, not final_eval_episodes)."""
    src, out, at = Path(args.run), Path(args.out), args.at
    if not (src / "config.json").is_file():
        raise Problem(f"{src}: no config.json (not a run directory)")
    config = json.loads((src / "config.json").read_text())
    every = config.get("eval_every")
    if not (isinstance(every, int) and at >= every and at % every == 0):
        raise Problem(f"--at {at}: must be a multiple of the run's eval_every ({every})")
    rows = [r for r in _rows(src / "metrics.jsonl") if r["episode"] < at]
    finals, successes = [], []
    for seed in config["seeds"]:
        last = [r for r in rows if r["seed"] == seed and r["episode"] == at - 1]
        if len(last) != 1 or last[0].get("test_reward") is None:
            raise Problem(f"{src}: seed {seed} has no evaluation at episode {at - 1} yet")
        finals.append(last[0]["test_reward"])
        successes.append(last[0].get("test_success"))
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", {**config, "episodes": at})
    with open(out / "metrics.jsonl", "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    summary = {
        "env": config["env"],
        "algo": config["algo"],
        "preset": config.get("preset"),
        "seeds": config["seeds"],
        "episodes_total": at,
        "episodes_done": at,
        "complete": True,
        "status": "finished",
        "final_eval_episode": at - 1,
        "final_test_reward": finals,
        "final_test_success": successes,
        "truncated_from": str(src),
        # wall time to the cut: the timing rows' seconds (one per chunk; resumes excluded)
        "wall_seconds": sum(r["seconds"] for r in _rows(src / "timing.jsonl") if r["episode"] < at),
    }
    write_json(out / "summary.json", summary)
    print(f"{src} cut at episode {at} -> {out}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="one seed of their MP-DQN into a run directory")
    t.add_argument("--env", choices=SCRIPTS, required=True)
    t.add_argument("--seed", type=int, required=True)
    t.add_argument("--episodes", type=int, default=PROTOCOL["episodes"])
    t.add_argument("--out", required=True, help="the run directory to write")
    t.add_argument("--force", action="store_true", help="overwrite a finished run")
    t.add_argument(
        "--stop-at",
        type=int,
        metavar="N",
        help="stop at the first checkpoint at or past episode N; the same command without it "
        "goes on to --episodes (breadth first over seeds)",
    )
    t.add_argument(
        "--algo",
        choices=AGENTS,
        default="mpdqn",
        help="their MultiPassPDQNAgent (MP-DQN, the run script's default) or PDQNAgent (P-DQN)",
    )
    t.add_argument("--quick", action="store_true", help="tiny evaluations (a smoke test)")
    for flag, (key, tag) in VARIANTS.items():
        t.add_argument(flag, dest=key, action="store_true", help=f"ablation (algo suffix -{tag})")
    t.add_argument("--eval-every", type=int, default=PROTOCOL["eval_every"], help="with --quick")
    for name, (var, _) in REPOS.items():
        t.add_argument("--" + name.replace("_", "-"), dest=name, metavar="DIR", help=f"or {var}")
    p = sub.add_parser("pack", help="run directories -> one small .npz (what the report reads)")
    p.add_argument("runs", nargs="+", help="run directories, or folders above them")
    p.add_argument("--to", required=True, metavar="FILE.npz")
    u = sub.add_parser("unpack", help="a packed .npz -> one run directory of our format")
    u.add_argument("packed", metavar="FILE.npz")
    u.add_argument("--out", required=True, metavar="DIR")
    c = sub.add_parser("truncate", help="a run directory cut at an evaluation episode (a copy)")
    c.add_argument("run", metavar="RUN")
    c.add_argument("--at", type=int, required=True, metavar="EPISODES")
    c.add_argument("--out", required=True, metavar="DIR")
    args = parser.parse_args(argv)
    commands = {"train": train, "pack": pack, "unpack": unpack, "truncate": truncate}
    try:
        return commands[args.command](args)
    except Problem as e:
        print(f"pamdp_original: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
