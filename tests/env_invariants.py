"""What every env step must satisfy (SPEC §3, §5), as plain assertion helpers on numpy outputs:
the action contract, the communication graph, AutoReset, and each env's own invariants.
tests/test_env_properties.py drives them with hypothesis over random and extreme actions."""

from __future__ import annotations

import math

import jax
import numpy as np

from envs_jax.fire import HIT, NO_FIRE


def clipped(env, kind, param):
    """SPEC §3 / Environment.clip_action, by hand: (kind, param[kind]) clipped, NaN -> low."""
    kind = np.clip(kind, 0, env.num_kinds - 1)
    x = np.take_along_axis(param, kind[..., None], axis=-1)[..., 0].astype(np.float64)
    low, high = np.asarray(env.param_low)[kind], np.asarray(env.param_high)[kind]
    return kind, np.clip(np.where(np.isnan(x), low, x), low, high)


# INVARIANTS
def check_contract(env, obs, reward, done, info, where):
    n, k = env.num_agents, env.num_neighbors
    assert obs.shape == (n, env.obs_dim) and obs.dtype == np.float32, where
    assert reward.shape == (n,) and reward.dtype == np.float32, where
    assert done.shape == () and done.dtype == bool, where
    assert np.isfinite(obs).all() and np.isfinite(reward).all(), f"{where}: non-finite obs/reward"
    for key in ("terminated", "truncated"):
        assert info[key].shape == () and info[key].dtype == bool, (where, key)
    assert done == (info["terminated"] | info["truncated"]), where
    assert info["neighbors"].shape == (n, k) and info["neighbors"].dtype == np.int32, where
    assert info["neighbor_mask"].shape == (n, k) and info["neighbor_mask"].dtype == bool, where


def check_graph(pos, neighbors, mask, radius, where):
    """SPEC §3: the K nearest other agents within R_com, nearest first; empty slots = own index
    with mask False. Distances in float64 with a float32 tolerance at the radius."""
    n, k = neighbors.shape
    own = np.arange(n)[:, None]
    assert ((neighbors >= 0) & (neighbors < n)).all(), f"{where}: neighbour out of [0, N)"
    assert (neighbors[~mask] == np.broadcast_to(own, (n, k))[~mask]).all(), f"{where}: empty slot"
    assert (np.sort(mask, axis=1)[:, ::-1] == mask).all(), f"{where}: empty slot before a full one"
    p = pos.astype(np.float64)
    d = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    tol = 1e-5 * (1 + radius)
    for i in range(n):
        listed = neighbors[i, mask[i]]
        assert (listed != i).all() and len(set(listed)) == len(listed), f"{where}: agent {i}"
        dl = d[i, listed]
        assert (dl <= radius + tol).all(), f"{where}: agent {i} neighbour beyond R_com"
        assert (np.diff(dl) >= -tol).all(), f"{where}: agent {i} neighbours not nearest first"
        within = (d[i] <= radius - tol).sum(), (d[i] <= radius + tol).sum()
        assert min(k, within[0]) <= len(listed) <= min(k, within[1]), f"{where}: agent {i} count"
        if len(listed) == k and k:  # full: nobody unlisted is nearer than the last listed
            unlisted = np.setdiff1d(np.arange(n), [*listed, i])
            assert (d[i, unlisted] >= dl[-1] - tol).all(), f"{where}: agent {i} not the nearest"


def check_autoreset(raw, out, extra, key_free, where):
    """Done: the returned state is a fresh episode and final_* hold the pre-reset step;
    not done: AutoReset is the plain step (compared only where the step ignores its key)."""
    obs, s2, reward, done, info = out
    r_obs, r_s, r_reward, r_done, r_info = raw
    assert done == r_done and s2.t == (0 if done else r_s.t), where
    np.testing.assert_array_equal(info["neighbors"], extra["graph"][0], err_msg=where)
    np.testing.assert_array_equal(info["neighbor_mask"], extra["graph"][1], err_msg=where)
    assert np.isfinite(info["final_obs"]).all(), where
    if key_free:
        np.testing.assert_allclose(info["final_obs"], r_obs, atol=1e-6, err_msg=where)
        np.testing.assert_array_equal(info["final_neighbors"], r_info["neighbors"], err_msg=where)
        np.testing.assert_allclose(reward, r_reward, atol=1e-6, err_msg=where)
        if not done:
            for a, b in zip(jax.tree.leaves(s2), jax.tree.leaves(r_s)):
                np.testing.assert_allclose(a, b, atol=1e-6, err_msg=where)


def check_spread(env, s, action, raw, out, extra, where):
    c = env.config
    r_s = raw[1]
    # |force| ≤ sensitivity + (N−1)·contact_force·(2·size + k·ln 2) (the softplus penetration
    # bound), so from rest |v| < dt·F/(m·damping) and positions move at most |v|·dt per step.
    f_max = c.sensitivity + (c.num_agents - 1) * c.contact_force * (
        2 * c.agent_size + c.contact_margin * math.log(2)
    )
    v_max = c.dt * f_max / (c.mass * c.damping)
    speed = np.sqrt((r_s.agent_vel.astype(np.float64) ** 2).sum(-1))
    assert (speed <= v_max * (1 + 1e-5)).all(), f"{where}: speed {speed.max()} > {v_max}"
    reach = c.spawn_range * math.sqrt(2) + int(r_s.t) * c.dt * v_max
    assert (np.abs(r_s.agent_pos) <= reach + 1e-4).all(), f"{where}: agent beyond {reach}"
    if c.num_agents == 1:  # no contact: v' = (1 − damping)·v + sensitivity·u(kind)·x·dt/m
        kind, x = clipped(env, *action)
        u = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]])[kind] * x[:, None]
        want = s.agent_vel * (1 - c.damping) + c.sensitivity * u * c.dt / c.mass
        np.testing.assert_allclose(r_s.agent_vel, want, atol=1e-5, err_msg=where)
    obs, s2, _, done, _ = out
    if done:  # the fresh episode's observation, re-derived from its state (SPEC §5.1)
        assert (s2.agent_vel == 0).all(), where
    rel_l = (s2.landmark_pos[None] - s2.agent_pos[:, None]).reshape(c.num_agents, -1)
    nbr, mask = extra["graph"]
    rel_a = np.where(mask[..., None], s2.agent_pos[nbr] - s2.agent_pos[:, None], 0)
    want = np.concatenate([s2.agent_vel, s2.agent_pos, rel_l, rel_a.reshape(c.num_agents, -1)], 1)
    np.testing.assert_allclose(obs, want, atol=1e-5, err_msg=f"{where}: observation")


def authorised(agent_type, m):
    """SPEC §5.2's masks: type 0 → all targets, type 1 → {0, 1}, type 2 → {0, 2}."""
    table = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 1]], bool)
    assert m <= 3, "the SPEC gives the masks for 3 targets"
    return table[agent_type][:, :m]


def check_engagement_state(env, s, where, fresh=False):
    c = env.config
    lo = c.agent_radius  # spawn and every step keep agents inside [r, L − r]²
    assert ((s.agent_pos >= lo) & (s.agent_pos <= c.map_size - lo)).all(), f"{where}: agent out"
    edge = c.target_radius - 1e-5
    assert ((s.target_pos >= edge) & (s.target_pos <= c.map_size - edge)).all(), f"{where}: target"
    assert ((s.agent_speed >= c.v_min) & (s.agent_speed <= c.v_max)).all(), f"{where}: speed"
    assert (np.abs(s.agent_heading) <= np.pi + 1e-6).all(), f"{where}: heading"
    t_speed = np.sqrt((s.target_vel.astype(np.float64) ** 2).sum(-1))
    assert (t_speed <= c.target_max_speed * (1 + 1e-5)).all(), f"{where}: target speed"
    assert (s.target_vel[~s.target_alive] == 0).all(), f"{where}: a destroyed target moves"
    assert ((s.target_hp >= 0) & (s.target_alive == (s.target_hp > 0))).all(), f"{where}: HP"
    assert 0 <= s.rally_left <= c.rally_steps, where
    if s.target_alive.any():  # every agent on an alive authorised target, −1 if it has none
        auth = authorised(s.agent_type, c.num_targets) & s.target_alive[None]
        a = s.assignment
        assert ((a == -1) == ~auth.any(1)).all(), f"{where}: stranded agent {a}"
        ok = auth[np.arange(len(a)), np.maximum(a, 0)]
        assert (ok | (a == -1)).all(), f"{where}: assignment {a} to a dead/forbidden target"


def check_engagement(env, s, action, raw, out, extra, where):
    c = env.config
    _, r_s, _, _, info = raw
    check_engagement_state(env, r_s, where)
    np.testing.assert_array_equal(r_s.neighbors, info["neighbors"], err_msg=where)
    np.testing.assert_array_equal(r_s.neighbor_mask, info["neighbor_mask"], err_msg=where)
    hits = (info["hit_target"][:, None] == np.arange(c.num_targets)).sum(0)
    np.testing.assert_array_equal(r_s.target_hp, np.maximum(s.target_hp - hits, 0), err_msg=where)
    assert (r_s.target_alive <= s.target_alive).all(), f"{where}: a destroyed target came back"
    assert (hits[~s.target_alive] == 0).all(), f"{where}: a dead target was hit"
    kind, x = clipped(env, *action)
    rally = bool(info["rally"])
    firing = (kind == 2) & (not rally)
    assert (info["fire_outcome"][~firing] == NO_FIRE).all(), f"{where}: fired without kind fire"
    assert ((info["fire_outcome"] == HIT) == (info["hit_target"] >= 0)).all(), where
    assert info["terminated"] == (not r_s.target_alive.any()), where
    if not rally:  # Eq. 9–10: v' = clip(v + clip(a)·dt, v_min, v_max) for accelerate, else v
        a = np.where(kind == 0, x, 0.0)
        want = np.clip(s.agent_speed + a * c.dt, c.v_min, c.v_max)
        np.testing.assert_allclose(r_s.agent_speed, want, rtol=1e-6, err_msg=where)
    obs, s2, _, done, _ = out
    check_engagement_state(env, s2, where, fresh=bool(done))
    if done:
        assert (s2.target_hp == np.asarray(c.target_hp)).all() and s2.target_alive.all(), where
        assert (s2.agent_speed == c.v_min).all() and s2.rally_left == 0, where
    np.testing.assert_array_equal(s2.neighbors, extra["graph"][0], err_msg=where)
    np.testing.assert_allclose(obs, extra["obs_of_state"], atol=1e-6, err_msg=where)


def check_probe(env, s, action, raw, out, extra, where):
    c = env.config
    kind, x = clipped(env, *action)
    want = np.asarray(c.peak)[kind] - (x - np.asarray(c.best_param)[kind]) ** 2
    np.testing.assert_allclose(raw[2], want, rtol=1e-5, atol=1e-6, err_msg=where)
    assert raw[3] and raw[4]["terminated"], f"{where}: the probe's episode is one step"
    obs, s2, _, _, _ = out
    np.testing.assert_array_equal(obs, s2.obs, err_msg=where)
    assert ((obs >= -1) & (obs <= 1)).all(), where


CHECKS = {"spread": check_spread, "engagement": check_engagement, "probe": check_probe}
