"""One simulation sub-step of Platform (cycraig/gym-platform `PlatformEnv._update`) and the
original's 9 scaled features (`get_state`).

Every function takes the frozen `PlatformConfig` (static: its numbers are Python floats folded
into the program) and scalars or small arrays of the env dtype. The operations are the original's
float64 numpy operations in the original's order, so that under `jax_enable_x64` a noiseless
trajectory agrees with the original to rounding (tests/test_platform.py).

One sub-step, in order (the original's `_update`):
  1. the action, if the player stands on a platform (run: accelerate by param/dt for dt; hop,
     leap: `jump_to`, an impulse towards a point `param` ahead), else gravity (`fall`);
  2. on a platform, the horizontal speed is bounded to [0, max_dx_on];
  3. the player moves; of the enemies only the one on the player's side of platform 2's left edge
     moves (the other freezes: a quirk of the original);
  4. a player overlapping a platform is pushed out of it (`decollide`) and stops horizontally;
  5. reward = progress since the macro-action began / the field width; the episode ends when the
     player is below the lowest platform's top, touches an enemy, or reaches the right edge.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

RUN, HOP, LEAP = 0, 1, 2


def _colliding(a_pos, a_size, b_pos, b_size):
    """The original's `_colliding`: the boxes overlap with strictly positive area.
    a_pos, b_pos: (x, y) lower-left corners; sizes (w, h)."""
    return (
        (b_pos[0] - a_size[0] < a_pos[0])
        & (b_pos[1] - a_size[1] < a_pos[1])
        & (a_pos[0] < b_pos[0] + b_size[0])
        & (a_pos[1] < b_pos[1] + b_size[1])
    )


def on_platforms(c, px, py):
    """The original's `_on_platforms`: above some platform (edges included) with the feet exactly
    on its top. Exact float equality, as in the original: landing works because `decollide` sets
    y to the top exactly."""
    on = jnp.zeros((), bool)
    for x, y, w in zip(c.platform_x, c.platform_y, c.platform_width):
        above = (-c.player_size[0] <= px - x) & (px - x <= w)
        on = on | (above & (py - y == c.platform_height))
    return on


def _accelerate(c, vx, vy, ax, ay, dt, noise):
    """The original's `Player.accelerate`: clip the acceleration, integrate it for dt, subtract
    |N(0, player_noise·dt)| from vx, clip the velocity, and never run backwards."""
    ax = jnp.clip(ax, -c.max_ddx, c.max_ddx)
    ay = jnp.clip(ay, -c.max_ddy, c.max_ddy)
    vx = vx + ax * dt
    vy = vy + ay * dt
    vx = vx - jnp.abs(noise * (c.player_noise * dt))
    vx = jnp.clip(vx, -c.max_dx, c.max_dx)
    vy = jnp.clip(vy, -c.max_dy, c.max_dy)
    return jnp.maximum(vx, 0.0), vy


def _pick(kind, run, hop, leap):
    return jnp.where(kind == RUN, run, jnp.where(kind == HOP, hop, leap))


def _act(c, kind, param, vx, vy, on, noise, jump_noise):
    """The original's `_perform_action`: the action on a platform, gravity in the air; each is
    one `accelerate` call, so one is made with the acceleration of the case that applies.

    Run: param/dt. Hop, leap (`jump_to`): an impulse (dx0, dy0) that would land param ahead
    after 2·dy0/g + 1 time units, minus |N(0, dev)| on both components, applied as the
    acceleration impulse/dt; its clip to ±max_ddx bounds dx0 by max_ddx·dt (30 with the
    defaults): the original's parameter ranges were tuned with that bound in place.
    """
    dy0 = _pick(kind, 0.0, c.hop_dy, c.leap_dy)
    time = _pick(kind, 1.0, 2.0 * c.hop_dy / c.gravity + 1.0, 2.0 * c.leap_dy / c.gravity + 1.0)
    dx0 = jnp.clip(param / time - vx, -c.max_ddx, c.max_dy - dy0)
    # −|N(0, dev)|; the original draws none at dev = 0 (adding −0 changes no value)
    dev = _pick(kind, 0.0, c.hop_dev, c.leap_dev)
    dx0 = dx0 - jnp.abs(jump_noise[0]) * dev
    dy0 = dy0 - jnp.abs(jump_noise[1]) * dev
    jump = kind != RUN
    ax = jnp.where(on, jnp.where(jump, dx0 / c.dt, param / c.dt), 0.0)
    ay = jnp.where(on, jnp.where(jump, dy0 / c.dt, 0.0), -c.gravity)  # off a platform: `fall`
    return _accelerate(c, vx, vy, ax, ay, c.dt, noise)


def _move_enemy(c, second, ex, dx, noise):
    """The original's `Enemy.update` for the enemy of platform 2 if `second` else platform 1:
    turn round unless strictly inside its walk, add N(0, enemy_noise·dt) to the speed, clip
    speed and position."""
    left = jnp.where(second, c.platform_x[1], c.platform_x[0])
    right = jnp.where(
        second,
        c.platform_x[1] + c.platform_width[1] - c.enemy_size[0],
        c.platform_x[0] + c.platform_width[0] - c.enemy_size[0],
    )
    dx = jnp.where((left < ex) & (ex < right), dx, -dx)
    dx = dx + noise * (c.enemy_noise * c.dt)
    dx = jnp.clip(dx, -c.enemy_speed, c.enemy_speed)
    ex = jnp.clip(ex + dx * c.dt, left, right)
    return ex, dx


def _decollide(c, i, px, py, vx, vy):
    """The original's `Player.decollide` against platform i, then vx = 0 (as `_update` does).
    The player is pushed out along x or y, whichever moves it less (y on a tie), x alone if
    pushing along y does nothing and y alone if pushing along x does nothing."""
    ox, oy, w, h = c.platform_x[i], c.platform_y[i], c.platform_width[i], c.platform_height
    sw, sh = c.player_size
    newx = jnp.where(px < ox, ox - sw, jnp.where(px > ox + w - sw, ox + w, px))
    newy = jnp.where(py < oy, oy - sh, jnp.where(py > oy + h - sh, oy + h, py))
    same_x, same_y = newx == px, newy == py
    push_x = ~same_x & (same_y | (jnp.abs(px - newx) < jnp.abs(py - newy)))
    hit = _colliding((px, py), c.player_size, (ox, oy), (w, h))
    px = jnp.where(hit & push_x, newx, px)
    py = jnp.where(hit & ~push_x, newy, py)
    vy = jnp.where(hit & ~push_x, 0.0, vy)
    vx = jnp.where(hit, 0.0, vx)
    return px, py, vx, vy


def substep(c, state, kind, param, x_start, noise, jump_noise):
    """One `_update` of the original: (state', reward, terminal, success).

    state: PlatformState; kind: i32 scalar; param: the clipped parameter (scalar); x_start: the
    player's x when the macro-action began; noise: f[2] standard normals of this sub-step (the
    player's speed loss, the enemy's speed change); jump_noise: f[2] those of a jump (x, y).
    reward = (x − x_start)/right_bound, or (right_bound − x_start)/right_bound when the player
    reaches the right edge (success).
    """
    px, py = state.player_pos[0], state.player_pos[1]
    vx, vy = state.player_vel[0], state.player_vel[1]
    on = on_platforms(c, px, py)
    vx, vy = _act(c, kind, param, vx, vy, on, noise[0], jump_noise)
    vx = jnp.where(on, jnp.clip(vx, 0.0, c.max_dx_on), vx)  # `ground_bound`
    # only the enemy on the player's side moves (the original's `_update` quirk)
    second = px > c.platform_x[1]
    px, py = px + vx * c.dt, py + vy * c.dt
    px = jnp.clip(px, 0.0, c.total_width)
    vx = vx * c.velocity_decay
    ex, dx = state.enemy_pos[:, 0], state.enemy_dx
    mine = jnp.arange(2) == second.astype(jnp.int32)
    ex_i, dx_i = _move_enemy(
        c, second, jnp.where(second, ex[1], ex[0]), jnp.where(second, dx[1], dx[0]), noise[1]
    )
    ex, dx = jnp.where(mine, ex_i, ex), jnp.where(mine, dx_i, dx)
    for i in range(3):  # in order: a push out of one platform is seen by the next
        px, py, vx, vy = _decollide(c, i, px, py, vx, vy)
    enemy_pos = state.enemy_pos.at[:, 0].set(ex)
    state = state.replace(
        player_pos=jnp.stack([px, py]),
        player_vel=jnp.stack([vx, vy]),
        enemy_pos=enemy_pos,
        enemy_dx=dx,
    )
    # `_terminal_check`
    success = px >= c.right_bound
    touched = [_colliding((px, py), c.player_size, enemy_pos[i], c.enemy_size) for i in range(2)]
    terminal = (py < c.lower_bound + c.platform_height) | touched[0] | touched[1] | success
    progress = jnp.where(success, c.right_bound - x_start, px - x_start)
    return state, progress / c.right_bound, terminal, success


def features(c, state):
    """f[9]: the original's `get_state()`: (x, vx, enemy x, enemy dx) of the player and the enemy
    on its side, then the platform features (this platform's width, the next one's, the gap to it,
    this platform's left x, the height step to the next), shifted and scaled. The last is 0 with
    the default flat platforms."""
    px, vx = state.player_pos[0], state.player_vel[0]
    second = px > c.platform_x[1]
    ex = jnp.where(second, state.enemy_pos[1, 0], state.enemy_pos[0, 0])
    edx = jnp.where(second, state.enemy_dx[1], state.enemy_dx[0])
    w, g, h = c.platform_width, (c.gap1, c.gap2, 0.0), c.platform_y
    # the original's `_platform_features` rows: (wd1, wd2, gap, pos, diff)
    rows = [
        (w[0], w[1], g[0], 0.0, h[1] - h[0]),
        (w[1], w[2], g[1], c.width1 + c.gap1, h[2] - h[1]),
        (w[2], 0.0, 0.0, c.width1 + c.gap1 + c.width2 + c.gap2, 0.0),
    ]
    first_end = c.width1 + c.gap1
    second_end = c.width1 + c.gap1 + c.width2 + c.gap2
    segment = jnp.where(px < first_end, 0, jnp.where(px < second_end, 1, 2))
    plat = jnp.asarray(rows, px.dtype)[segment]
    raw = jnp.concatenate([jnp.stack([px, vx, ex, edx]), plat])
    return (raw + jnp.asarray(c.feature_shift, px.dtype)) / jnp.asarray(c.feature_scale, px.dtype)


def noise_draws(key: jax.Array, substeps: int, dtype) -> tuple[jax.Array, jax.Array]:
    """(f[substeps, 2], f[2]) standard normals: each sub-step's (player, enemy) and a jump's
    (x, y), drawn at once. One draw per macro-action: per-sub-step draws inside the loop cost
    2-3x the whole sub-step's physics on CPU (measured); a run uses only 20 of the rows."""
    draws = jax.random.normal(key, (substeps + 1, 2), dtype)
    return draws[1:], draws[0]
