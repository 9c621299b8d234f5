"""`os-scripted`: a classical controller for the engagement env (SPEC §5.2, "extra baseline").

Each agent flies towards its assigned target with the Olfati-Saber law (α lattice among the UAVs,
β obstacle avoidance, γ navigation), converts the acceleration into unicycle commands within
Eq. 10, and each step picks one kind:
  fire        when a shot aimed at the target's centre would hit an alive target (the env's own
              ray test on the current state: within R_hit + R_task, aim offset within ±π/4, no
              friend or obstacle first) and the agent is outside the clearance zone, where flying
              straight would cost the −5 clearance penalty;
  accelerate  otherwise, when |a|/a_max ≥ |ω|/ω_max(v) (the speed correction is the larger);
  turn        otherwise.
The γ-agent is a stand-off point at `standoff` metres from the target on the agent's own side
(its current azimuth), so attackers spread around the target instead of converging on its centre.

    python -m envs_jax.scripted --episodes 16     # mean episode reward and targets destroyed
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp

from envs_jax.core import ConfigError, HybridAction, float_dtype
from envs_jax.engagement import ACCELERATE, FIRE, TURN, Engagement
from envs_jax.engagement_dynamics import authorization, wrap_angle
from envs_jax.engagement_obs import assigned_target
from envs_jax.fire import HIT, resolve_fire
from envs_jax.flocking import OlfatiSaberParams, accel_to_unicycle, olfati_saber

DEFAULT_FLOCK = OlfatiSaberParams()


def os_scripted_action(
    env: Engagement,
    state,
    key: jax.Array | None = None,
    params: OlfatiSaberParams = DEFAULT_FLOCK,
    standoff: float = 4.0,
    cruise: float = 10.0,
    slow_radius: float = 5.0,
) -> HybridAction:
    """The scripted hybrid action for every agent. Pure and jittable (env is static); vmap over
    states. key is unused (the controller is deterministic) and accepted for a policy-like call.

    env: Engagement, state: EngagementState -> HybridAction(kind i32[N], param f[N, 3]) with
    param = (a, ω, φ): the unicycle commands and the aim offset, all within the action ranges.
    Agents without an alive assigned target head for the map centre and never fire.
    """
    del key
    c = env.config
    pos, v, th = state.agent_pos, state.agent_speed, state.agent_heading
    idx, has = assigned_target(state)
    center = state.target_pos[idx]
    away = pos - center
    dist = jnp.sqrt(jnp.sum(away * away, axis=-1))
    azimuth = away / jnp.maximum(dist, 1e-9)[:, None]
    mid = jnp.full_like(pos, c.map_size / 2)
    goal = jnp.where(has[:, None], center + standoff * azimuth, mid)
    # The γ-agent moves towards the stand-off point at up to `cruise` m/s, slowing within
    # `slow_radius`: with Table A2's gains a resting γ-agent gives the equilibrium approach speed
    # c1γ/c2γ·(length scale) ≈ 3.2 m/s < v_min, so every UAV would crawl in at v_min.
    to_goal = goal - pos
    gap = jnp.sqrt(jnp.sum(to_goal * to_goal, axis=-1, keepdims=True))
    lead = cruise * jnp.minimum(gap / slow_radius, 1.0) * to_goal / jnp.maximum(gap, 1e-9)
    goal_vel = jnp.where(has[:, None], state.target_vel[idx] + lead, 0.0)
    vel = v[:, None] * jnp.stack([jnp.cos(th), jnp.sin(th)], axis=-1)
    u = olfati_saber(pos, vel, state.obstacle_pos, state.obstacle_radius, goal, goal_vel, params)
    a, omega = accel_to_unicycle(u, v, th, env.bounds, response_time=c.dt)

    # FIRE: aim at the centre; shoot only if the env's ray test says it would hit.
    aim = wrap_angle(jnp.arctan2(-away[:, 1], -away[:, 0]) - th)
    aim = jnp.clip(aim, -c.aim_max, c.aim_max)
    outcome, _ = resolve_fire(
        has,
        pos,
        th + aim,
        state.target_pos,
        state.target_alive,
        authorization(state.agent_type, c.num_targets),
        state.obstacle_pos,
        state.obstacle_radius,
        hit_range=c.hit_range,
        target_radius=c.target_radius,
        agent_radius=c.agent_radius,
    )
    clear = dist > (c.hit_range + c.target_radius) / 2
    fire = has & (outcome == HIT) & clear
    w_lim = jnp.minimum(c.omega_max, v / c.r_min)
    speed_first = jnp.abs(a) / c.a_max >= jnp.abs(omega) / w_lim
    kind = jnp.where(fire, FIRE, jnp.where(speed_first, ACCELERATE, TURN)).astype(jnp.int32)
    param = jnp.stack([a, omega, aim], axis=-1).astype(float_dtype())
    return HybridAction(kind=kind, param=param)


def evaluate(env: Engagement, key: jax.Array, episodes: int, policy=os_scripted_action) -> dict:
    """Run `episodes` vmapped episodes of env.max_steps steps (steps after termination are
    masked, as the trainer does). Episode reward = mean over agents of the undiscounted return.

    -> dict of floats: episode_reward (mean over episodes), its std/min/max, targets_destroyed
    (fraction of all targets), episodes_all_destroyed (fraction), mean per-term returns."""

    def episode(k):
        k_reset, k_run = jax.random.split(k)
        _, state = env.reset(k_reset)

        def body(carry, k_step):
            state, live = carry
            k_act, k_env = jax.random.split(k_step)
            action = policy(env, state, k_act)
            _, state, reward, done, info = env.step(k_env, state, action)
            w = live.astype(reward.dtype)
            terms = {n: jnp.mean(info[n]) * w for n in info if n.startswith("r_")}
            return (state, live & ~info["terminated"]), (jnp.mean(reward) * w, live, terms)

        (state, _), (rewards, live, terms) = jax.lax.scan(
            body, (state, jnp.ones((), bool)), jax.random.split(k_run, env.max_steps)
        )
        destroyed = jnp.mean(~state.target_alive)
        length = jnp.sum(live)  # steps up to and including the terminating one
        return rewards.sum(), destroyed, length, jax.tree.map(jnp.sum, terms)

    run = jax.jit(jax.vmap(episode))
    ret, destroyed, length, terms = run(jax.random.split(key, episodes))
    return {
        "episodes": episodes,
        "episode_reward": float(ret.mean()),
        "episode_reward_std": float(ret.std()),
        "episode_reward_min": float(ret.min()),
        "episode_reward_max": float(ret.max()),
        "targets_destroyed": float(destroyed.mean()),
        "episodes_all_destroyed": float(jnp.mean(destroyed == 1.0)),
        "episode_length": float(length.mean()),
        "terms": {n: float(v.mean()) for n, v in sorted(terms.items())},
    }


def parse_sets(items: list[str]) -> dict:
    """`key=value` strings -> overrides; a value is JSON (numbers, true, [lists]) or else a
    bare string (`clearance_reading=literal`)."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"malformed --set {item!r}; expected key=value")
        try:
            overrides[key.strip()] = json.loads(value)
        except json.JSONDecodeError:  # nan/inf are numbers (refused by validation), else a string
            special = value.strip().lower().lstrip("+-") in ("nan", "inf", "infinity")
            overrides[key.strip()] = float(value) if special else value
    return overrides


def main(argv=None) -> None:
    import envs_jax

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--random", action="store_true", help="uniform random actions instead")
    p.add_argument("--set", nargs="*", default=[], help="engagement overrides key=value")
    args = p.parse_args(argv)
    try:
        env = envs_jax.make("engagement", **parse_sets(args.set))
    except ConfigError as e:  # bad input: one line, no traceback
        p.error(str(e))
    policy = (lambda e, s, k: e.sample_action(k)) if args.random else os_scripted_action
    t0 = time.perf_counter()
    out = evaluate(env, jax.random.PRNGKey(args.seed), args.episodes, policy)
    out["policy"] = "random" if args.random else "os-scripted"
    out["config"] = repr(env.config)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
