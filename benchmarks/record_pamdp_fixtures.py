"""Record tests/fixtures/pamdp_original/*.npz from cycraig/MP-DQN's own P-DQN and MP-DQN agents.

Not project code: it runs in the original's venv (`make install-original`) with the checkouts of
benchmarks/pamdp_original.py, and writes what tests/test_bester_equivalence.py replays through
`bester-pdqn` / `bester-mpdqn` without torch:

    .venv-orig/bin/python benchmarks/record_pamdp_fixtures.py \\
        --mpdqn /work/orig/MP-DQN --gym-platform /work/orig/gym-platform \\
        --gym-goal /work/orig/gym-goal          # or MPDQN_REPO, GYM_PLATFORM_REPO, GYM_GOAL_REPO

For each domain (Platform, Goal) and agent (PDQNAgent, MultiPassPDQNAgent): their agent as their
run script builds it (step sizes, τ, γ, clip_grad, output-layer init std, inverting gradients,
the pass-through layer), but `--hidden` wide (default 16, theirs 128/256: the same code path,
smaller files), on `--batch` transitions per update, and with clip_grad set where clipping binds
(main); its replay filled by their agent acting in their env through their wrappers; then 10
batches drawn by their Memory.sample and fed, one per update, to their `_optimize_td_loss`.
Recorded: the initial weights, the batches (in their [−1, 1] parameter units), after every
update the four networks' weights, their Q loss, their actor objective mean Σ_k Q and both
gradient norms before clipping (clip_grad_norm_'s return), and their greedy action (ε = 0, no
noise) before and after the updates on 50 states of the replay and of the observation box.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from itertools import zip_longest
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from pamdp_original import Domain, Problem, enter, script_defaults  # noqa: E402

OUT = Path(__file__).parents[1] / "tests" / "fixtures" / "pamdp_original"
AGENTS = ("pdqn", "mpdqn")
UPDATES, STATES = 10, 50


def record(env: str, algo: str, args, np, torch, clip_grad: float) -> dict:
    opts = dict(script_defaults(None, env), layers=(args.hidden,), batch_size=args.batch)
    opts.update(_algo=algo, clip_grad=clip_grad)
    seed = args.seed
    np.random.seed(seed)
    domain = Domain(env, seed, opts)
    agent = domain.make_agent(seed)
    # FILL: their agent acts in their env (ε-greedy, OU noise) until the replay holds enough
    while agent.replay_memory.nb_entries < args.fill:
        state = np.array(domain.observe(domain.raw.reset()), dtype=np.float32)
        act, param, all_params = agent.act(state)
        for _ in range(200):
            (obs, steps), reward, terminal, _ = domain.raw.step(
                domain.scale_action(domain.pad_action(act, param))
            )
            next_state = np.array(domain.observe((obs, steps)), dtype=np.float32)
            a2, p2, all2 = agent.act(next_state)
            scale = opts.get("reward_scale", 1.0)
            agent._add_sample(
                state,
                np.concatenate(([act], all_params)).ravel(),
                reward * scale,
                next_state,
                np.concatenate(([a2], all2)).ravel(),
                terminal=terminal,
            )
            act, param, all_params, state = a2, p2, all2, next_state
            if terminal:
                break
        agent.end_episode()  # ε decays, so the replay holds greedy kinds too

    # past their thresholds (_step counts agent.step calls; the replay was filled without them)
    agent._step = max(agent.replay_memory.nb_entries, agent.initial_memory_threshold)
    nets = {
        "q": agent.actor,
        "x": agent.actor_param,
        "q_target": agent.actor_target,
        "x_target": agent.actor_param_target,
    }

    snapshots: dict[str, list] = {}  # "net/param" -> its value at init and after each update

    def snapshot() -> None:
        for net, module in nets.items():
            for name, p in module.state_dict().items():
                snapshots.setdefault(f"{net}/{name}", []).append(p.detach().numpy().copy())

    out: dict = {}
    snapshot()
    initial = copy.deepcopy(agent)  # for the greedy actions before the updates

    def greedy(of, states):
        saved = (of.epsilon, of.noise, of.np_random.get_state())
        of.epsilon, of.noise = 0.0, None
        acts = [of.act(s) for s in states]
        of.epsilon, of.noise = saved[:2]
        of.np_random.set_state(saved[2])
        kinds = np.array([a for a, _, _ in acts], np.int32)
        return kinds, np.stack([p for _, _, p in acts]).astype(np.float32)

    # UPDATE: their _optimize_td_loss on each recorded batch, its losses and norms recorded
    q_outputs, norms, q_losses, objectives, batches = [], [], [], [], {}
    forward = agent.actor.forward

    def recording_forward(*a, **k):
        q = forward(*a, **k)
        q_outputs.append(float(torch.mean(torch.sum(q, 1)).detach()))
        return q

    agent.actor.forward = recording_forward
    clip = torch.nn.utils.clip_grad_norm_

    def recording_clip(parameters, max_norm, *a, **k):
        norm = clip(parameters, max_norm, *a, **k)
        norms.append(float(norm))
        return norm

    torch.nn.utils.clip_grad_norm_ = recording_clip
    mse = agent.loss_func

    def recording_loss(predicted, expected):
        loss = mse(predicted, expected)
        q_losses.append(float(loss.detach()))
        return loss

    agent.loss_func = recording_loss
    sample = agent.replay_memory.sample
    try:
        for _ in range(UPDATES):
            batch = sample(agent.batch_size, random_machine=agent.np_random)
            for name, value in zip(("obs", "action", "reward", "next_obs", "terminal"), batch):
                batches.setdefault(f"batch/{name}", []).append(value.copy())
            agent.replay_memory.sample = lambda *a, batch=batch, **kw: batch
            del q_outputs[:]
            agent._optimize_td_loss()
            snapshot()
            # forward calls: the Q loss's, then the actor objective's (the updated Q-network);
            # ours logs −mean Σ_k Q (losses.actor_objective)
            objectives.append(-q_outputs[1])
    finally:
        torch.nn.utils.clip_grad_norm_ = clip
        agent.replay_memory.sample = sample
        agent.actor.forward = forward
    out.update({k: np.stack(v) for k, v in {**snapshots, **batches}.items()})
    out["critic_loss"] = np.array(q_losses)
    out["actor_objective"] = np.array(objectives)
    out["grad_norm"] = np.array(norms).reshape(UPDATES, 2)  # [update, (Q-network, x-network)]
    # PROBE: 50 states of the replay and of the observation box [−1, 1]^d, as many of each
    # (greedy kind before, greedy kind after the updates) as there are, so that a mix-up of
    # kinds would show; the greedy actions on them before and after
    replay = agent.replay_memory.states.data[: agent.replay_memory.nb_entries]
    box = np.random.RandomState(seed).uniform(-1, 1, (1000, replay.shape[1])).astype(np.float32)
    pool = np.concatenate([replay, box])
    pairs = greedy(initial, pool)[0] * agent.num_actions + greedy(agent, pool)[0]
    rounds = [np.flatnonzero(pairs == p) for p in np.unique(pairs)]
    picked = [i for tier in zip_longest(*rounds) for i in tier if i is not None][:STATES]
    out["probe_states"] = probe = pool[np.sort(picked)].copy()
    for tag, of in (("init", initial), ("final", agent)):
        out[f"{tag}/greedy_kind"], out[f"{tag}/greedy_x"] = greedy(of, probe)
    W, b = domain.passthrough()
    meta = {
        "env": env,
        "algo": algo,
        "agent": type(agent).__name__,
        "seed": seed,
        "hidden": args.hidden,
        "batch_size": args.batch,
        "fill": args.fill,
        "learning_rate_actor": opts["learning_rate_actor"],
        "learning_rate_actor_param": opts["learning_rate_actor_param"],
        "tau_actor": opts["tau_actor"],
        "tau_actor_param": opts["tau_actor_param"],
        "gamma": opts["gamma"],
        "clip_grad": opts["clip_grad"],
        "inverting_gradients": opts["inverting_gradients"],
        "zero_index_gradients": opts["zero_index_gradients"],
        "torch": torch.__version__,
        "numpy": np.__version__,
    }
    out["meta"] = json.dumps(meta)
    out["passthrough_weight"], out["passthrough_bias"] = W, b
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hidden", type=int, default=16, help="hidden width of both networks")
    parser.add_argument("--batch", type=int, default=32, help="transitions per update")
    parser.add_argument("--fill", type=int, default=400, help="replay transitions to draw from")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default=str(OUT))
    for name in ("mpdqn", "gym_platform", "gym_goal"):
        parser.add_argument("--" + name.replace("_", "-"), dest=name, metavar="DIR")
    args = parser.parse_args(argv)
    try:
        enter(args, ("mpdqn", "gym_platform", "gym_goal"))
    except Problem as e:
        print(f"record_pamdp_fixtures: {e}", file=sys.stderr)
        return 2
    import numpy as np
    import torch

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for env in ("platform", "goal"):
        for algo in AGENTS:
            # once without clipping, for the gradient norms; then clip_grad = the median of the
            # parameter network's, so clipping binds in about half of its updates (their
            # defaults, 10 and 1, never bind on these batches: clipping would go untested)
            dry = record(env, algo, args, np, torch, clip_grad=1e9)
            clip = float(np.median(dry["grad_norm"][:, 1]))
            arrays = record(env, algo, args, np, torch, clip_grad=clip)
            path = out / f"{env}-{algo}.npz"
            np.savez_compressed(path, **arrays)
            norms = arrays["grad_norm"]
            print(
                f"{path}: {path.stat().st_size} bytes; Q loss {arrays['critic_loss'][0]:.3g} -> "
                f"{arrays['critic_loss'][-1]:.3g}; grad norms Q {norms[:, 0].min():.3g}-"
                f"{norms[:, 0].max():.3g}, x {norms[:, 1].min():.3g}-{norms[:, 1].max():.3g} "
                f"(clip {json.loads(str(arrays['meta']))['clip_grad']})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
