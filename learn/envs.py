"""Gymnasium environments for the hover task, single and vectorised, over `sitl.physics`.

Observation: `vectorpilot.observation` (18-D quadcopter, 22-D tilt-rotor in the paper's
layout; the flight layout when `FlightConditions` are given).
Action: `vectorpilot.action`, in [-1, 1] per actuator (4 thrusts, then 4 tilt rates).
Reward: `learn.task.reward_terms`, equation (3) or (4); `info` carries each part under
`reward_<part>` and the distance to the goal under `distance_m`.
Termination: outside the bound cube or a non-finite state. Truncation: `max_steps`.

With `FlightConditions` (the flight task) each episode also draws a heading to hold, a
control delay, observation noise, a disturbance force and the airframe's dynamics, and
some episodes start on the ground or end on it (contacts on); the policy sees the noisy
observation, reward and termination the true one.

| id                         | vehicle    | obs | act |
|----------------------------|------------|-----|-----|
| VectorPilot/QuadHover-v0   | quadcopter | 18  | 4   |
| VectorPilot/TiltHover-v0   | tiltrotor  | 22  | 8   |
"""

from __future__ import annotations

import collections

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode

from autopilot.control.carrot import carrots
from autopilot.navigator import NavigatorSettings
from learn.task import (FlightConditions, HoverTask, distance_to_goal, out_of_bounds, reward_terms, sample_ground_start,
                        sample_initial_state, sample_leg, sensed_state, sensing_bias)
from sitl.faults import FaultConfig, Randomisation
from sitl.physics import VehicleBatch
from vectorpilot.action import check_action, scale_action
from vectorpilot.observation import ROTATION, build_observation
from vectorpilot.rotations import euler_to_quat, quat_multiply
from vectorpilot.small_vectors import clip
from vectorpilot.vehicle import GRAVITY_MPS2, VehicleParams, load_vehicle

class HoverBatch:
    """N hover episodes in lockstep: the shared core of both environment classes."""

    def __init__(self, params: VehicleParams, task: HoverTask, n: int, faults: FaultConfig,
                 randomisation: Randomisation, conditions: FlightConditions = FlightConditions(), physics_threads: int = 1):
        self.params, self.task, self.n, self.conditions = params, task, n, conditions
        self.layout = conditions.layout
        self._flight, self._ground = conditions.enabled, conditions.ground   # asked every step: a dataclass compare
        self._moving = conditions.goal_speed_mps > 0 or conditions.leg_fraction > 0
        spread = conditions.dynamics_spread
        if spread:
            band = (1.0 - spread, 1.0 + spread)
            randomisation = Randomisation(mass_scale=band, inertia_scale=band, motor_time_constant_scale=band,
                                          thrust_gain_scale=band)
        self.rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self.vehicles = VehicleBatch(params, n, faults=faults, randomisation=randomisation,
                                     contacts=conditions.ground, sensors=False, rngs=self.rngs, threads=physics_threads)
        self.rest_height_m = _rest_height(params) if conditions.ground else 0.0
        self._task_goal = np.asarray(task.goal_m, dtype=float)
        self.goal = np.tile(self._task_goal, (n, 1))
        self.goal_yaw = np.zeros(n)
        self.goal_end = self.goal.copy()        # where a moving goal is heading (`FlightConditions.goal_speed_mps`)
        self.goal_step_m = np.zeros(n)          # how far it moves per step; 0: it stands
        navigator = NavigatorSettings()
        self.goal_lead_m, self._land_speed_mps = navigator.carrot_lead_m, 1.4 * navigator.land_speed_mps
        self._cruise_speed_mps = navigator.cruise_speed_mps
        self.dt_s = task.control_substeps * params.timestep_s
        self.steps = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.int64)
        dim = self.layout.dim(params.has_tilt)
        self.obs = np.zeros((n, dim))          # what the policy sees
        self.true_obs = np.zeros((n, dim))     # what reward and termination see
        self._no_tilt = np.zeros((n, 0))
        act = params.n_actuators
        self.history = np.zeros((n, max(conditions.action_history, 1), act))  # commanded actions, most recent first
        self.pipeline = np.zeros((n, conditions.delay_steps_max + 1, act))    # commanded actions on their way to the rotors
        self.delay = np.zeros(n, dtype=np.int64)
        self.bias = np.zeros((n, 4, 3))    # position, velocity, attitude (rotation vector), rates
        self._pending = np.arange(conditions.delay_steps_max)[None, :]
        self._replay = conditions.failed_start_replay > 0
        self.starts: list[dict | None] = [None] * n      # each episode's airborne start, while it may be replayed
        self.failed_starts: collections.deque[dict] = collections.deque(maxlen=FAILED_STARTS_KEPT)
        self.noise_rng = np.random.default_rng()  # the per-step noise of the whole batch (one draw a step)
        self._rows = np.arange(n)
        self._gusts = conditions.gust_force_g > 0
        self.steady_push_n = np.zeros((n, 3))   # the episode's constant disturbance, beneath its push
        self.gust_n = np.zeros((n, 3))          # the episode's push (`FlightConditions.gust_force_g`)
        self.gust_from = np.zeros(n, dtype=np.int64)
        self._gust_steps = max(1, round(conditions.gust_duration_s / self.dt_s))

    def seed(self, i: int, seed: int | None) -> None:
        self.rngs[i] = seeding.np_random(seed)[0]
        self.vehicles.rngs[i] = self.rngs[i]
        if i == 0:
            self.noise_rng = np.random.default_rng(None if seed is None else [seed, 1])

    def reset_envs(self, indices) -> np.ndarray:
        """Start a new episode in each of `indices`; returns the whole batch's observation."""
        c = self.conditions
        for i in indices:
            rng = self.rngs[i]
            start = sample_initial_state(self.task, rng, int(self.episodes[i]), self.params.has_tilt)
            goal, self.goal_step_m[i] = self._task_goal, 0.0
            if self._flight:
                ground = sample_ground_start(c, self.task, rng, self.rest_height_m, start) if self._ground else None
                leg = ground is None and c.leg_fraction > 0 and rng.random() < c.leg_fraction
                if self._replay:
                    start = self._replayed_start(i, rng, start, ground is None and not leg)
                if leg:
                    start, goal = sample_leg(start, rng)
                    self.goal_step_m[i] = (0.5 + 0.5 * rng.random()) * self._cruise_speed_mps * self.dt_s
                elif ground is not None:
                    start, goal, kind = ground
                    if self._moving:   # a landing descends at about the navigator's landing speed
                        speed = self._land_speed_mps if kind == "landing" else c.goal_speed_mps
                        self.goal_step_m[i] = (0.3 + 0.7 * rng.random()) * speed * self.dt_s
                yaw = (2.0 * rng.random() - 1.0) * np.pi
                offset = (2.0 * rng.random() - 1.0) * c.start_yaw_max_rad
                start["quaternion_wxyz"] = quat_multiply(euler_to_quat(np.array([0.0, 0.0, yaw + offset])),
                                                         start["quaternion_wxyz"])
                self.goal_yaw[i] = yaw
                self.delay[i] = rng.integers(0, c.delay_steps_max + 1)
                self.bias[i] = sensing_bias(c, rng)
                self.vehicles.push_n[i] = rng.standard_normal(3) * c.disturbance_force_g * self.params.mass_kg * GRAVITY_MPS2
                if self._gusts:
                    self._draw_gust(i, rng)
            self.goal_end[i] = goal
            self.goal[i] = start["position_m"] if self.goal_step_m[i] else goal
            self.vehicles.reset(i, **start)
            self.history[i] = 0.0
            self.pipeline[i] = 0.0
            self.steps[i] = 0
            self.episodes[i] += 1
        return self.observe()

    def _draw_gust(self, i: int, rng: np.random.Generator) -> None:
        """Episode `i`'s push: up to `gust_force_g` m g, level, any direction, from a step of its first half."""
        c = self.conditions
        self.steady_push_n[i] = self.vehicles.push_n[i]
        force = rng.random() * c.gust_force_g * self.params.mass_kg * GRAVITY_MPS2
        direction = rng.random() * 2.0 * np.pi
        self.gust_n[i] = (force * np.cos(direction), force * np.sin(direction), 0.0)
        self.gust_from[i] = rng.integers(0, max(1, self.task.max_steps // 2))

    def observe(self) -> np.ndarray:
        v = self.vehicles
        tilt = v.tilt_rad if self.params.has_tilt else self._no_tilt
        history = self.history[:, :self.conditions.action_history]
        build_observation(v.position_m, v.velocity_mps, v.quaternion_wxyz, v.angular_velocity_rads,
                          tilt, self.goal, out=self.true_obs, layout=self.layout, goal_yaw_rad=self.goal_yaw,
                          action_history=history, delay_periods=self.delay)
        if not self._flight:
            np.copyto(self.obs, self.true_obs)
            return self.obs
        white = self.noise_rng.standard_normal((self.n, 16))
        seen = sensed_state(self.conditions, self.bias, white, v.position_m, v.velocity_mps, v.quaternion_wxyz,
                            v.angular_velocity_rads, tilt)
        return build_observation(*seen, self.goal, out=self.obs, layout=self.layout, goal_yaw_rad=self.goal_yaw,
                                 action_history=history, delay_periods=self.delay)

    def _replayed_start(self, i: int, rng: np.random.Generator, start: dict, airborne: bool) -> dict:
        """`start`, or for a share of airborne episodes one a recent episode left the cube from;
        remembers an airborne start past the SO(3) episodes in case this episode fails too."""
        if airborne and self.failed_starts and rng.random() < self.conditions.failed_start_replay:
            start = dict(self.failed_starts[rng.integers(len(self.failed_starts))])
        replayable = airborne and self.episodes[i] >= self.task.so3_episodes
        self.starts[i] = dict(start) if replayable else None
        return start

    def _remember_failed_starts(self, failed: np.ndarray) -> None:
        for i in np.flatnonzero(failed):
            if self.starts[i] is not None:
                self.failed_starts.append(self.starts[i])

    def privileged(self) -> np.ndarray:
        """What a privileged critic sees beyond the true observation (`PPOConfig.privileged_critic`),
        which the policy cannot: the commanded actions still on their way to the rotors (zero
        past the episode's delay), the delay one-hot, the disturbance force in units of its
        std, and the airframe's drawn dynamics. The value of a state through a delay depends
        on them; a critic blind to them gives the actor noisier advantages."""
        c = self.conditions
        pending = self.pipeline[:, :c.delay_steps_max] * (self._pending < self.delay[:, None])[..., None]
        delay = np.zeros((self.n, c.delay_steps_max + 1))
        delay[self._rows, self.delay] = 1.0
        force_std = max(c.disturbance_force_g, 1e-3) * self.params.mass_kg * GRAVITY_MPS2
        return np.concatenate([pending.reshape(self.n, -1), delay, self.vehicles.push_n / force_std,
                               (self.vehicles.dynamics_scale - 1.0) / max(c.dynamics_spread, 1e-3)], axis=1)

    def critic_observation(self) -> np.ndarray:
        """The privileged critic's input: the true observation, then `privileged()`."""
        return np.concatenate([self.true_obs, self.privileged()], axis=1)

    def step(self, action: np.ndarray):
        a = check_action(action, self.params.n_actuators).reshape(self.n, self.params.n_actuators)
        clipped = clip(a, -1.0, 1.0)
        applied = a
        if self._flight:
            self.pipeline[:, 1:] = self.pipeline[:, :-1]
            self.pipeline[:, 0] = clipped
            applied = self.pipeline[self._rows, self.delay]
            self.history[:, 1:] = self.history[:, :-1]
            self.history[:, 0] = clipped
        thrust, tilt_rate = scale_action(applied, self.params, self.conditions.thrust_range)
        if self._gusts:
            pushing = (self.steps >= self.gust_from) & (self.steps < self.gust_from + self._gust_steps)
            np.add(self.steady_push_n, pushing[:, None] * self.gust_n, out=self.vehicles.push_n)
        self.vehicles.step(thrust, tilt_rate, self.task.control_substeps)
        self.steps += 1
        if self._moving:
            self._advance_goals()
        obs = self.observe()
        truth = self.true_obs
        distance = distance_to_goal(truth)
        terms = reward_terms(self.task, truth, clipped, self.layout, distance_m=distance)
        reward = sum(terms.values())
        terminated = out_of_bounds(self.task, truth)
        if self._ground:
            terminated |= _capsized(truth, self.vehicles.position_m[:, 2] - self.rest_height_m)
        truncated = (self.steps >= self.task.max_steps) & ~terminated
        if self._replay and terminated.any():
            self._remember_failed_starts(terminated)
        info = {f"reward_{k}": v for k, v in terms.items()}
        info["distance_m"] = distance
        return obs, reward, terminated, truncated, info

    def _advance_goals(self) -> None:
        """Move each moving goal toward its end, then keep it within the carrot's lead of the
        vehicle: the navigator's rule (`Navigator._advance_carrot`), so training sees the setpoints a mission gives."""
        rows = self.goal_step_m > 0
        if rows.any():
            moved = carrots(self.goal[rows], self.goal_end[rows], self.goal_step_m[rows])
            self.goal[rows] = carrots(self.vehicles.position_m[rows], moved, self.goal_lead_m)


FAILED_STARTS_KEPT = 256   # the latest starts episodes left the cube from (`FlightConditions.failed_start_replay`)


def privileged_dim(conditions: FlightConditions, n_actuators: int) -> int:
    """The width of `HoverBatch.privileged()`."""
    return conditions.delay_steps_max * (n_actuators + 1) + 1 + 3 + 4


def _capsized(obs: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Tipped past 90 degrees near the ground: a crash (R[2, 2] is the body z axis's up component)."""
    return (obs[:, ROTATION.start + 8] < 0.0) & (height_m < 0.3)


def _rest_height(params: VehicleParams) -> float:
    """Where the centre of mass settles with the rotors off on the ground (the landed height)."""
    batch = VehicleBatch(params, 1, contacts=True, sensors=False)
    batch.reset(0, position_m=(0.0, 0.0, 0.3), rotor_thrust_n=0.0)
    for _ in range(200):
        batch.step(np.zeros((1, 4)), np.zeros((1, 4)) if params.has_tilt else None)
    return float(batch.position_m[0, 2])


def _spaces(params: VehicleParams, conditions: FlightConditions = FlightConditions()):
    obs_space = gymnasium.spaces.Box(-np.inf, np.inf, (conditions.layout.dim(params.has_tilt),), np.float64)
    act_space = gymnasium.spaces.Box(-1.0, 1.0, (params.n_actuators,), np.float32)
    return obs_space, act_space


def _resolve(vehicle: str | VehicleParams) -> VehicleParams:
    return vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)


class HoverEnv(gymnasium.Env):
    """One vehicle learning to hover at the goal (Sec. 3 of the paper)."""

    metadata = {"render_modes": []}

    def __init__(self, vehicle: str | VehicleParams = "tiltrotor", task: HoverTask | None = None,
                 faults: FaultConfig | None = None, randomisation: Randomisation | None = None):
        self.params = _resolve(vehicle)
        self.task = task or HoverTask()
        self.core = HoverBatch(self.params, self.task, 1, faults or FaultConfig(), randomisation or Randomisation())
        self.observation_space, self.action_space = _spaces(self.params)
        self.dt = self.task.control_substeps * self.params.timestep_s

    @property
    def vehicles(self) -> VehicleBatch:
        return self.core.vehicles

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.rngs[0] = self.np_random
        self.core.vehicles.rngs[0] = self.np_random
        self.core.reset_envs([0])
        return self.core.obs[0].copy(), {"episode_index": int(self.core.episodes[0] - 1)}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.core.step(action)
        return (obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]),
                {k: float(v[0]) for k, v in info.items()})


class HoverVecEnv(gymnasium.vector.VectorEnv):
    """`num_envs` hover episodes stepped in one call, numpy arrays in and out.

    Sub-environment i behaves exactly as HoverEnv reset with seed `seed + i`. Finished
    episodes reset in the same step (autoreset mode SAME_STEP): the returned observation
    starts the next episode and `info["final_obs"]` holds the last one (rows marked by
    `info["_final_obs"]`).

    `physics_threads` steps the vehicles on that many threads (`VehicleBatch`): the same
    bits at any count.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 64, vehicle: str | VehicleParams = "tiltrotor", task: HoverTask | None = None,
                 faults: FaultConfig | None = None, randomisation: Randomisation | None = None,
                 conditions: FlightConditions = FlightConditions(), physics_threads: int = 1):
        self.params = _resolve(vehicle)
        self.task = task or HoverTask()
        self.num_envs = num_envs
        self.core = HoverBatch(self.params, self.task, num_envs, faults or FaultConfig(), randomisation or Randomisation(),
                               conditions, physics_threads)
        self.single_observation_space, self.single_action_space = _spaces(self.params, conditions)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.dt = self.task.control_substeps * self.params.timestep_s
        self.privileged_critic = False   # set by PPO: also put the last critic observation of finished episodes in `info`

    @property
    def vehicles(self) -> VehicleBatch:
        return self.core.vehicles

    def critic_observation(self) -> np.ndarray:
        """The privileged critic's input for the current observation (`HoverBatch.critic_observation`)."""
        return self.core.critic_observation()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        for i in range(self.num_envs):
            if seed is not None or self.core.episodes[i] == 0:
                self.core.seed(i, None if seed is None else seed + i)
        self.core.reset_envs(range(self.num_envs))
        return self.core.obs.copy(), {}

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.core.step(actions)
        done = terminated | truncated
        if done.any():
            info["final_obs"] = obs.copy()
            info["_final_obs"] = done.copy()
            if self.privileged_critic:
                info["final_critic_obs"] = self.core.critic_observation()
            self.core.reset_envs(np.flatnonzero(done))
        return self.core.obs.copy(), reward, terminated, truncated, info

