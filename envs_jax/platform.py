"""Platform (Masson et al. 2016), as cycraig/gym-platform implements it for Bester et al. 2019.

A single agent runs and jumps along three platforms towards the right edge of the field, past
two enemies that walk to and fro on the first two platforms. Hybrid action: run (param: a speed
increment, [0, 30]), hop and leap (param: how far ahead to aim, [0, 720] and [0, 430]; a hop is
high and slow, a leap flat and fast). One `step` is the original's whole macro-action: run for
20 sub-steps of dt = 0.05, or jump and fly until back on a platform, as a bounded
`lax.while_loop` (`info["substeps"]` says how many ran). The reward is the macro-action's
progress divided by the field width, so a perfect episode returns 1.0; `info["success"]` is True
on the step that reaches the right edge. The sub-step physics are envs_jax/platform_dynamics.py;
docs/platform.md describes the state, units and each place where we depart.

Quirks of the original kept by default (docs/platform.md):
  - only the enemy on the player's side of platform 2's left edge moves during a sub-step;
  - standing on a platform is an exact float test (feet y − platform y == platform height);
  - an enemy starting at its walk's end turns round every sub-step until noise moves it off;
  - the jump impulse dx0 is clipped by the acceleration bound to max_ddx·dt (30), whatever the
    parameter: hop params above ≈ 244 and leap params above ≈ 183 all jump alike from rest;
  - the observation's enemy is chosen with `x > platform 2's x`, its platform features with
    `x < platform 1's width + gap 1`: at x exactly 475 they describe different platforms;
  - the player starts at y = platform_height, not on platform 1's top if height1 ≠ 0;
  - the last of the 9 features is the height step to the next platform, 0 with flat platforms
    (so Bester et al.'s observation 2·s − 1 always ends in −1).
Departures (contract of SPEC §3): kinds outside {0, 1, 2} are clipped (the original raises);
a NaN parameter becomes the kind's lower bound (the original's np.clip propagates NaN).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_jax.core import ConfigError, Environment, HybridAction, float_dtype
from envs_jax.graph import no_neighbors
from envs_jax.platform_dynamics import features, noise_draws, on_platforms, substep

KIND_NAMES = ("run", "hop", "leap")


@dataclasses.dataclass(frozen=True)
class PlatformConfig:
    """The original's `Constants` (gym_platform/envs/platform_env.py); lengths in its pixels,
    time in its units (dt = 0.05 per sub-step), speeds in pixels per time unit."""

    # noise: the original's ENEMY_NOISE, PLAYER_NOISE, HOP_DEV, LEAP_DEV
    enemy_noise: float = 0.5  # std of the enemy's speed change per unit time
    player_noise: float = 0.5  # std of the player's speed loss per unit time (|N|, every sub-step)
    hop_dev: float = 1.0  # std of |N| subtracted from both components of a hop's impulse
    leap_dev: float = 1.0  # the same for a leap
    # platforms: three, left to right, widths and gaps between them; all tops at height + 40
    width1: float = 250.0
    width2: float = 275.0
    width3: float = 50.0
    gap1: float = 225.0
    gap2: float = 235.0
    height1: float = 0.0
    height2: float = 0.0
    height3: float = 0.0
    platform_height: float = 40.0
    # enemies and player: boxes (width, height), lower-left corner positions
    enemy_speed: float = 30.0
    enemy_size: tuple[float, ...] = (20.0, 30.0)
    player_size: tuple[float, ...] = (20.0, 30.0)  # the original's player uses ENEMY_SIZE too
    # motion
    dt: float = 0.05  # one sub-step
    max_dx: float = 100.0  # speed bounds
    max_dy: float = 200.0
    max_dx_on: float = 70.0  # horizontal speed bound on a platform
    velocity_decay: float = 0.99  # vx *= this every sub-step
    gravity: float = 9.8
    hop_dy: float = 35.0  # the vertical impulse of a hop (`hop_to`)
    leap_dy: float = 25.0  # the vertical impulse of a leap (`leap_to`)
    run_time: float = 1.0  # a run lasts while this minus k·dt stays > 0 (20 sub-steps)
    # action bounds: PARAMETERS_MIN, PARAMETERS_MAX of run, hop, leap
    param_min: tuple[float, ...] = (0.0, 0.0, 0.0)
    param_max: tuple[float, ...] = (30.0, 720.0, 430.0)
    max_steps: int = 200  # macro-actions; gym registration max_episode_steps
    # ours: the bound of one macro-action's sub-step loop; validate() refuses a config whose
    # highest jump could take longer (a hop takes at most 144 with the defaults)
    max_substeps: int = 160

    # derived geometry (the original's Platform positions and bounds), never written back
    @property
    def platform_x(self) -> tuple[float, float, float]:
        x2 = self.gap1 + self.width1
        return (0.0, x2, x2 + self.gap2 + self.width2)

    @property
    def platform_y(self) -> tuple[float, float, float]:
        return (self.height1, self.height2, self.height3)

    @property
    def platform_width(self) -> tuple[float, float, float]:
        return (self.width1, self.width2, self.width3)

    @property
    def total_width(self) -> float:
        return self.width1 + self.width2 + self.width3 + self.gap1 + self.gap2

    @property
    def right_bound(self) -> float:
        """The goal: the right edge of platform 3."""
        return self.platform_x[2] + self.width3

    @property
    def lower_bound(self) -> float:
        return min(self.platform_y)

    @property
    def max_ddx(self) -> float:
        return (self.max_dx - self.max_dx_on) / self.dt

    @property
    def max_ddy(self) -> float:
        return self.max_dy / self.dt

    @property
    def run_substeps(self) -> int:
        """Sub-steps of a run: the original's `difft -= DT; running = difft > 0` in floats."""
        left, n = self.run_time, 0
        while left > 0 and n <= self.max_substeps:
            left, n = left - self.dt, n + 1
        return n

    @property
    def feature_shift(self) -> tuple[float, ...]:
        return (self.player_size[0], 0.0, 0.0, self.enemy_speed, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def feature_scale(self) -> tuple[float, ...]:
        w, total = max(self.platform_width), self.total_width
        gap, top = max(self.gap1, self.gap2), max(1.0, *self.platform_y)
        return (total + self.player_size[0], self.max_dx, total, 2 * self.enemy_speed, w, w, gap,
                total, top)  # fmt: skip

    def flight_substeps(self) -> int:
        """An upper bound on the sub-steps of one jump (or fall) with these constants: the
        noiseless higher jump from the highest top, until the player is below the lowest top
        (where the episode ends, if it has not landed before). Stops counting past max_substeps."""
        top = max(self.platform_y) + self.platform_height
        bottom = self.lower_bound + self.platform_height
        vy = min(max(self.hop_dy, self.leap_dy) / self.dt, self.max_ddy) * self.dt
        y, n = top + vy * self.dt, 1
        while y >= bottom and n <= self.max_substeps:
            vy = max(vy - self.gravity * self.dt, -self.max_dy)
            y, n = y + vy * self.dt, n + 1
        return n

    def validate(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ConfigError(f"platform needs {what}")

        for name in ("enemy_noise", "player_noise", "hop_dev", "leap_dev", "gap1", "gap2"):
            need(getattr(self, name) >= 0, f"{name} >= 0 (got {getattr(self, name)})")
        for name in ("width1", "width2", "width3", "platform_height", "dt", "max_dx", "max_dy"):
            need(getattr(self, name) > 0, f"{name} > 0 (got {getattr(self, name)})")
        need(self.gravity > 0 and self.run_time > 0, "gravity > 0 and run_time > 0")
        # the features divide by 2·enemy_speed and by the wider gap
        need(self.enemy_speed > 0, f"enemy_speed > 0 (got {self.enemy_speed})")
        need(max(self.gap1, self.gap2) > 0, "a gap > 0 (gap1 or gap2)")
        need(0 < self.velocity_decay <= 1, f"0 < velocity_decay <= 1 (got {self.velocity_decay})")
        need(0 <= self.max_dx_on <= self.max_dx, "0 <= max_dx_on <= max_dx")
        need(0 < self.hop_dy <= self.max_dy and 0 < self.leap_dy <= self.max_dy,
             "0 < hop_dy, leap_dy <= max_dy")  # fmt: skip
        for name in ("enemy_size", "player_size"):
            size = getattr(self, name)
            need(len(size) == 2 and min(size) > 0, f"{name} = (width, height), both > 0")
        need(
            self.enemy_size[0] <= min(self.width1, self.width2),
            "enemies narrower than platforms 1, 2",
        )
        need(len(self.param_min) == len(self.param_max) == 3, "param_min, param_max of 3 kinds")
        need(
            all(lo <= hi for lo, hi in zip(self.param_min, self.param_max)),
            "param_min <= param_max",
        )
        need(self.max_steps >= 1 and 1 <= self.max_substeps <= 100_000,
             "max_steps >= 1 and 1 <= max_substeps <= 100000")  # fmt: skip
        need(
            self.run_substeps <= self.max_substeps,
            f"run_time/dt <= max_substeps ({self.max_substeps})",
        )
        need(
            self.flight_substeps() <= self.max_substeps,
            f"a jump to fit in max_substeps={self.max_substeps} sub-steps (raise it, or gravity)",
        )


@struct.dataclass
class PlatformState:
    """Positions are boxes' lower-left corners (the original's `position`), in its pixels."""

    player_pos: jax.Array  # f[2] (x, y); standing on a platform: y = its top
    player_vel: jax.Array  # f[2] (vx, vy) per time unit
    enemy_pos: jax.Array  # f[2, 2] enemies on platforms 1 and 2
    enemy_dx: jax.Array  # f[2] their horizontal speeds
    t: jax.Array  # i32, macro-actions taken this episode


class _Loop(NamedTuple):
    """The carry of one macro-action's sub-step loop."""

    i: jax.Array  # i32, sub-steps run
    state: PlatformState
    reward: jax.Array  # f, the last sub-step's (progress since the macro-action began)
    terminal: jax.Array  # bool
    success: jax.Array  # bool, the goal reached
    running: jax.Array  # bool, the original's `running`


class Platform(Environment):
    """Single-agent Platform with macro-actions; obs f[1, 9] = 2·features − 1 (Bester et al.)."""

    name = "platform"
    kind_names = KIND_NAMES
    num_neighbors = 0
    obs_dim = 9

    def __init__(self, config: PlatformConfig | None = None):
        self.config = config or PlatformConfig()
        self.config.validate()

    num_agents = property(lambda self: 1)
    param_low = property(lambda self: np.asarray(self.config.param_min, np.float32))
    param_high = property(lambda self: np.asarray(self.config.param_max, np.float32))
    kind_has_param = property(lambda self: np.ones(3, bool))

    def reset(self, key: jax.Array):
        """The original's reset: deterministic (the key is unused); enemies at their walks'
        right ends heading left, the player at (0, platform_height) at rest."""
        del key
        c, dt = self.config, float_dtype()
        enemy = [(x + w - c.enemy_size[0], y + c.platform_height) for x, y, w in zip(
            c.platform_x[:2], c.platform_y[:2], c.platform_width[:2])]  # fmt: skip
        state = PlatformState(
            player_pos=jnp.asarray([0.0, c.platform_height], dt),
            player_vel=jnp.zeros(2, dt),
            enemy_pos=jnp.asarray(enemy, dt),
            enemy_dx=jnp.full(2, -c.enemy_speed, dt),
            t=jnp.zeros((), jnp.int32),
        )
        return self.observe(state), state

    def features(self, state: PlatformState) -> jax.Array:
        """f[9]: the original's own observation (`get_state()`, scaled to about [0, 1])."""
        return features(self.config, state)

    def observe(self, state: PlatformState) -> jax.Array:
        """f[1, 9]: what Bester et al.'s agents see (ScaledStateWrapper): 2·features − 1."""
        return (2.0 * self.features(state) - 1.0)[None, :]

    def on_platform(self, state: PlatformState) -> jax.Array:
        return on_platforms(self.config, state.player_pos[0], state.player_pos[1])

    def graph(self, state: PlatformState):
        return no_neighbors()

    def step(self, key: jax.Array, state: PlatformState, action: HybridAction):
        """One macro-action: the original's `step` (its whole sub-step loop); reward f[1],
        info["substeps"] i32 (how many ran), info["success"] (the goal was reached)."""
        c = self.config
        kind, param = self.clip_action(action)
        kind, param = kind[0], param[0]
        x_start = state.player_pos[0]
        noise, jump_noise = noise_draws(key, c.max_substeps, state.player_pos.dtype)

        def cond(loop: _Loop):
            return loop.running & ~loop.terminal & (loop.i < c.max_substeps)

        def body(loop: _Loop):
            s, reward, terminal, success = substep(
                c, loop.state, kind, param, x_start, noise[loop.i], jump_noise
            )
            i = loop.i + 1
            # the original's loop: a run lasts run_substeps, a jump until back on a platform
            running = jnp.where(kind == 0, i < c.run_substeps, ~self.on_platform(s))
            return _Loop(i, s, reward, terminal, success, running)

        false = jnp.zeros((), bool)
        zero = jnp.zeros((), state.player_pos.dtype)
        init = _Loop(jnp.zeros((), jnp.int32), state, zero, false, false, ~false)
        n, new, reward, terminated, success, _ = jax.lax.while_loop(cond, body, init)
        new = new.replace(t=state.t + 1)
        truncated = new.t >= c.max_steps
        neighbors, mask = no_neighbors()
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "neighbors": neighbors,
            "neighbor_mask": mask,
            "substeps": n,
            "success": success,
        }
        return self.observe(new), new, reward[None], terminated | truncated, info
