"""Multi-agent target engagement (paper §4.1, Tables 1–2, Algorithm 2; SPEC §5.2).

N unicycle UAVs (Eq. 9–10) of three authorisation types engage M moving targets among circular
obstacles in a square map. CPPC-GS assigns agents to targets at reset and whenever the number of
alive targets changes; a hybrid action per agent picks accelerate, turn or fire (a ray of length
R_hit). Rewards are Table 1's (envs_jax/engagement_rewards.py), fire control is envs_jax/fire.py.
Every choice where the paper is silent is listed in docs/engagement.md.

One step, in order:
  1. FIRE on the geometry the agents observed (pre-step state): outcomes, damage, destruction.
  2. HIT rewards on that geometry (azimuths, T_k = assignment, B_i = the stored graph of the
     observation the agents acted on, `state.neighbors`).
  3. MOVE the UAVs (Eq. 9 with the chosen kind, or Olfati-Saber during a mission rally) and the
     alive targets (random walk + buffer-zone repulsion).
  4. REALLOCATE with CPPC-GS if the alive-target count changed (Algorithm 2, lines 2–3).
  5. The motion rewards (orientation, approach, collision, clearance) on the post-step state.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_jax import engagement_rewards as rw
from envs_jax.allocation import cppc_gs
from envs_jax.core import ConfigError, Environment, HybridAction, float_dtype
from envs_jax.engagement_dynamics import (
    authorization,
    move_targets,
    spawn,
    unicycle_step,
    wrap_angle,
)
from envs_jax.engagement_obs import (
    OBS_COLUMNS,
    OBS_FIXED_ROWS,
    OBS_FRAMES,
    assigned_target,
    observe,
)
from envs_jax.fire import FRATRICIDE, MISS, resolve_fire
from envs_jax.flocking import UnicycleBounds, accel_to_unicycle, olfati_saber
from envs_jax.graph import knn_graph

KIND_NAMES = ("accelerate", "turn", "fire")
ACCELERATE, TURN, FIRE = 0, 1, 2
REWARD_TERMS = (
    "r_orientation",
    "r_approach",
    "r_collision",
    "r_clearance",
    "r_hit",
    "r_fratricide",
    "r_miss",
    "r_coordinated",
)


@dataclasses.dataclass(frozen=True)
class EngagementConfig:
    """Paper Table 2 defaults (metres, seconds); the rest are this project's choices."""

    num_agents: int = 60  # N
    num_targets: int = 3  # M
    target_hp: tuple[int, ...] = (500, 200, 200)  # HP, −1 per hit
    demand: tuple[int, ...] = (10, 15, 20)  # N_d, minimum agents per target (CPPC-GS)
    num_obstacles: int = 4
    map_size: float = 50.0  # the map is [0, map_size]²
    max_steps: int = 400  # step_max
    mission: bool = False  # add the rally phase after each destruction (Fig. 7c)
    dt: float = 0.05  # t_step
    comm_radius: float = 3.0  # R_com
    num_neighbors: int = 7  # K, the graph C and the 7 neighbour rows of the observation
    target_radius: float = 1.5  # R_task
    hit_range: float = 5.0  # R_hit, length of the fire ray
    aim_max: float = float(np.pi / 4)  # |φ| ≤ π/4
    agent_radius: float = 0.1  # R_agent (Table A2), the UAV's circle for fratricide
    v_min: float = 5.0  # v_uav,min
    v_max: float = 10.0  # v_uav,max
    a_max: float = 20.0  # |a| ≤ a_max (Eq. 10, action range)
    omega_max: float = 5.0  # |ω| ≤ min(ω_max, v/R_min) (Eq. 10, action range)
    r_min: float = 0.2  # R_uav,min
    spawn_box: float = 10.0  # agents spawn uniformly in a box of this side at a random place
    target_spawn_dist: float = 15.0  # targets at least this far from the spawn box
    obstacle_radius_min: float = 1.0
    obstacle_radius_max: float = 3.0
    spawn_margin: float = 1.0  # extra gap between spawned obstacles / targets / the box
    spawn_candidates: int = 64  # rejection sampling: candidates drawn at once per object
    target_max_speed: float = 3.0
    target_accel_std: float = 3.0  # m/s², random-walk acceleration per axis
    target_repulsion: float = 10.0  # m/s² at the inner edge of a buffer zone (grows linearly)
    buffer_boundary: float = 5.0  # target buffer zones: walls, obstacles, UAVs
    buffer_obstacle: float = 2.0
    buffer_uav: float = 3.0
    # Table 1 weights
    w_orientation: float = 0.2
    w_approach: float = 0.5
    collision_radius: float = 1.0
    collision_floor: float = 0.2
    clearance_penalty: float = 5.0
    clearance_reading: str = "continuous"  # Table 1's clearance ramp, see clearance_reward
    hit_scale: float = 2.0
    fratricide_penalty: float = 10.0
    miss_penalty: float = 2.0
    coordinated_scale: float = 2.0
    coordinated_own_hit: bool = True  # coordinated hit only for a shooter that hit itself
    # mission mode
    rally_steps: int = 40  # env-driven steps after each destruction (2 s)
    rally_point: str = "centroid"  # "centroid" of the agents or the map "center"
    # the observation's frame (engagement_obs.observe): "world" (the paper's) or "ego" (every
    # other row's x, y and heading turned into the agent's own heading frame)
    obs_frame: str = "world"

    def validate(self) -> None:
        m = self.num_targets
        if self.num_agents < 1 or m < 1:
            raise ConfigError("engagement needs num_agents >= 1 and num_targets >= 1")
        if len(self.target_hp) != m or len(self.demand) != m:
            raise ConfigError(
                f"target_hp (len {len(self.target_hp)}) and demand (len {len(self.demand)}) "
                f"must have num_targets={m} entries"
            )
        if min(self.target_hp) < 1 or min(self.demand) < 0:
            raise ConfigError("target_hp entries must be >= 1 and demand entries >= 0")
        if self.num_obstacles < 0 or self.num_neighbors < 0 or self.max_steps < 1:
            raise ConfigError("num_obstacles, num_neighbors >= 0 and max_steps >= 1 required")
        if not 0 < self.v_min <= self.v_max:
            raise ConfigError(f"need 0 < v_min <= v_max, got {self.v_min}, {self.v_max}")
        if not 0 < self.spawn_box < self.map_size:
            raise ConfigError(f"spawn_box={self.spawn_box} must lie in (0, map_size)")
        if not 0 < self.obstacle_radius_min <= self.obstacle_radius_max:
            raise ConfigError("need 0 < obstacle_radius_min <= obstacle_radius_max")
        if self.dt <= 0 or self.r_min <= 0 or self.spawn_candidates < 1 or self.rally_steps < 0:
            raise ConfigError("dt, r_min > 0, spawn_candidates >= 1, rally_steps >= 0 required")
        if self.obs_frame not in OBS_FRAMES:
            raise ConfigError(f"obs_frame={self.obs_frame!r}; valid: " + ", ".join(OBS_FRAMES))
        if self.rally_point not in ("centroid", "center"):
            raise ConfigError(f"rally_point={self.rally_point!r}; valid: centroid, center")
        if self.clearance_reading not in rw.CLEARANCE_READINGS:
            raise ConfigError(
                f"clearance_reading={self.clearance_reading!r}; valid: "
                + ", ".join(rw.CLEARANCE_READINGS)
            )
        # A zero buffer width divides by zero in move_targets (NaN positions); a zero collision
        # floor turns coincident UAVs into −inf.
        # the action ranges [−bound, bound]: a negative bound inverts them (param_low > param_high)
        for name in ("a_max", "omega_max", "aim_max"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name}={getattr(self, name)} must be >= 0")
        for name in ("buffer_boundary", "buffer_obstacle", "buffer_uav", "collision_floor"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name}={getattr(self, name)} must be > 0")


@struct.dataclass
class EngagementState:
    agent_pos: jax.Array  # f[N, 2] m
    agent_speed: jax.Array  # f[N] m/s, in [v_min, v_max]
    agent_heading: jax.Array  # f[N] rad, in [−π, π)
    agent_type: jax.Array  # i32[N] in {0, 1, 2}: the authorisation mask (`authorization`)
    target_pos: jax.Array  # f[M, 2]
    target_vel: jax.Array  # f[M, 2], zero once destroyed
    target_hp: jax.Array  # i32[M] ≥ 0
    target_alive: jax.Array  # bool[M], hp > 0
    obstacle_pos: jax.Array  # f[O, 2]
    obstacle_radius: jax.Array  # f[O]
    assignment: jax.Array  # i32[N] target index, −1 for an agent with no alive authorised target
    rally_left: jax.Array  # i32, mission mode: env-driven rally steps still to come
    t: jax.Array  # i32, steps taken this episode
    # The graph C of this state's observation (= env.graph(state)), kept so that the next step's
    # coordinated-hit reward uses the B_i the agents acted on without a second N×N search.
    # After editing agent_pos by hand, refresh it with `env.with_graph(state)`.
    neighbors: jax.Array  # i32[N, K]
    neighbor_mask: jax.Array  # bool[N, K]


class Engagement(Environment):
    """Target engagement with CPPC-GS allocation; three kinds (accelerate, turn, fire)."""

    name = "engagement"
    kind_names = KIND_NAMES

    def __init__(self, config: EngagementConfig | None = None):
        self.config = config or EngagementConfig()
        self.config.validate()
        c = self.config
        self.bounds = UnicycleBounds(
            a_max=c.a_max, omega_max=c.omega_max, v_min=c.v_min, v_max=c.v_max, r_min=c.r_min
        )

    # attributes of the SPEC §3 contract
    @property
    def obs_dim(self) -> int:
        return OBS_COLUMNS * (OBS_FIXED_ROWS + self.config.num_neighbors)

    @property
    def num_neighbors(self) -> int:
        return self.config.num_neighbors

    @property
    def param_low(self) -> np.ndarray:
        c = self.config
        return np.array([-c.a_max, -c.omega_max, -c.aim_max], np.float32)

    @property
    def param_high(self) -> np.ndarray:
        c = self.config
        return np.array([c.a_max, c.omega_max, c.aim_max], np.float32)

    @property
    def kind_has_param(self) -> np.ndarray:
        return np.array([True, True, True])

    @property
    def noop_param(self) -> np.ndarray:
        return np.array([0.0, 0.0, np.nan], np.float32)  # accelerate 0 = turn 0; a fire always acts

    # RESET
    def reset(self, key: jax.Array):
        c = self.config
        state = EngagementState(
            **spawn(key, c),
            assignment=jnp.zeros((c.num_agents,), jnp.int32),
            rally_left=jnp.zeros((), jnp.int32),
            t=jnp.zeros((), jnp.int32),
            neighbors=jnp.zeros((c.num_agents, c.num_neighbors), jnp.int32),
            neighbor_mask=jnp.zeros((c.num_agents, c.num_neighbors), bool),
        )
        assignment, _ = self._allocate(state)
        state = self.with_graph(state.replace(assignment=assignment))
        return observe(c, state, state.neighbors, state.neighbor_mask), state

    def graph(self, state: EngagementState):
        """The graph C of any state, recomputed from its positions (SPEC §3)."""
        return knn_graph(state.agent_pos, self.config.num_neighbors, self.config.comm_radius)

    def with_graph(self, state: EngagementState) -> EngagementState:
        """`state` with its stored graph recomputed (for states built or edited by hand)."""
        neighbors, mask = self.graph(state)
        return state.replace(neighbors=neighbors, neighbor_mask=mask)

    def _allocate(self, state: EngagementState):
        """CPPC-GS on cost = agent–target distance (m); stranded agents get −1."""
        c = self.config
        delta = state.agent_pos[:, None, :] - state.target_pos[None, :, :]
        cost = jnp.sqrt(jnp.sum(delta * delta, axis=-1))
        auth = authorization(state.agent_type, c.num_targets)
        demand = jnp.asarray(c.demand, jnp.int32)
        return cppc_gs(cost, auth, demand, state.target_alive)

    # STEP
    def step(self, key: jax.Array, state: EngagementState, action: HybridAction):
        c = self.config
        kind, param = self.clip_action(action)
        rally = (state.rally_left > 0) if c.mission else jnp.zeros((), bool)
        auth = authorization(state.agent_type, c.num_targets)
        demand = jnp.asarray(c.demand, jnp.int32)

        # FIRE (pre-step geometry: what the shooter observed)
        shooting = (kind == FIRE) & ~rally
        outcome, hit_target = resolve_fire(
            shooting,
            state.agent_pos,
            state.agent_heading + param,
            state.target_pos,
            state.target_alive,
            auth,
            state.obstacle_pos,
            state.obstacle_radius,
            hit_range=c.hit_range,
            target_radius=c.target_radius,
            agent_radius=c.agent_radius,
        )
        hits = jnp.sum(hit_target[:, None] == jnp.arange(c.num_targets)[None, :], axis=0)
        hp = jnp.maximum(state.target_hp - hits.astype(jnp.int32), 0)
        alive = state.target_alive & (hp > 0)
        r_hit = rw.hit_reward(
            outcome,
            hit_target,
            state.agent_pos,
            state.target_pos,
            state.assignment,
            demand,
            c.hit_scale,
        )
        pre_nbr, pre_mask = state.neighbors, state.neighbor_mask  # the graph acted on
        r_coord = rw.coordinated_reward(
            outcome,
            r_hit,
            hit_target,
            state.assignment,
            demand,
            pre_nbr,
            pre_mask,
            c.coordinated_scale,
            c.coordinated_own_hit,
        )

        # MOVE
        accel = jnp.where(kind == ACCELERATE, param, 0.0)
        omega = jnp.where(kind == TURN, param, 0.0)
        if c.mission:
            r_accel, r_omega = self._rally_controls(state)
            accel = jnp.where(rally, r_accel, accel)
            omega = jnp.where(rally, r_omega, omega)
        pos, speed, heading = unicycle_step(
            state.agent_pos, state.agent_speed, state.agent_heading, accel, omega, c
        )
        target_pos, target_vel = move_targets(
            key,
            c,
            state.target_pos,
            state.target_vel,
            alive,
            state.obstacle_pos,
            state.obstacle_radius,
            pos,
        )
        new = state.replace(
            agent_pos=pos,
            agent_speed=speed,
            agent_heading=heading,
            target_pos=target_pos,
            target_vel=target_vel,
            target_hp=hp,
            target_alive=alive,
            t=state.t + 1,
        )

        # REALLOCATE (Algorithm 2: M_t ≠ M_{t−1}; nothing to allocate once all are destroyed)
        num_alive = jnp.sum(alive).astype(jnp.int32)
        changed = num_alive != jnp.sum(state.target_alive)
        reallocated = changed & (num_alive > 0)
        assignment = jax.lax.cond(
            reallocated, lambda s: self._allocate(s)[0], lambda s: s.assignment, new
        )
        rally_left = jnp.where(
            reallocated & c.mission, c.rally_steps, jnp.maximum(state.rally_left - 1, 0)
        )
        neighbors, mask = self.graph(new)
        new = new.replace(
            assignment=assignment,
            rally_left=rally_left.astype(jnp.int32),
            neighbors=neighbors,
            neighbor_mask=mask,
        )

        # MOTION REWARDS (post-step state) and the new observation
        terms = self._motion_rewards(new, neighbors, mask)
        terms["r_hit"] = r_hit
        terms["r_fratricide"] = rw.outcome_reward(outcome, FRATRICIDE, c.fratricide_penalty)
        terms["r_miss"] = rw.outcome_reward(outcome, MISS, c.miss_penalty)
        terms["r_coordinated"] = r_coord
        terms = {k: terms[k].astype(float_dtype()) for k in REWARD_TERMS}
        reward = sum(terms.values())
        obs = observe(c, new, neighbors, mask)
        terminated = num_alive == 0
        truncated = new.t >= c.max_steps
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "neighbors": neighbors,
            "neighbor_mask": mask,
            "reallocated": reallocated,
            "rally": rally,
            "fire_outcome": outcome,
            "hit_target": hit_target,
            "targets_destroyed": jnp.sum(state.target_alive & ~alive).astype(jnp.int32),
            "num_alive": num_alive,
            **terms,
        }
        return obs, new, reward, terminated | truncated, info

    def _rally_controls(self, state: EngagementState):
        """Mission rally (Fig. 7c, "agents reconvene centrally"): Olfati-Saber flocking towards the
        rally point (the agents' centroid or the map centre) at rest, with obstacle avoidance,
        turned into (a, ω) within Eq. 10. -> (a f[N], ω f[N])"""
        c = self.config
        pos, v, th = state.agent_pos, state.agent_speed, state.agent_heading
        if c.rally_point == "centroid":
            goal = jnp.mean(pos, axis=0)
        else:
            goal = jnp.full((2,), c.map_size / 2, pos.dtype)
        vel = v[:, None] * jnp.stack([jnp.cos(th), jnp.sin(th)], axis=-1)
        u = olfati_saber(
            pos, vel, state.obstacle_pos, state.obstacle_radius, goal, jnp.zeros_like(goal)
        )
        return accel_to_unicycle(u, v, th, self.bounds, response_time=c.dt)

    def _motion_rewards(self, state: EngagementState, neighbors, mask) -> dict:
        c = self.config
        idx, has = assigned_target(state)
        to_target = state.target_pos[idx] - state.agent_pos
        dist = jnp.sqrt(jnp.sum(to_target * to_target, axis=-1))
        bearing = jnp.arctan2(to_target[:, 1], to_target[:, 0])
        delta_theta = jnp.abs(wrap_angle(bearing - state.agent_heading))
        centers = jnp.concatenate([state.obstacle_pos, state.target_pos])
        radii = jnp.concatenate(
            [
                state.obstacle_radius,
                jnp.full((c.num_targets,), c.target_radius, state.obstacle_radius.dtype),
            ]
        )
        valid = jnp.concatenate([jnp.ones((c.num_obstacles,), bool), state.target_alive])
        return {
            "r_orientation": rw.orientation_reward(delta_theta, has, c.w_orientation),
            "r_approach": rw.approach_reward(dist, has, c.w_approach),
            "r_collision": rw.collision_reward(
                state.agent_pos, neighbors, mask, c.collision_radius, c.collision_floor
            ),
            "r_clearance": rw.clearance_reward(
                state.agent_pos,
                centers,
                radii,
                valid,
                c.hit_range,
                c.clearance_penalty,
                c.clearance_reading,
            ),
        }
