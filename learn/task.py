"""The hover task of Sec. 3 of the paper: initial states, reward (3)/(4), termination.

The task computes from state arrays and never steps physics (dm_control's split): the
environments, the evaluation trials and the PID tests all share it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.config import ConfigError, param
from vectorpilot.observation import E_OMEGA, E_P, E_TILT, E_V, ROTATION
from vectorpilot.rotations import euler_to_quat, uniform_quaternion

# Row-major indices of R[2, 0], R[2, 1], R[2, 2] inside the observation.
_R20, _R21, _R22 = ROTATION.start + 6, ROTATION.start + 7, ROTATION.start + 8


@dataclasses.dataclass(frozen=True)
class HoverTask:
    """Hover at a goal. Defaults are the paper's training task; `ablation()` its fault test."""

    goal_m: tuple[float, ...] = param((0.0, 0.0, 5.0), unit="m", lo=-1000.0, hi=1000.0, length=3, doc="goal position, world frame")
    start_half_width_m: float = param(1.0, unit="m", lo=0.0, hi=100.0, doc="start positions uniform in this cube around the goal (2 m cube)")
    bound_half_width_m: float = param(1.5, unit="m", lo=0.01, hi=100.0, doc="episode terminates outside this cube around the goal (3 m cube)")
    start_speed_max_mps: float = param(1.0, unit="m/s", lo=0.0, hi=100.0, doc="|v| uniform in [0, this], random direction")
    start_rate_max_rads: float = param(1.0, unit="rad/s", lo=0.0, hi=100.0, doc="|omega| uniform in [0, this], random axis")
    so3_episodes: int = param(500, lo=0, hi=10**9, doc="first episodes (per environment) with attitude uniform on SO(3)")
    start_attitude_max_rad: float = param(math.pi / 3, unit="rad", lo=0.0, hi=math.pi, doc="afterwards roll, pitch, yaw uniform in +-this")
    start_tilt_max_rad: float = param(math.pi / 3, unit="rad", lo=0.0, hi=math.pi / 2, doc="tilt angles uniform in +-this (tilt-rotor)")
    max_steps: int = param(1500, lo=1, hi=10**9, doc="episode truncated after this many control steps")
    control_substeps: int = param(1, lo=1, hi=100, doc="physics steps per action: 1 = 100 Hz (the autopilot's rate), 5 = 20 Hz (the released code)")
    success_radius_m: float = param(0.2, unit="m", lo=0.0, hi=100.0, doc="distance counted as reaching the goal (Sec. 5.2)")
    beta: float = param(5.0, lo=0.0, hi=1e6, doc="alive bonus")
    alpha_a: float = param(0.25, lo=0.0, hi=1e6, doc="weight of |a|")
    alpha_p: float = param(1.0, lo=0.0, hi=1e6, doc="weight of |e_p|")
    alpha_v: float = param(0.05, lo=0.0, hi=1e6, doc="weight of |e_v|")
    alpha_omega: float = param(0.25, lo=0.0, hi=1e6, doc="weight of |e_omega|")
    alpha_phi: float = param(0.1, lo=0.0, hi=1e6, doc="weight of |roll|")
    alpha_theta: float = param(0.1, lo=0.0, hi=1e6, doc="weight of |pitch|")
    alpha_tilt: float = param(0.5, lo=0.0, hi=1e6, doc="weight of |e_tilt| (tilt-rotor, Eq. 4)")
    goal_bonus: float = param(0.0, lo=0.0, hi=1e6, doc="not in the paper (0): bonus per step within goal_bonus_radius_m, as the released code's +15")
    goal_bonus_radius_m: float = param(0.0866, unit="m", lo=0.0, hi=100.0, doc="radius of the goal bonus (released code: |(0.05, 0.05, 0.05)|)")

    def __post_init__(self) -> None:
        if self.start_half_width_m >= self.bound_half_width_m:
            raise ConfigError(f"start_half_width_m ({self.start_half_width_m:g}) must be inside bound_half_width_m "
                              f"({self.bound_half_width_m:g})")
        if self.goal_m[2] - self.bound_half_width_m < 0.3:
            raise ConfigError(f"goal_m z ({self.goal_m[2]:g}) must be at least bound_half_width_m + 0.3 m above the ground: "
                              "the learning task never touches the floor")

    @classmethod
    def ablation(cls, **overrides) -> "HoverTask":
        """The fault ablation of Sec. 5.2: goal (0, 0, 3), start within 1 m, attitudes +-pi/3."""
        return cls(**{"goal_m": (0.0, 0.0, 3.0), "so3_episodes": 0, **overrides})


def sample_initial_state(task: HoverTask, rng: np.random.Generator, episode_index: int, has_tilt: bool) -> dict:
    """One initial state from one uniform and one normal draw of `rng` (reproducible, and
    cheap: resets are frequent early in training)."""
    u = rng.random(12)
    normal = rng.standard_normal(6)
    position = np.asarray(task.goal_m) + (2.0 * u[0:3] - 1.0) * task.start_half_width_m
    velocity = normal[0:3] * (u[3] * task.start_speed_max_mps / math.sqrt(normal[0:3] @ normal[0:3]))
    rates = normal[3:6] * (u[4] * task.start_rate_max_rads / math.sqrt(normal[3:6] @ normal[3:6]))
    if episode_index < task.so3_episodes:
        quat = uniform_quaternion(u[5:8])
    else:
        quat = euler_to_quat((2.0 * u[5:8] - 1.0) * task.start_attitude_max_rad)
    tilt = (2.0 * u[8:12] - 1.0) * task.start_tilt_max_rad if has_tilt else np.zeros(4)
    return {"position_m": position, "quaternion_wxyz": quat, "velocity_mps": velocity,
            "angular_velocity_rads": rates, "tilt_rad": tilt}


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis by element-wise sums (bit-identical in any batch)."""
    sq = x * x
    total = sq[..., 0]
    for k in range(1, x.shape[-1]):
        total = total + sq[..., k]
    return np.sqrt(total)


def reward_terms(task: HoverTask, obs: np.ndarray, action: np.ndarray) -> dict[str, np.ndarray]:
    """The signed parts of reward (3), or (4) with a tilt observation; their sum is the reward."""
    has_tilt = obs.shape[-1] > E_TILT.start
    roll = np.arctan2(obs[..., _R21], obs[..., _R22])
    pitch = np.arcsin(np.clip(obs[..., _R20], -1.0, 1.0))
    terms = {
        "alive": np.full(obs.shape[:-1], task.beta),
        "action": -task.alpha_a * _norm(action),
        "position": -task.alpha_p * _norm(obs[..., E_P]),
        "velocity": -task.alpha_v * _norm(obs[..., E_V]),
        "rate": -task.alpha_omega * _norm(obs[..., E_OMEGA]),
        "roll": -task.alpha_phi * np.abs(roll),
        "pitch": -task.alpha_theta * np.abs(pitch),
    }
    if has_tilt:
        terms["tilt"] = -task.alpha_tilt * _norm(obs[..., E_TILT])
    if task.goal_bonus:
        terms["goal_bonus"] = np.where(_norm(obs[..., E_P]) < task.goal_bonus_radius_m, task.goal_bonus, 0.0)
    return terms


def out_of_bounds(task: HoverTask, obs: np.ndarray) -> np.ndarray:
    """True where the vehicle left the bound cube or its state is no longer finite."""
    e_p = obs[..., E_P]
    outside = np.any(np.abs(e_p) > task.bound_half_width_m, axis=-1)
    return outside | ~np.all(np.isfinite(obs), axis=-1)


def distance_to_goal(obs: np.ndarray) -> np.ndarray:
    return _norm(obs[..., E_P])
