"""Their first Platform episodes replayed through *our* loop, with every random choice of theirs
injected: issue 19's deterministic route to where the two runs part (docs/pamdp-original.md).

Not project code: a diagnosis script for the hybrid venv (make install-hybrid: the project,
torch 2.13 CPU, gym 0.26.2). Two halves, one process:

1. RECORD. cycraig/MP-DQN's MP-DQN runs `--episodes` training episodes of Platform with their run
   script's defaults (pamdp_original.py's Domain, agent and episode loop, acting after the
   update as ours does), with each RandomState that draws wrapped so that every draw is kept:
   the agent's (the ε coin, the random kind, the OU normals, the replay indices) and the env's
   (every sub-step's player and enemy normals, a jump's two). Kept too: their initial weights,
   every act (x(s), ε, the kind, the OU sample), every Q loss, their replay memory at the end.
2. REPLAY. Our trainer (`Trainer._step_episode`: the "step" schedule's episode of one seed,
   `paper` preset; our ε schedule and warm-up between episodes; jitted) runs the same
   episodes from their initial weights with four random functions replaced by `io_callback`s
   that hand out their draws in order: the ε coin and random kind
   (exploration.epsilon_greedy as agents_bester calls it; our ε schedule decides), the OU
   process (their normals into our update of it, or with `--ou-values` their process's values),
   the env noise (platform.noise_draws) and the replay indices (step_schedule.sample). Their acts
   on a terminal state (their loop acts once more after the last step; ours does not) are left
   out of the tape. Everything else is ours: env, ε schedule, OU update, replay, update timing,
   targets, optimiser.

Then the two are compared transition by transition (their replay memory against ours: o, kind,
parameters, reward, o', terminal), act by act (x(s); the greedy kind where theirs was greedy;
ε) and update by update (the Q loss); the first place each parts by more than `--tol` is
printed. Results and their reading: docs/pamdp-original.md.

    .venv-hybrid/bin/python benchmarks/pamdp_replay.py --seed 1 --episodes 600 --ou-values --x64 \\
        --mpdqn /work/orig/MP-DQN --gym-platform /work/orig/gym-platform   # or MPDQN_REPO, ...
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
from pamdp_original import Problem, RecordingLoss, enter, episode, script_defaults

DRAWS = ("uniform", "choice", "randn", "random_integers", "normal", "randint", "random_sample")


class Recorder:
    """A RandomState that keeps every draw: (method, args, value) appended to `log`. `normal`
    keeps the standard normal z it scales (loc + scale·z: the same numbers, bit for bit, as
    RandomState.normal, which draws the same gauss)."""

    def __init__(self, rs, log: list):
        self._rs, self._log = rs, log

    def normal(self, loc=0.0, scale=1.0, size=None):
        z = self._rs.standard_normal(size)
        self._log.append(("normal", (loc, scale), z))
        return loc + scale * z

    def __getattr__(self, name):
        f = getattr(self._rs, name)
        if name not in DRAWS:
            return f

        def draw(*a, **k):
            with warnings.catch_warnings():  # their Memory draws with random_integers
                warnings.simplefilter("ignore", DeprecationWarning)
                value = f(*a, **k)
            self._log.append((name, a, value))
            return value

        return draw


# ---------------------------------------------------------------------------------------------
# 1. their run, every draw kept


def record(seed: int, episodes: int, mpdqn, starts=(0,)) -> list[dict]:
    """Their run to max(starts) + `episodes` episodes -> for each start, what the replay of
    episodes start .. start + episodes − 1 needs (with their whole state at `start` in
    rec["state"] when start > 0: the re-synchronised replay)."""
    import torch

    torch.set_num_threads(1)
    from pamdp_original import Domain

    opts = script_defaults(mpdqn, "platform")
    np.random.seed(seed)  # their run script's global seed
    domain = Domain("platform", seed, opts)
    agent = domain.make_agent(seed)
    agent.loss_func = RecordingLoss(agent.loss_func)
    weights = snapshot(agent)  # before any update: what our agent starts from
    agent_log, env_log = [], []
    agent.np_random = Recorder(agent.np_random, agent_log)
    agent.noise.random = agent.np_random
    env = domain.raw
    env.np_random = Recorder(env.np_random, env_log)
    for entity in (env.player, env.enemy1, env.enemy2):
        entity.np_random = env.np_random
    acts, steps, updates, appended = [], [], [], []
    append0 = agent.replay_memory.append

    def append(state, action, reward, next_state, next_action=None, terminal=False, **kw):
        kept = (state.copy(), np.asarray(action).copy(), reward, next_state.copy(), terminal)
        appended.append(kept)
        return append0(state, action, reward, next_state, next_action, terminal, **kw)

    agent.replay_memory.append = append
    act0 = agent.act

    def act(state):
        n0 = len(agent_log)
        with torch.no_grad():
            x = agent.actor_param.forward(torch.from_numpy(state)).numpy().copy()
        kind, param, all_params = act0(state)
        u = agent_log[n0][2]
        acts.append(
            dict(
                x=x,
                u=float(u),
                epsilon=float(agent.epsilon),
                kind=int(kind),
                random_kind=int(kind) if u < agent.epsilon else -1,
                ou_normals=next(v for name, _, v in agent_log[n0:] if name == "randn").copy(),
                ou=agent.noise.X.copy(),
            )
        )
        return kind, param, all_params

    step0 = env.step

    def step(action):
        n0 = len(env_log)
        out = step0(action)
        (_, substeps), _, _, _ = out
        steps.append(
            dict(kind=int(action[0]), substeps=int(substeps), z=[v for _, _, v in env_log[n0:]])
        )
        return out

    agent.act, env.step = act, step
    optimize0 = agent._optimize_td_loss

    def optimize():
        n0 = len(agent_log)
        optimize0()
        (idx,) = [v for name, _, v in agent_log[n0:] if name == "random_integers"]
        updates.append(dict(index=np.asarray(idx), loss=agent.loss_func.values[-1]))

    agent._optimize_td_loss = optimize
    returns, terminal_acts, cuts = [], [], {}
    scale = opts.get("reward_scale", 1.0)
    ends = {k + episodes for k in starts}
    for e in range(max(ends) + 1):
        if e in ends or e in starts:  # where a replay begins or ends: the tapes' cursors
            state = their_state(agent) if e in starts and e > 0 else None
            cuts[e] = dict(
                acts=len(acts), steps=len(steps), updates=len(updates), stored=len(appended),
                state=state,
            )  # fmt: skip
        if e == max(ends):
            break
        first = len(acts)
        ret, _, t = episode(domain, agent, True, scale, {"act_after_update": True})
        if len(acts) - first != t + 1:
            raise Problem(f"episode {e}: {len(acts) - first} acts for {t} steps")
        terminal_acts.append(len(acts) - 1)  # their act on the state the episode ended in
        returns.append(ret)
    limit = agent.replay_memory.limit
    recs = []
    for start in starts:
        a, b = cuts[start], cuts[start + episodes]
        held = appended[max(0, a["stored"] - limit) : a["stored"]]  # their replay at `start`
        new = appended[a["stored"] : b["stored"]]  # what the replayed episodes stored
        if len(new) > limit:
            raise Problem(f"{len(new)} transitions from episode {start} on overfill their replay")
        used = sorted(set(range(a["acts"], b["acts"])) - set(terminal_acts))
        recs.append(
            dict(
                weights=weights,
                state=a["state"],
                start=start,
                stored_before=a["stored"],
                limit=limit,
                held=_columns(held),
                acts=[acts[i] for i in used],
                steps=steps[a["steps"] : b["steps"]],
                updates=updates[a["updates"] : b["updates"]],
                memory=_columns(new),
                returns=np.asarray(returns[start : start + episodes]),
            )
        )
    return recs


def _columns(transitions) -> dict:
    """Transitions as their Memory stores them (o, [kind, x], r, o′, terminal) -> arrays."""
    if not transitions:
        return dict(obs=np.zeros((0, 9)), action=np.zeros((0, 4)), reward=np.zeros(0),
                    next_obs=np.zeros((0, 9)), terminal=np.zeros(0))  # fmt: skip
    obs, action, reward, next_obs, terminal = zip(*transitions)
    f = np.float32  # their RingBuffers' dtype
    return dict(
        obs=np.asarray(obs, f),
        action=np.asarray(action, f),
        reward=np.asarray(reward, f),
        next_obs=np.asarray(next_obs, f),
        terminal=np.asarray(terminal, f),
    )


def their_state(agent):
    """Everything their agent learns with, as it is now: the four networks, both Adams' moments
    and step counts (per parameter, by name), the OU process and the update count."""
    from types import SimpleNamespace

    def adam(opt, module):
        moments = {}
        for name, p in module.named_parameters():
            st = opt.state.get(p)
            if st:
                moments[name] = (
                    st["exp_avg"].numpy().copy(),
                    st["exp_avg_sq"].numpy().copy(),
                    int(st["step"]),
                )
        return moments

    targets = snapshot(agent)
    targets.actor, targets.actor_param = agent.actor_target, agent.actor_param_target
    import copy

    return SimpleNamespace(
        online=snapshot(agent),
        target=copy.deepcopy(targets),
        critic_adam=adam(agent.actor_optimiser, agent.actor),
        actor_adam=adam(agent.actor_param_optimiser, agent.actor_param),
        noise=agent.noise.X.copy(),
        updates=int(agent.updates),
    )


def snapshot(agent):
    """Their agent's two networks as they are now, copied (what their_weights reads)."""
    import copy
    from types import SimpleNamespace

    return SimpleNamespace(
        actor=copy.deepcopy(agent.actor), actor_param=copy.deepcopy(agent.actor_param)
    )


# ---------------------------------------------------------------------------------------------
# 2. our loop, their draws


def their_slot(index, buffer):
    """Their replay index -> the slot of ours that holds the same transition. Theirs counts from
    its oldest transition (their RingBuffer reads data[(start + index) % limit]); ours writes
    slot after slot, so once full its oldest is at `position`. Both hold the same transitions
    in the same order when ours was filled with theirs, oldest first (`load`)."""
    import jax.numpy as jnp

    oldest = jnp.where(buffer.size == buffer.capacity, buffer.position, 0)
    return (index + oldest) % buffer.capacity


class Tapes:
    """Their draws in the order our loop asks for them, each with a cursor; what our loop did
    with them is logged beside."""

    def __init__(self, rec: dict, ou_values: bool, max_substeps: int, jump_kinds):
        acts = rec["acts"]
        self.u = np.array([a["u"] for a in acts])
        self.random_kind = np.array([a["random_kind"] for a in acts], np.int32)
        self.ou = np.array([a["ou"] if ou_values else a["ou_normals"] for a in acts])
        self.noise, self.jump = [], []
        for i, s in enumerate(rec["steps"]):
            z = s["z"]  # a jump's two normals come as one draw of size 2, first
            jumped = len(z) > 0 and np.size(z[0]) == 2
            jump = np.asarray(z[0], np.float64) if jumped else np.zeros(2)
            rest = np.array([float(v) for v in z[1 if jumped else 0 :]])
            if jumped and s["kind"] not in jump_kinds:
                raise Problem(f"env step {i}: jump noise drawn for kind {s['kind']}")
            if len(rest) != 2 * s["substeps"]:
                raise Problem(f"env step {i}: {len(rest)} normals for {s['substeps']} sub-steps")
            if s["substeps"] > max_substeps:
                raise Problem(
                    f"env step {i}: {s['substeps']} sub-steps, ours allows {max_substeps}"
                )
            noise = np.zeros((max_substeps, 2))
            noise[: s["substeps"]] = rest.reshape(-1, 2)
            self.noise.append(noise)
            self.jump.append(jump)
        self.index = [u["index"].astype(np.int32) for u in rec["updates"]]
        self.cursor = dict(act=0, ou=0, env=0, update=0)
        self.log = dict(act=[], loss=[], short=[])

    def _next(self, name, n):
        i = self.cursor[name]
        self.cursor[name] += 1
        if i >= n:
            self.log["short"].append(name)
        return i

    def eps(self, greedy_kind, greedy_x, epsilon):
        i = self._next("act", len(self.u))
        self.log["act"].append(
            dict(
                kind=np.asarray(greedy_kind).copy(),
                x=np.asarray(greedy_x).copy(),
                eps=float(epsilon),
            )
        )
        if i >= len(self.u):
            return np.full((1,), 2.0), np.full((1,), -1, np.int32)
        return np.array([self.u[i]]), np.array([self.random_kind[i]], np.int32)

    def ou_draw(self, shape, dtype):
        i = self._next("ou", len(self.ou))
        if i >= len(self.ou):
            return np.zeros(shape, dtype)
        return self.ou[i].reshape(shape).astype(dtype)

    def env_draw(self, substeps, dtype):
        i = self._next("env", len(self.noise))
        if i >= len(self.noise):  # the evaluation after the last episode: not compared
            return np.zeros((substeps, 2), dtype), np.zeros((2,), dtype)
        return self.noise[i].astype(dtype), self.jump[i].astype(dtype)

    def batch(self, batch_size):
        i = self._next("update", len(self.index))
        if i >= len(self.index):
            return np.zeros((batch_size,), np.int32)
        return self.index[i]

    def loss(self, value):
        self.log["loss"].append(float(value))


def replay(rec: dict, episodes: int, ou_values: bool, x64: bool):
    import jax

    if x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jax.experimental import io_callback

    import envs_jax.platform as platform
    import pdgn_jax.learner.agents_bester as agents_bester
    import pdgn_jax.learner.step_schedule as step_schedule
    from pdgn_jax.config import resolve
    from pdgn_jax.learner import replay as replay_module
    from pdgn_jax.learner.trainer import Trainer

    config = resolve("platform", "bester-mpdqn", "paper", {"episodes": episodes})
    if not config.ou_noise:
        raise Problem("the paper preset has ou_noise off: the OU tape would be unused")
    trainer = Trainer(config)
    env = trainer.env
    tapes = Tapes(rec, ou_values, env.config.max_substeps, jump_kinds={1, 2})
    f = jnp.float64 if x64 else jnp.float32

    def eps_greedy(key, epsilon, greedy_kind, greedy_x, num_kinds, low, high, **_):
        u, k = io_callback(
            tapes.eps,
            (
                jax.ShapeDtypeStruct(greedy_kind.shape, f),
                jax.ShapeDtypeStruct(greedy_kind.shape, jnp.int32),
            ),
            greedy_kind,
            greedy_x,
            epsilon,
            ordered=True,
        )
        event = u < epsilon
        return jnp.where(event, k, greedy_kind), greedy_x  # x_random: unused with OU noise

    def noise(key, substeps, dtype):
        return io_callback(
            lambda: tapes.env_draw(substeps, dtype),
            (jax.ShapeDtypeStruct((substeps, 2), dtype), jax.ShapeDtypeStruct((2,), dtype)),
            ordered=True,
        )

    def sample(buffer, key, batch_size):
        index = io_callback(
            lambda: tapes.batch(batch_size),
            jax.ShapeDtypeStruct((batch_size,), jnp.int32),
            ordered=True,
        )
        return replay_module._transitions(buffer, their_slot(index, buffer))

    update0 = agents_bester.BesterAgent.update

    def explore(self, state, obs, neighbors, mask, env_state, key, epsilon):
        shape, dtype = state.noise.shape, state.noise.dtype
        draw = io_callback(
            lambda: tapes.ou_draw(shape, dtype), jax.ShapeDtypeStruct(shape, dtype), ordered=True
        )
        c = self.config
        if ou_values:  # their process's value, as is
            state = state.replace(noise=draw)
        else:  # their normal, into our OU update (BesterAgent.explore's line)
            x = state.noise
            state = state.replace(noise=x - c.ou_theta * x + c.ou_sigma * draw)
        action, kind = self.act(state, obs, neighbors, mask, env_state, key, epsilon, False)
        return action, kind, state

    def update(self, state, batch, key):
        state, row = update0(self, state, batch, key)
        io_callback(tapes.loss, None, row["critic_loss"], ordered=True)
        return state, row

    patches = [
        (agents_bester, "epsilon_greedy", eps_greedy),
        (platform, "noise_draws", noise),
        (step_schedule, "sample", sample),
        (agents_bester.BesterAgent, "explore", explore),
        (agents_bester.BesterAgent, "update", update),
    ]
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    for owner, name, new in patches:
        setattr(owner, name, new)
    try:
        return _replay(rec, episodes, config, trainer, tapes)
    finally:  # the next replay patches the functions themselves, not these
        for owner, name, old in originals:
            setattr(owner, name, old)


def _replay(rec: dict, episodes: int, config, trainer, tapes) -> dict:
    import jax
    import jax.numpy as jnp
    from pamdp_our_agent import their_weights, their_whole_state

    from pdgn_jax.learner.schedules import epsilon as epsilon_schedule

    seed = trainer.init_seed(jax.random.PRNGKey(0))
    start = rec["start"]
    if start:  # re-synchronised: their whole state at episode `start`, their replay loaded
        seed = seed.replace(agent=their_whole_state(trainer.agent, seed.agent, rec["state"]))
        seed = seed.replace(buffer=load(trainer, seed.buffer, rec["held"]))
    else:
        seed = seed.replace(agent=their_weights(trainer.agent, seed.agent, rec["weights"]))
    held = int(seed.buffer.size)

    def run(agent, buffer):
        """Trainer.episode's training half, episode after episode: our ε schedule and warm-up,
        then the step schedule's episode (run_episode). Its evaluation is left out: a greedy
        episode draws env noise too, vmapped, where an ordered callback cannot go."""
        key = jax.random.PRNGKey(0)  # every draw that matters comes from the tapes

        def body(carry, _):
            agent, buffer, episode = carry
            eps = epsilon_schedule(config, episode)
            learn = episode >= config.warmup_episodes
            agent, buffer, ret, losses, n = trainer._step_episode(
                agent, buffer, key, eps, learn, {}
            )
            row = dict(train_reward=ret, epsilon=eps, gradient_steps=n, **losses)
            return (agent, buffer, episode + 1), row

        init = (agent, buffer, jnp.full((), start, jnp.int32))
        (agent, buffer, _), metrics = jax.lax.scan(body, init, None, length=episodes)
        return agent, buffer, metrics

    _, buffer, metrics = jax.jit(run)(seed.agent, seed.buffer)
    jax.effects_barrier()
    if bool(buffer.overflowed):
        raise Problem("our replay's frame ring overflowed")
    added = tapes.cursor["env"]  # every training step stores one transition (Platform)
    if added > buffer.capacity:
        raise Problem(f"ours stored {added} transitions, more than its replay holds")
    slots = (held + np.arange(added)) % buffer.capacity  # what the replayed episodes stored
    buffer = jax.tree.map(lambda a: np.asarray(a)[slots], jax.device_get(buffer.data))
    return dict(
        tapes=tapes,
        buffer=buffer,
        size=added,
        metrics=jax.device_get(metrics),
        from_env=lambda p: np.asarray(trainer.agent.from_env(jnp.asarray(p))),
    )


def load(trainer, buffer, held: dict):
    """Our empty replay with their transitions added, oldest first (their [kind, x] in [−1, 1]
    units -> our kind and parameters in env units)."""
    import jax.numpy as jnp

    from pdgn_jax.learner.replay import Transition, add

    n = len(held["reward"])
    if n == 0:
        return buffer
    kind = jnp.asarray(held["action"][:, 0].astype(np.int32))[:, None]
    f = buffer.frames.dtype
    batch = Transition(
        obs=jnp.asarray(held["obs"], f)[:, None, :],
        action=kind,
        kind=kind,
        param=trainer.agent.to_env(jnp.asarray(held["action"][:, 1:], f))[:, None, :],
        neighbors=jnp.zeros((n, 1, 0), jnp.int32),
        neighbor_mask=jnp.zeros((n, 1, 0), bool),
        reward=jnp.asarray(held["reward"], f)[:, None],
        next_obs=jnp.asarray(held["next_obs"], f)[:, None, :],
        terminal=jnp.asarray(held["terminal"] > 0.5),
    )
    buffer = add(buffer, batch, jnp.ones((n,), bool))
    if bool(buffer.overflowed) or int(buffer.size) != n:
        raise Problem(f"their {n} transitions do not fit our replay")
    return buffer


# ---------------------------------------------------------------------------------------------
# 3. where they part


def first_part(rec: dict, ours: dict, tol: float) -> list[str]:
    """Lines describing the comparison; the first difference beyond `tol` of each kind."""
    out = []
    mem, buf = rec["memory"], ours["buffer"]
    n_theirs, n_ours = len(mem["reward"]), ours["size"]
    out.append(f"transitions stored: theirs {n_theirs}, ours {n_ours}")
    n = min(n_theirs, n_ours)
    kind_ours = np.asarray(buf.kind)[:n, 0]
    param_ours = ours["from_env"](np.asarray(buf.param)[:n, 0])
    cols = {
        "obs": (mem["obs"][:n], np.asarray(buf.obs)[:n, 0]),
        "kind": (mem["action"][:n, 0], kind_ours),
        "param": (mem["action"][:n, 1:], param_ours),
        "reward": (mem["reward"][:n], np.asarray(buf.reward)[:n, 0]),
        "next_obs": (mem["next_obs"][:n], np.asarray(buf.next_obs)[:n, 0]),
        "terminal": (mem["terminal"][:n] > 0.5, np.asarray(buf.terminal)[:n]),
    }
    first = n
    for name, (a, b) in cols.items():
        d = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).reshape(n, -1).max(1)
        bad = np.flatnonzero(d > tol)
        out.append(
            f"  {name}: max |theirs - ours| {d.max():.3g}"
            + (
                f"; first beyond {tol:g} at transition {bad[0]} ({d[bad[0]]:.3g})"
                if len(bad)
                else ""
            )
        )
        if len(bad):
            first = min(first, int(bad[0]))
    out.append(f"first transition that parts: {first if first < n else 'none'} of {n}")
    limit = rec.get("limit", np.inf)
    if rec.get("stored_before", 0) + n > limit:
        wrap = max(0, limit - rec["stored_before"])
        out.append(f"their replay ({limit}) full: from transition {wrap} on, each drops its oldest")
    t = ours["tapes"]
    out.append(
        f"draws used by ours: acts {t.cursor['act']} of {len(t.u)}, env steps {t.cursor['env']} "
        f"of {len(t.noise)} (+ evaluation), updates {t.cursor['update']} of {len(t.index)}"
    )
    # acts: x(s) and the greedy kind (theirs: where it was greedy)
    acts = rec["acts"]
    m = min(len(acts), len(t.log["act"]))
    dx = np.array([np.abs(acts[i]["x"] - t.log["act"][i]["x"][0]).max() for i in range(m)])
    greedy = [i for i in range(m) if acts[i]["random_kind"] < 0]
    kinds = [i for i in greedy if acts[i]["kind"] != int(t.log["act"][i]["kind"][0])]
    deps = np.array([abs(acts[i]["epsilon"] - t.log["act"][i]["eps"]) for i in range(m)])
    out.append(
        f"acts: max |x(s) theirs - ours| {dx.max():.3g} (first beyond {tol:g}: "
        f"{next((i for i in range(m) if dx[i] > tol), 'none')}); greedy kinds differ at "
        f"{len(kinds)} of {len(greedy)} greedy acts (first: {kinds[0] if kinds else 'none'}); "
        f"max |ε theirs - ours| {deps.max():.3g}"
    )
    lt, lo = np.array([u["loss"] for u in rec["updates"]]), np.array(t.log["loss"])
    k = min(len(lt), len(lo))
    if k:
        rel = np.abs(lt[:k] - lo[:k]) / np.maximum(np.abs(lt[:k]), 1e-12)
        for j in (1, 10, 100, 300, 1000, 2000, 5000):
            if j <= k:
                a, b = lt[j - 1], lo[j - 1]
                out.append(
                    f"  Q loss at update {j}: theirs {a:.6g}, ours {b:.6g} (rel {rel[j - 1]:.2g})"
                )
        edges = [e for e in (0, 100, 200, 300, 400, 600, 1000, 2000, 5000) if e < k] + [k]
        spans = ", ".join(
            f"{a + 1}-{b}: {rel[a:b].max():.2g}" for a, b in zip(edges[:-1], edges[1:])
        )
        out.append(f"  Q loss, largest relative difference by updates: {spans}")
        bad = np.flatnonzero(rel > 1e-3)
        out.append(
            f"updates: theirs {len(lt)}, ours {len(lo)}; Q loss first off by > 1e-3 relative at "
            f"update {bad[0] + 1 if len(bad) else 'none'}"
        )
    r_theirs = rec["returns"]
    r_ours = np.asarray(ours["metrics"]["train_reward"])
    e = np.abs(r_theirs - r_ours)
    part = np.flatnonzero(e > 1e-4)
    out.append(
        f"episode returns: first episode that parts {part[0] if len(part) else 'none'} of "
        f"{len(e)}; mean return theirs {r_theirs.mean():.4f}, ours {r_ours.mean():.4f}"
    )
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=400, help="episodes replayed")
    p.add_argument(
        "--from-episode",
        type=int,
        nargs="+",
        default=[0],
        metavar="K",
        help="re-synchronise: their run to episode K, then its whole state loaded into ours "
        "(networks, Adam moments, OU process, replay) and the next --episodes replayed; "
        "several K: one run of theirs, a replay from each",
    )
    p.add_argument("--x64", action="store_true", help="our env in float64, as theirs computes")
    p.add_argument(
        "--ou-values",
        action="store_true",
        help="inject their OU process's values, not its normals (leaves our OU update out)",
    )
    p.add_argument("--tol", type=float, default=1e-5, help="what counts as parting")
    p.add_argument("--mpdqn", metavar="DIR", help="or MPDQN_REPO")
    p.add_argument(
        "--gym-platform", dest="gym_platform", metavar="DIR", help="or GYM_PLATFORM_REPO"
    )
    args = p.parse_args(argv)
    try:
        mpdqn, _ = enter(args, ("mpdqn", "gym_platform"))
        starts = sorted(set(args.from_episode))
        if starts[0] < 0:
            raise Problem(f"--from-episode {starts[0]}: episodes count from 0")
        recs = record(args.seed, args.episodes, mpdqn, starts)
        for rec in recs:
            ours = replay(rec, args.episodes, args.ou_values, args.x64)
            k = rec["start"]
            print(
                f"platform seed {args.seed}, episodes {k}-{k + args.episodes - 1}"
                + (
                    f" (their state at {k} loaded: {len(rec['held']['reward'])} transitions in "
                    f"their replay, {rec['stored_before']} stored so far)"
                    if k
                    else ""
                )
                + f", our env in {'float64' if args.x64 else 'float32'}, OU "
                + ("values" if args.ou_values else "normals")
            )
            for line in first_part(rec, ours, args.tol):
                print(line)
    except Problem as e:
        print(f"pamdp_replay: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
