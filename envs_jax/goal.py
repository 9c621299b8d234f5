"""Robot Soccer Goal (Masson et al. 2016; cycraig/gym-goal, as used by Bester et al. 2019).

One player with the ball attacks the goal at x = 20 (the half pitch x ∈ [0, 20], |y| ≤ 15, the goal
mouth |y| ≤ 7.01); a keeper defends it. One agent (N = 1), no neighbours. Three kinds, P = 4
parameter columns (env units, clipped to param_low/param_high like the original's np.clip):

  kind 0 kick_to            columns 0, 1: x ∈ [0, 40], y ∈ [−15, 15]
  kind 1 shoot_goal_left    column 2: y ∈ [−7.01, 7.01] on the goal line
  kind 2 shoot_goal_right   column 3: y ∈ [−7.01, 7.01]

MACRO-ACTIONS: one `step` runs the original's inner loop of simulation sub-steps
(envs_jax/goal_dynamics.substep) as a bounded lax.while_loop: kick-to until the ball is kickable
and slower than 0.1 (or the episode ends), a shot until the episode ends. info["substeps"] says
how many ran; at most `max_substeps` (1000; normal play stays far below — tests/test_goal.py).
Each sub-step: the player kicks the ball so that it would stop at the target when it can reach
it, else turns to the ball or dashes; the keeper intercepts a shot's line or jogs to where the
ball will stop; everything moves and collisions are pushed apart; then the ball in the net ends
the episode with +50, a catch (keeper within 2 m) or the ball leaving the field with
−goal_distance (the ball's distance to the goal mouth).

TIME LIMIT: the state's `time` counts actions; the action that makes time == max_steps (100) runs
no simulation and ends the episode with −goal_distance (substeps 0). It is reported as
`terminated`, not `truncated`: the original's own rule ends the episode there with its own
penalty and a terminal flag, which Bester et al.'s agents do not bootstrap through.

OBSERVATION (f[1, 17], the env dtype): what Bester et al.'s agents see — the original's 14 values
(`raw_observation`: player pos, vel, orientation; keeper pos, vel, orientation; ball pos, vel),
the keeper→ball unit vector and the keeper–ball line's crossing of the goal line clipped to
[−7.01, 14.02] (`features`), scaled by 2(s − low)/(high − low) − 1 (MP-DQN's wrappers).

QUIRKS KEPT (defaults = the original): kick-to passes only x on, so it kicks towards (x, x)
(`kick_to_uses_y=True` kicks towards (x, y)); the keeper–line clip's upper bound is the whole goal
width 14.02; direction noise is proportional to the angle's value; goal_distance behind the goal
line below the mouth is 7.01 − y; a ball that jumps the net in one sub-step scores 0, not 50.
DEPARTURES: the sub-step bound; in float32 the ball starts ~2e-5 m (not 1e-12) inside the kick
reach, else 22 % of resets start out of reach; a time > max_steps (stepping past the end without
a reset) still ends the episode; the keeper→ball vector of coincident positions is 0 (the
original divides by 0). docs/goal.md has the details.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from envs_jax.core import Environment, HybridAction, float_dtype
from envs_jax.goal_dynamics import (
    MOVE_DRAWS,
    GoalConfig,
    GoalState,
    angle_between,
    goal_distance,
    keeper_start,
    norm,
    substep,
    unit,
)
from envs_jax.graph import no_neighbors

__all__ = ["Goal", "GoalConfig", "GoalState"]

KIND_NAMES = ("kick_to", "shoot_goal_left", "shoot_goal_right")
KICK_TO, SHOOT_LEFT, SHOOT_RIGHT = 0, 1, 2


class _Loop(NamedTuple):
    state: GoalState
    substeps: jax.Array  # i32
    reward: jax.Array
    end: jax.Array  # bool
    scored: jax.Array  # bool
    run: jax.Array  # bool


class Goal(Environment):
    """Robot Soccer Goal, single agent, hybrid macro-actions (see the module docstring)."""

    name = "goal"
    kind_names = KIND_NAMES
    obs_dim = 17
    num_neighbors = 0

    def __init__(self, config: GoalConfig | None = None):
        self.config = config or GoalConfig()
        self.config.validate()

    @property
    def num_agents(self) -> int:
        return 1

    @property
    def param_sizes(self) -> tuple[int, ...]:
        return (2, 1, 1)

    # float64 so that a bound like ±7.01 is the original's number under x64, not float32's
    @property
    def param_low(self) -> np.ndarray:
        c = self.config
        return np.array([0.0, -c.pitch_width / 2, -c.goal_width / 2, -c.goal_width / 2])

    @property
    def param_high(self) -> np.ndarray:
        c = self.config
        return np.array([c.pitch_length, c.pitch_width / 2, c.goal_width / 2, c.goal_width / 2])

    @property
    def kind_has_param(self) -> np.ndarray:
        return np.ones(self.num_kinds, bool)

    @property
    def feature_low(self) -> np.ndarray:
        """f[17]: the low of MP-DQN's scaling (the original's observation_space + its wrapper)."""
        c = self.config
        w, g = c.pitch_width / 2, c.goal_width / 2
        return np.array(
            [0, -w, -1, -1, -np.pi, 0, -w, -1, -1, -np.pi, 0, -w, -3, -3, -1, -1, -g], np.float64
        )

    @property
    def feature_high(self) -> np.ndarray:
        c = self.config
        h, w = c.half_length, c.pitch_width / 2
        return np.array(
            [h, w, 1, 1, np.pi, h, w, 1, 1, np.pi, h, w, 3, 3, 1, 1, c.goal_width], np.float64
        )

    # RESET
    def reset(self, key: jax.Array):
        """The player on the back line at a uniform y, facing the goal centre, the ball just
        within its reach towards the goal, the keeper on the ball–goal line in its area."""
        c = self.config
        w = c.pitch_width / 2
        state = self.start_state(jax.random.uniform(key, (), float_dtype(), -w, w))
        return self.observe(state), state

    def start_state(self, player_y: jax.Array) -> GoalState:
        """The reset state with the player at (0, player_y)."""
        c = self.config
        y = jnp.asarray(player_y, float_dtype())
        player = jnp.stack([jnp.zeros_like(y), y])
        angle = angle_between(player, jnp.asarray([c.half_length, 0.0], y.dtype))
        ball = player + (c.kickable - start_gap(c, y.dtype)) * unit(angle)
        keeper = keeper_start(c, ball)
        zero = jnp.zeros(2, y.dtype)
        return GoalState(
            player_pos=player,
            player_vel=zero,
            player_orientation=angle,
            keeper_pos=keeper,
            keeper_vel=zero,
            keeper_orientation=angle_between(keeper, ball),
            ball_pos=ball,
            ball_vel=zero,
            time=jnp.zeros((), jnp.int32),
        )

    def graph(self, state: GoalState):
        return no_neighbors()

    # STEP
    def target(self, kind: jax.Array, param: jax.Array) -> jax.Array:
        """f[2]: where the macro-action kicks the ball to (param: the clipped f[P] row).
        kick-to: (x, x) as the original (only x is passed on), (x, y) with kick_to_uses_y;
        shoot: the goal line just behind the mouth, (length/2 + ball_size, y)."""
        c = self.config
        x, y = param[self.param_slice(KICK_TO)]
        kick = jnp.stack([x, y if c.kick_to_uses_y else x])
        shoot_y = jnp.where(kind == SHOOT_LEFT, param[2], param[3])
        shoot = jnp.stack([jnp.full_like(shoot_y, c.half_length + c.ball_size), shoot_y])
        return jnp.where(kind == KICK_TO, kick, shoot)

    def step(self, key: jax.Array, state: GoalState, action: HybridAction):
        c = self.config
        kind, param = self.clip_params(action)
        kind, param = kind[0], param[0]
        target = self.target(kind, param)
        time = state.time + 1
        timeout = time >= c.max_steps  # the original checks == after incrementing
        loop = self._macro(key, state, target, kind == KICK_TO, ~timeout)
        reward = jnp.where(timeout, -goal_distance(c, state.ball_pos), loop.reward)
        new = loop.state.replace(time=time)
        terminated = loop.end | timeout  # the time limit is the original's terminal rule
        neighbors, mask = no_neighbors()
        info = {
            "terminated": terminated,
            "truncated": jnp.zeros((), bool),
            "neighbors": neighbors,
            "neighbor_mask": mask,
            "substeps": loop.substeps,
            "success": loop.scored & ~timeout,  # a goal: the step's reward is goal_reward
        }
        obs = self.observe(new)
        return obs, new, reward[None].astype(obs.dtype), terminated, info

    def _macro(self, key, state: GoalState, target, kick_to, run) -> _Loop:
        """The original's `while run:` loop over sub-steps, bounded by max_substeps."""
        c, dt = self.config, state.ball_pos.dtype

        def body(loop: _Loop) -> _Loop:
            k = jax.random.fold_in(key, loop.substeps)
            if c.catch_probability < 1:
                u = jax.random.uniform(k, (MOVE_DRAWS + 1,), dt)
                u, u_catch = 2 * u[:MOVE_DRAWS] - 1, u[MOVE_DRAWS]
            else:  # a sure catch draws nothing: a third of the sub-step's random numbers
                u, u_catch = jax.random.uniform(k, (MOVE_DRAWS,), dt, -1.0, 1.0), 0.0
            s, reward, end, scored = substep(c, loop.state, target, u, u_catch)
            kickable = norm(s.player_pos - s.ball_pos) <= c.kickable
            settled = kickable & (norm(s.ball_vel) <= c.kick_to_slow_speed)
            run = ~end & ~(kick_to & settled)  # a shot runs until the episode ends
            return _Loop(s, loop.substeps + 1, reward, end, scored, run)

        false = jnp.zeros((), bool)
        start = _Loop(state, jnp.zeros((), jnp.int32), jnp.zeros((), dt), false, false, run)
        return jax.lax.while_loop(lambda lp: lp.run & (lp.substeps < c.max_substeps), body, start)

    # OBSERVATIONS
    def raw_observation(self, state: GoalState) -> jax.Array:
        """f[14]: the original's get_state() (unscaled)."""
        s = state
        return jnp.concatenate(
            [
                s.player_pos,
                s.player_vel,
                s.player_orientation[None],
                s.keeper_pos,
                s.keeper_vel,
                s.keeper_orientation[None],
                s.ball_pos,
                s.ball_vel,
            ]
        )

    def features(self, state: GoalState) -> jax.Array:
        """f[17]: the 14 raw values, the keeper→ball unit vector (0 where they coincide) and the
        keeper projection (MP-DQN's GoalObservationWrapper), unscaled."""
        c = self.config
        k, b = state.keeper_pos, state.ball_pos
        diff = b - k
        dist = norm(diff)
        direction = diff / jnp.where(dist > 0, dist, 1.0)
        return jnp.concatenate(
            [self.raw_observation(state), direction, keeper_projection(c, k, b)[None]]
        )

    def observe(self, state: GoalState) -> jax.Array:
        """f[1, 17]: `features` scaled to [−1, 1] on [feature_low, feature_high] (may leave it,
        as in the original: orientations are not wrapped, the last ball is outside the field)."""
        f = self.features(state)
        low = jnp.asarray(self.feature_low, f.dtype)
        high = jnp.asarray(self.feature_high, f.dtype)
        return (2.0 * (f - low) / (high - low) - 1.0)[None]


def start_gap(c: GoalConfig, dtype) -> float:
    """How far inside KICKABLE the ball starts: the original's ε = 1e-12 ("ensure always
    kickable on first state"), or in float32 a few ulps of the field's coordinates (~2e-5),
    without which 22 % of float32 resets start out of reach (the distance rounds above 1.6)."""
    scale = max(c.half_length, c.pitch_width / 2, c.kickable)
    return max(c.ball_start_epsilon, 8 * float(np.finfo(dtype).eps) * scale)


def keeper_projection(c: GoalConfig, keeper, ball):
    """Where the line through keeper and ball crosses the goal line x = length/2, clipped to
    [−goal_width/2, goal_width] (the original's upper bound, a quirk kept); with keeper and ball
    level in x: −goal_width/2 if the keeper is below the ball, else +goal_width/2. A crossing that
    overflows to NaN (x differences ~1e-300) takes that level case too (the original gives NaN)."""
    g = c.goal_width / 2
    level = jnp.where(keeper[1] < ball[1], -g, g)
    dx = keeper[0] - ball[0]
    grad = (keeper[1] - ball[1]) / jnp.where(dx != 0, dx, 1.0)
    pos = grad * c.pitch_length / 2 + (ball[1] - grad * ball[0])
    pos = jnp.clip(pos, -g, c.goal_width)
    return jnp.where((dx == 0) | jnp.isnan(pos), level, pos).astype(keeper.dtype)
