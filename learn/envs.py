"""Gymnasium environments for the hover task, single and vectorised, over `sitl.physics`.

Observation: `vectorpilot.observation` (18-D quadcopter, 22-D tilt-rotor).
Action: `vectorpilot.action`, in [-1, 1] per actuator (4 thrusts, then 4 tilt rates).
Reward: `learn.task.reward_terms`, equation (3) or (4); `info` carries each part under
`reward_<part>` and the distance to the goal under `distance_m`.
Termination: outside the bound cube or a non-finite state. Truncation: `max_steps`.

| id                         | vehicle    | obs | act |
|----------------------------|------------|-----|-----|
| VectorPilot/QuadHover-v0   | quadcopter | 18  | 4   |
| VectorPilot/TiltHover-v0   | tiltrotor  | 22  | 8   |
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode

from learn.task import HoverTask, distance_to_goal, out_of_bounds, reward_terms, sample_initial_state
from sitl.faults import FaultConfig, Randomisation
from sitl.physics import VehicleBatch
from vectorpilot.action import check_action, scale_action
from vectorpilot.observation import build_observation, observation_dim
from vectorpilot.vehicle import VehicleParams, load_vehicle

ENV_IDS = {"quadcopter": "VectorPilot/QuadHover-v0", "tiltrotor": "VectorPilot/TiltHover-v0"}


class HoverBatch:
    """N hover episodes in lockstep: the shared core of both environment classes."""

    def __init__(self, params: VehicleParams, task: HoverTask, n: int, faults: FaultConfig,
                 randomisation: Randomisation):
        self.params, self.task, self.n = params, task, n
        self.rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self.vehicles = VehicleBatch(params, n, faults=faults, randomisation=randomisation,
                                     contacts=False, sensors=False, rngs=self.rngs)
        self.goal = np.tile(np.asarray(task.goal_m, dtype=float), (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, observation_dim(params.has_tilt)))
        self._no_tilt = np.zeros((n, 0))

    def seed(self, i: int, seed: int | None) -> None:
        self.rngs[i] = seeding.np_random(seed)[0]
        self.vehicles.rngs[i] = self.rngs[i]

    def reset_envs(self, indices) -> np.ndarray:
        """Start a new episode in each of `indices`; returns the whole batch's observation."""
        for i in indices:
            start = sample_initial_state(self.task, self.rngs[i], int(self.episodes[i]), self.params.has_tilt)
            self.vehicles.reset(i, **start)
            self.steps[i] = 0
            self.episodes[i] += 1
        return self.observe()

    def observe(self) -> np.ndarray:
        v = self.vehicles
        tilt = v.tilt_rad if self.params.has_tilt else self._no_tilt
        return build_observation(v.position_m, v.velocity_mps, v.quaternion_wxyz, v.angular_velocity_rads,
                                 tilt, self.goal, out=self.obs)

    def step(self, action: np.ndarray):
        a = check_action(action, self.params.n_actuators).reshape(self.n, self.params.n_actuators)
        thrust, tilt_rate = scale_action(a, self.params)
        self.vehicles.step(thrust, tilt_rate, self.task.control_substeps)
        self.steps += 1
        obs = self.observe()
        terms = reward_terms(self.task, obs, np.clip(a, -1.0, 1.0))
        reward = sum(terms.values())
        terminated = out_of_bounds(self.task, obs)
        truncated = (self.steps >= self.task.max_steps) & ~terminated
        info = {f"reward_{k}": v for k, v in terms.items()}
        info["distance_m"] = distance_to_goal(obs)
        return obs, reward, terminated, truncated, info


def _spaces(params: VehicleParams):
    obs_space = gymnasium.spaces.Box(-np.inf, np.inf, (observation_dim(params.has_tilt),), np.float64)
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
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 64, vehicle: str | VehicleParams = "tiltrotor", task: HoverTask | None = None,
                 faults: FaultConfig | None = None, randomisation: Randomisation | None = None):
        self.params = _resolve(vehicle)
        self.task = task or HoverTask()
        self.num_envs = num_envs
        self.core = HoverBatch(self.params, self.task, num_envs, faults or FaultConfig(), randomisation or Randomisation())
        self.single_observation_space, self.single_action_space = _spaces(self.params)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.dt = self.task.control_substeps * self.params.timestep_s

    @property
    def vehicles(self) -> VehicleBatch:
        return self.core.vehicles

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
            self.core.reset_envs(np.flatnonzero(done))
        return self.core.obs.copy(), reward, terminated, truncated, info


def register_envs() -> None:
    for vehicle, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="learn.envs:HoverEnv", kwargs={"vehicle": vehicle})
