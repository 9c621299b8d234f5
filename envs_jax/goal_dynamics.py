"""Robot Soccer Goal's simulation (Masson et al. 2016 as in cycraig/gym-goal): config, state and
one simulation sub-step, as pure functions. envs_jax/goal.py builds the env (macro-actions,
observations) on top; docs/goal.md lists every quirk kept and every departure.

Units are the original's: pitch metres (the half pitch x ∈ [0, 20], y ∈ [−15, 15], the goal mouth
at x = 20, |y| ≤ 7.01), velocities in metres per sub-step (no dt: position += velocity), angles
in radians. The keeper is the original's `Goalie`, a `Player`: it shares the player's size,
decay, power rate, limits and noise (`player_rand`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from envs_jax.core import ConfigError

TWO_PI = 2 * math.pi
# Uniform draws per sub-step: 3 for the player's move (its dash or its kick, never both), 3 for
# the keeper's, 1 for the catch (drawn only when catch_probability < 1: the original's is 1).
MOVE_DRAWS = 6


@dataclasses.dataclass(frozen=True)
class GoalConfig:
    """The original's constants (gym_goal/envs/config.py, the soccer server manual 7.07, and the
    literals of goal_env.py), plus this port's switches."""

    max_steps: int = 100  # the original's max_time: the 100th action ends the episode unplayed
    max_substeps: int = 1000  # bound on one macro-action's sub-steps (the original has none)
    kick_to_uses_y: bool = False  # False: the original kicks towards (x, x); True: (x, y)
    player_rand: float = 0.1  # PLAYER_CONFIG RAND, noise of the player's and the keeper's moves
    ball_rand: float = 0.05  # BALL_CONFIG RAND, noise of a kick
    player_power_rate: float = 0.006  # acceleration per unit power (m/sub-step² per power)
    player_size: float = 0.9  # radius (m), the keeper's too
    player_accel_max: float = 1.0  # |a_x|, |a_y| ≤ this per sub-step
    player_speed_max: float = 1.0  # |v_x|, |v_y| ≤ this (m/sub-step)
    player_decay: float = 0.4  # v ← decay·v after each move
    ball_power_rate: float = 0.027
    ball_size: float = 0.4
    ball_accel_max: float = 2.7
    ball_speed_max: float = 2.7
    ball_decay: float = 0.94
    min_power: float = -100.0  # kick and dash powers are bounded to [min_power, max_power]
    max_power: float = 100.0
    kickable_margin: float = 0.7  # KICKABLE = player_size + this (1.6 m)
    catchable: float = 2.0  # the keeper catches a ball closer than this (m)
    catch_probability: float = 1.0
    inertia_moment: float = 5.0  # a turn is divided by 1 + inertia_moment·|v|
    pitch_length: float = 40.0  # the simulated field is the attacking half, x ∈ [0, length/2]
    pitch_width: float = 30.0
    goal_area_length: float = 5.5  # the keeper's box: where it stands at reset
    goal_area_width: float = 18.32
    goal_width: float = 14.02
    goal_depth: float = 2.44  # the net, x ∈ [length/2, length/2 + depth]
    goal_reward: float = 50.0
    dash_power: float = 10.0  # the player's dash towards a ball it cannot kick
    keeper_intercept_power: float = 20.0  # the keeper's dash onto a shot's line
    keeper_chase_power: float = 8.0  # the keeper's dash towards where the ball will stop
    facing_tolerance: float = math.pi / 8  # the player faces the ball within this angle
    kick_to_slow_speed: float = 0.1  # kick-to ends when the ball is kickable and slower
    kick_power_angle_weight: float = 0.25  # kick power 1 − w_a·|angle off|/π − w_d·dist/KICKABLE
    kick_power_dist_weight: float = 0.25
    ball_start_epsilon: float = 1e-12  # the ball starts KICKABLE − ε from the player

    @property
    def kickable(self) -> float:
        return self.player_size + self.kickable_margin

    @property
    def half_length(self) -> float:
        return self.pitch_length / 2

    def validate(self) -> None:
        positive = (
            "player_power_rate player_size player_accel_max player_speed_max ball_power_rate "
            "ball_size ball_accel_max ball_speed_max pitch_length pitch_width goal_area_length "
            "goal_area_width goal_width goal_depth catchable kickable_margin facing_tolerance "
            "kick_to_slow_speed"
        ).split()
        bad = [k for k in positive if not getattr(self, k) > 0]
        if bad:
            raise ConfigError(f"goal needs {', '.join(bad)} > 0")
        nonneg = "player_rand ball_rand inertia_moment kick_power_angle_weight ball_start_epsilon"
        bad = [k for k in nonneg.split() + ["kick_power_dist_weight"] if getattr(self, k) < 0]
        if bad:
            raise ConfigError(f"goal needs {', '.join(bad)} >= 0")
        if not (1 <= self.max_steps < 2**31 and 1 <= self.max_substeps <= 10**6):
            raise ConfigError("goal needs 1 <= max_steps < 2**31 and 1 <= max_substeps <= 1e6")
        if not (0 <= self.player_decay < 1 and 0 <= self.ball_decay < 1):
            raise ConfigError("goal needs player_decay and ball_decay in [0, 1)")
        if not 0 <= self.catch_probability <= 1:
            raise ConfigError(f"catch_probability={self.catch_probability} must lie in [0, 1]")
        if self.min_power > self.max_power:
            raise ConfigError("goal needs min_power <= max_power")
        if self.kick_power_angle_weight + self.kick_power_dist_weight >= 1:
            raise ConfigError("goal needs kick_power_angle_weight + kick_power_dist_weight < 1")
        if self.goal_width > self.pitch_width or self.goal_area_length >= self.half_length:
            raise ConfigError("goal needs goal_width <= pitch_width, goal_area_length < length/2")
        if self.ball_start_epsilon >= self.kickable:
            raise ConfigError("goal needs ball_start_epsilon < player_size + kickable_margin")


@struct.dataclass
class GoalState:
    player_pos: jax.Array  # f[2] (m)
    player_vel: jax.Array  # f[2] (m/sub-step)
    player_orientation: jax.Array  # f[] (rad; not wrapped, as in the original)
    keeper_pos: jax.Array  # f[2]
    keeper_vel: jax.Array  # f[2]
    keeper_orientation: jax.Array  # f[]
    ball_pos: jax.Array  # f[2]
    ball_vel: jax.Array  # f[2]
    time: jax.Array  # i32, actions taken this episode (the original's self.time)


# GEOMETRY
def norm(v):
    return jnp.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def angle_between(a, b):
    """The angle of b − a."""
    return jnp.arctan2(b[1] - a[1], b[0] - a[0])


def unit(theta):
    return jnp.stack([jnp.cos(theta), jnp.sin(theta)])


def norm_angle(a):
    """The original's norm_angle (subtract or add 2π while outside [−π, π]) in closed form: the
    same number of 2π, so one wrap (the usual case) is bit for bit the original's."""
    up = jnp.ceil((a - math.pi) / TWO_PI)
    down = jnp.ceil((-math.pi - a) / TWO_PI)
    return jnp.where(a > math.pi, a - TWO_PI * up, jnp.where(a < -math.pi, a + TWO_PI * down, a))


def goal_distance(c: GoalConfig, ball):
    """The original's Ball.goal_distance. Quirk kept: past the goal line below the goal it is
    goal_width/2 − y (= 7.01 + |y|), not |y| − 7.01 as above it."""
    x, y, h, g = ball[0], ball[1], c.half_length, c.goal_width / 2
    corner = norm(ball - jnp.stack([jnp.full_like(x, h), jnp.where(y < 0, -g, g)]))
    before = jnp.where(jnp.abs(y) > g, corner, h - x)
    behind = jnp.where(y < -g, g - y, jnp.where(y > g, y - g, 0.0))
    return jnp.where(x < h, before, behind)


def keeper_start(c: GoalConfig, ball):
    """The original's _keeper_target: where the keeper stands on the line from the ball to the
    goal centre, inside its goal area."""
    h, box = c.half_length, c.goal_area_width / 2
    grad = -ball[1] / (h - ball[0])  # the ball is never at x = length/2 at reset
    yint = ball[1] - grad * ball[0]
    edge = jnp.where(ball[1] < -box, -box, box)
    safe = jnp.where(grad != 0, grad, 1.0)
    xval = jnp.where(ball[0] < h - c.goal_area_length, ball[0], (edge - yint) / safe)
    xval = jnp.where((ball[0] >= h - c.goal_area_length) & (grad == 0), h, xval)
    xval = jnp.clip(xval, h - c.goal_area_length, h)
    return jnp.stack([xval, jnp.clip(grad * xval + yint, -box, box)])


# ONE SUB-STEP
def accelerate(vel, power, theta, rand, power_rate, accel_max, speed_max, u):
    """Entity.accelerate: the direction θ·(1 + U(−rand, rand)) (noise proportional to the angle's
    value, a quirk kept), plus U(−rand·|v|, rand·|v|)² of noise; both bounded per component.
    u: f[3] uniform in [−1, 1)."""
    theta = (1 + rand * u[0]) * theta
    noise = rand * norm(vel) * u[1:]
    acc = jnp.clip(power * power_rate * unit(theta) + noise, -accel_max, accel_max)
    return jnp.clip(vel + acc, -speed_max, speed_max)


def kick_power(c: GoalConfig, s: GoalState, to_ball, dist):
    """Player.kick_power: 1 at the player's feet, facing the ball; ≥ 1 − w_a − w_d > 0 in reach.
    to_ball: the angle from player to ball; dist: their distance."""
    off = jnp.abs(norm_angle(to_ball - s.player_orientation))
    return (
        1
        - c.kick_power_angle_weight * off / math.pi
        - c.kick_power_dist_weight * dist / (c.kickable)
    )


def player_act(c: GoalConfig, s: GoalState, target, u) -> GoalState:
    """Player.kick_to(ball, target): kick the ball so that it stops at `target` when in reach,
    else turn towards the ball (when not facing it) or dash forward (Player.to_ball).
    u: f[3] in [−1, 1), the noise of the kick or of the dash."""
    dist = norm(s.player_pos - s.ball_pos)
    can_kick = dist <= c.kickable
    ori = s.player_orientation
    to_ball = angle_between(s.player_pos, s.ball_pos)
    # KICK: the velocity change that stops the decaying ball at target, as power
    accel = (1 - c.ball_decay) * (target - s.player_pos) - s.ball_vel
    kp = kick_power(c, s, to_ball, dist)
    power = norm(accel) / (kp * c.ball_power_rate)
    direction = jnp.arctan2(accel[1], accel[0]) - ori  # kick_towards passes θ − orientation
    power = jnp.clip(power, c.min_power, c.max_power) * kp
    # TO BALL: turn (slowed by speed) when not facing the ball, else dash along the orientation
    facing = jnp.abs(norm_angle(ori - to_ball)) < c.facing_tolerance
    turned = ori + norm_angle(to_ball - ori) / (1 + c.inertia_moment * norm(s.player_vel))
    dash = min(max(c.dash_power, c.min_power), c.max_power)

    # One Entity.accelerate serves both moves: the kick accelerates the ball, the dash the player
    def pick(kick, dash):
        return jnp.where(can_kick, kick, dash)

    moved = accelerate(
        pick(s.ball_vel, s.player_vel),
        pick(power, dash),
        pick(ori + direction, ori),  # kick_ball: orientation + (θ − orientation)
        pick(c.ball_rand, c.player_rand),
        pick(c.ball_power_rate, c.player_power_rate),
        pick(c.ball_accel_max, c.player_accel_max),
        pick(c.ball_speed_max, c.player_speed_max),
        u,
    )
    return s.replace(
        ball_vel=jnp.where(can_kick, moved, s.ball_vel),
        player_orientation=jnp.where(~can_kick & ~facing, turned, ori),
        player_vel=jnp.where(~can_kick & facing, moved, s.player_vel),
    )


def keeper_move(c: GoalConfig, s: GoalState, u_keeper) -> GoalState:
    """Goalie.move: if the ball's path (to where it stops) crosses the goal line within reach of
    the mouth, dash hard to the nearest point of that path; else jog to where the ball stops."""
    h = c.half_length
    ball, end = s.ball_pos, s.ball_pos + s.ball_vel / (1 - c.ball_decay)
    dx, dy = end[0] - ball[0], end[1] - ball[1]
    grad = jnp.where(dx != 0, dy / jnp.where(dx != 0, dx, 1.0), 0.0)
    yint = ball[1] - grad * ball[0]
    goal_y = grad * c.pitch_length / 2 + yint
    reach = c.goal_width / 2 + c.catchable
    intercept = (end[0] > h) & (-reach <= goal_y) & (goal_y <= reach) & (grad != 0)
    g = jnp.where(grad != 0, grad, 1.0)
    grad2 = -1 / g
    yint2 = s.keeper_pos[1] - grad2 * s.keeper_pos[0]
    ballx = (yint2 - yint) / (g - grad2)
    target = jnp.where(intercept, jnp.stack([ballx, g * ballx + yint]), end)
    theta = angle_between(s.keeper_pos, target)
    power = jnp.where(intercept, c.keeper_intercept_power, c.keeper_chase_power)
    p = (c.player_rand, c.player_power_rate, c.player_accel_max, c.player_speed_max)
    vel = accelerate(s.keeper_vel, power, theta, *p, u_keeper)
    return s.replace(keeper_vel=vel, keeper_orientation=theta)


def decollide(p1, v1, p2, v2, gap):
    """Entity.decollide for one pair closer than `gap` (the sum of radii): each moves half the
    overlap away from the other, and both velocities reverse. The original's unit vectors
    (cos, sin)(atan2(δ)) are δ/|δ| here (equal to an ulp, and without 6 transcendentals: the
    sub-step's main cost); coincident entities both move +x, as atan2(0, 0) = 0 makes them."""
    delta = p2 - p1
    d = norm(delta)
    hit = d < gap
    overlap = (gap - d) / 2
    apart = d > 0
    u = jnp.where(apart, delta / jnp.where(apart, d, 1.0), jnp.array([1.0, 0.0], d.dtype))
    return (
        jnp.where(hit, p1 + overlap * jnp.where(apart, -u, u), p1),
        jnp.where(hit, -v1, v1),
        jnp.where(hit, p2 + overlap * u, p2),
        jnp.where(hit, -v2, v2),
    )


def substep(c: GoalConfig, s: GoalState, target, u, u_catch):
    """GoalEnv._update: act, move the keeper, move everything, resolve collisions (player–keeper,
    player–ball, keeper–ball, one pass, in that order), then the terminal check.

    u: f[MOVE_DRAWS] uniform in [−1, 1); u_catch: f[] uniform in [0, 1) (unused when
    catch_probability = 1). -> (state, reward, end, scored)."""
    s = player_act(c, s, target, u[0:3])
    s = keeper_move(c, s, u[3:6])
    s = s.replace(
        player_pos=s.player_pos + s.player_vel,
        player_vel=s.player_vel * c.player_decay,
        keeper_pos=s.keeper_pos + s.keeper_vel,
        keeper_vel=s.keeper_vel * c.player_decay,
        ball_pos=s.ball_pos + s.ball_vel,
        ball_vel=s.ball_vel * c.ball_decay,
    )
    pp, pv, kp, kv = decollide(
        s.player_pos, s.player_vel, s.keeper_pos, s.keeper_vel, 2 * c.player_size
    )
    gap = c.player_size + c.ball_size
    pp, pv, bp, bv = decollide(pp, pv, s.ball_pos, s.ball_vel, gap)
    kp, kv, bp, bv = decollide(kp, kv, bp, bv, gap)
    s = s.replace(
        player_pos=pp, player_vel=pv, keeper_pos=kp, keeper_vel=kv, ball_pos=bp, ball_vel=bv
    )
    # TERMINAL CHECK (the original's order: a goal first, then a catch or the ball out)
    x, y, h, g = bp[0], bp[1], c.half_length, c.goal_width / 2
    scored = (h <= x) & (x <= h + c.goal_depth) & (-g <= y) & (y <= g)
    caught = (norm(kp - bp) < c.catchable) & (u_catch <= c.catch_probability)
    w = c.pitch_width / 2
    in_field = (0 <= x) & (x <= h) & (-w <= y) & (y <= w)
    end = scored | caught | ~in_field
    reward = jnp.where(scored, c.goal_reward, jnp.where(end, -goal_distance(c, bp), 0.0))
    return s, reward.astype(bp.dtype), end, scored
