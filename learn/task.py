"""The hover task of Sec. 3 of the paper: initial states, reward (3)/(4), termination;
and the flight conditions the flight task adds to it (`FlightConditions`).

The task computes from state arrays and never steps physics (dm_control's split): the
environments, the evaluation trials and the PID tests all share it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.action import FULL_THRUST, PAPER_THRUST
from vectorpilot.config import ConfigError, param
from vectorpilot.observation import E_OMEGA, E_P, E_V, PAPER, ROTATION, ObservationLayout, heading_error_rad
from vectorpilot.rotations import euler_to_quat, quat_multiply, uniform_quaternion
from vectorpilot.small_vectors import clip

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
    alpha_yaw: float = param(0.0, lo=0.0, hi=1e6, doc="not in the paper (0): weight of |heading error| (flight layout only)")
    precision_bonus: float = param(0.0, lo=0.0, hi=1e6, doc="not in the paper (0): a bonus per step of this times "
                                   "exp(-|e_p| / precision_scale_m), sharpest at the goal")
    precision_scale_m: float = param(0.05, unit="m", lo=1e-3, hi=10.0, doc="length scale of the precision bonus")
    alpha_p_axes: float = param(0.0, lo=0.0, hi=1e6, doc="not in the paper (0): weight of |e_x| + |e_y| + |e_z|, which "
                                "charges a miss across a larger error to first order (|e_p| charges it to second: "
                                "0.3 m high while 0.6 m behind adds 0.07 m to it)")
    heading_level_power: float = param(0.0, lo=0.0, hi=64.0, doc="not in the paper (0): the heading term is scaled by "
                                       "the cosine of the body's tilt from level (clipped at 0) to this power, so a tilted "
                                       "body rights itself before it turns, as PX4's attitude control gives yaw way to roll "
                                       "and pitch (MC_YAW_WEIGHT)")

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
    centred = 2.0 * u - 1.0          # uniform in [-1, 1)
    speed, rate = u[3:5].tolist()    # Python floats: the same arithmetic, without numpy's cost per scalar
    position = np.asarray(task.goal_m) + centred[0:3] * task.start_half_width_m
    velocity = normal[0:3] * (speed * task.start_speed_max_mps / math.sqrt(normal[0:3] @ normal[0:3]))
    rates = normal[3:6] * (rate * task.start_rate_max_rads / math.sqrt(normal[3:6] @ normal[3:6]))
    if episode_index < task.so3_episodes:
        quat = uniform_quaternion(u[5:8])
    else:
        quat = euler_to_quat(centred[5:8] * task.start_attitude_max_rad)
    tilt = centred[8:12] * task.start_tilt_max_rad if has_tilt else np.zeros(4)
    return {"position_m": position, "quaternion_wxyz": quat, "velocity_mps": velocity,
            "angular_velocity_rads": rates, "tilt_rad": tilt}


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis by element-wise sums (bit-identical in any batch)."""
    sq = x * x
    total = sq[..., 0]
    for k in range(1, x.shape[-1]):
        total = total + sq[..., k]
    return np.sqrt(total)


def _abs_sum(x: np.ndarray) -> np.ndarray:
    """Sum of absolute values over the last axis, element by element (bit-identical in any batch)."""
    total = np.abs(x[..., 0])
    for k in range(1, x.shape[-1]):
        total = total + np.abs(x[..., k])
    return total


def reward_terms(task: HoverTask, obs: np.ndarray, action: np.ndarray, layout: ObservationLayout = PAPER, *,
                 distance_m: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The signed parts of reward (3), or (4) with a tilt observation; their sum is the reward.

    `distance_m`: `distance_to_goal(obs)` where the caller has it already."""
    has_tilt = obs.shape[-1] > layout.dim(False)
    distance = distance_to_goal(obs) if distance_m is None else distance_m
    roll = np.arctan2(obs[..., _R21], obs[..., _R22])
    pitch = np.arcsin(clip(obs[..., _R20], -1.0, 1.0))
    terms = {
        "alive": np.full(obs.shape[:-1], task.beta),
        "action": -task.alpha_a * _norm(action),
        "position": -task.alpha_p * distance,
        "velocity": -task.alpha_v * _norm(obs[..., E_V]),
        "rate": -task.alpha_omega * _norm(obs[..., E_OMEGA]),
        "roll": -task.alpha_phi * np.abs(roll),
        "pitch": -task.alpha_theta * np.abs(pitch),
    }
    if task.alpha_p_axes:
        terms["position_axes"] = -task.alpha_p_axes * _abs_sum(obs[..., E_P])
    if has_tilt:
        terms["tilt"] = -task.alpha_tilt * _norm(obs[..., layout.tilt_slice()])
    if task.goal_bonus:
        terms["goal_bonus"] = np.where(distance < task.goal_bonus_radius_m, task.goal_bonus, 0.0)
    if task.alpha_yaw and layout.heading_frame:
        heading = -task.alpha_yaw * np.abs(heading_error_rad(obs))
        if task.heading_level_power:
            heading = heading * np.maximum(obs[..., _R22], 0.0) ** task.heading_level_power
        terms["heading"] = heading
    if task.precision_bonus:
        terms["precision"] = task.precision_bonus * np.exp(-distance / task.precision_scale_m)
    return terms


def out_of_bounds(task: HoverTask, obs: np.ndarray) -> np.ndarray:
    """True where the vehicle left the bound cube or its state is no longer finite."""
    outside = (np.abs(obs[..., E_P]) > task.bound_half_width_m).any(axis=-1)
    return outside | ~np.isfinite(obs).all(axis=-1)


def distance_to_goal(obs: np.ndarray) -> np.ndarray:
    return _norm(obs[..., E_P])


WHITE_SHARE = 0.25   # white noise std per step, as a share of the episode bias's std


@dataclasses.dataclass(frozen=True)
class FlightConditions:
    """What the autopilot really meets, drawn per training episode; all off by default (the
    paper's ideal conditions). Noise is a bias of the given standard deviation held for the
    episode plus white noise of a quarter of it per step (`WHITE_SHARE`): the sensor
    estimator's errors drift slowly (GPS) more than they jitter. Reward and termination see the true state."""

    action_history: int = param(0, lo=0, hi=64, doc="previous actions in the observation (the flight layout)")
    delay_steps_max: int = param(0, lo=0, hi=64, doc="actions reach the rotors after 0..this control periods, drawn per episode")
    delay_input: bool = param(False, doc="the episode's delay in the observation (the flight layout's delay input): the "
                              "autopilot fills it from the link it measures")
    position_noise_m: float = param(0.0, unit="m", lo=0.0, hi=10.0, doc="observed position error: bias and white noise std")
    velocity_noise_mps: float = param(0.0, unit="m/s", lo=0.0, hi=10.0, doc="observed velocity: bias and white noise std")
    attitude_noise_rad: float = param(0.0, unit="rad", lo=0.0, hi=1.0, doc="observed attitude: small-rotation bias and white noise std")
    rate_noise_rads: float = param(0.0, unit="rad/s", lo=0.0, hi=10.0, doc="observed body rates: bias and white noise std")
    tilt_noise_rad: float = param(0.0, unit="rad", lo=0.0, hi=1.0, doc="observed tilt angles: white noise std")
    disturbance_force_g: float = param(0.0, lo=0.0, hi=1.0, doc="a constant force per episode, std as a fraction of m g (RLtools: 1/20)")
    gust_force_g: float = param(0.0, lo=0.0, hi=2.0, doc="a push per episode: a level force of up to this fraction "
                                "of m g (uniform), in a random direction, for gust_duration_s from a random step of the "
                                "episode's first half, as `sitl --gust` pushes a flight (0: none)")
    gust_duration_s: float = param(0.5, unit="s", lo=0.01, hi=10.0, doc="how long a training push lasts")
    dynamics_spread: float = param(0.0, lo=0.0, hi=0.5, doc="mass, inertia, motor lag and thrust gain each drawn in 1 +- this")
    takeoff_fraction: float = param(0.0, lo=0.0, hi=1.0, doc="episodes that start at rest on the ground with the goal above")
    landing_fraction: float = param(0.0, lo=0.0, hi=1.0, doc="episodes that start low with the goal at or under the ground")
    start_yaw_max_rad: float = param(0.0, unit="rad", lo=0.0, hi=math.pi, doc="heading error at the start in +-this (0: the task's attitudes)")
    goal_speed_mps: float = param(0.0, unit="m/s", lo=0.0, hi=10.0, doc="takeoff and landing episodes: the goal starts at "
                                  "the vehicle and moves toward its end as the navigator's carrot does, at 0.3-1 x this "
                                  "drawn per episode (0: the goal stands at its end)")
    full_thrust: bool = param(False, doc="actions span each rotor's whole thrust range (`vectorpilot.action`'s `full` "
                              "thrust range; the paper's scaling stops at F_h + (F_max - F_min) / 2); the policy file records it")
    failed_start_replay: float = param(0.0, lo=0.0, hi=1.0, doc="airborne episodes that start again from where a recent "
                                       "one left the cube (the thrown starts a policy loses are rare among uniform ones)")
    leg_fraction: float = param(0.0, lo=0.0, hi=1.0, doc="airborne episodes that fly a mission leg: near level and slow, "
                                "the goal starts at the vehicle and moves 1.5-4 m, mostly level, at 0.5-1 x the "
                                "navigator's cruise speed as its carrot does (the cruise a hover start never trains)")

    def __post_init__(self) -> None:
        if self.takeoff_fraction + self.landing_fraction > 1.0:
            raise ConfigError(f"takeoff_fraction + landing_fraction ({self.takeoff_fraction + self.landing_fraction:g}) exceed 1")

    @property
    def layout(self) -> ObservationLayout:
        return (ObservationLayout(heading_frame=True, action_history=self.action_history, delay_input=self.delay_input)
                if self.enabled else PAPER)

    @property
    def thrust_range(self) -> str:
        """The action scaling's thrust range (`vectorpilot.action.THRUST_RANGES`)."""
        return FULL_THRUST if self.full_thrust else PAPER_THRUST

    @property
    def enabled(self) -> bool:
        return self != FlightConditions()

    @property
    def ground(self) -> bool:
        """Some episodes touch the ground: the physics needs contacts."""
        return self.takeoff_fraction > 0 or self.landing_fraction > 0


LANDING_AIM_BELOW_M = 0.06   # landing goals from this far under the landed height (the ground plane) ...


def sample_ground_start(conditions: FlightConditions, task: HoverTask, rng: np.random.Generator, rest_height_m: float,
                        start: dict) -> tuple[dict, np.ndarray, str] | None:
    """A takeoff or landing episode instead of `start`, and its kind; or None for an airborne one.

    Takeoff: at rest on the ground (rotors idle), level, the goal 0.3-1.5 m above and up to
    0.3 m aside (the navigator's carrot climbs from where the vehicle stands). Landing: 0.1-1.5 m
    up, slow and near level, the goal from the ground plane (where the supervisor lets a
    ground-trained policy aim a landing) to just above the landed height."""
    u = rng.random(8)
    kind = u[0]
    if kind >= conditions.takeoff_fraction + conditions.landing_fraction:
        return None
    base = np.array([0.0, 0.0, rest_height_m])
    yaw = (2.0 * u[1] - 1.0) * math.pi
    if kind < conditions.takeoff_fraction:
        goal = base + np.array([0.6 * u[2] - 0.3, 0.6 * u[3] - 0.3, 0.3 + 1.2 * u[4]])
        state = {"position_m": base, "quaternion_wxyz": euler_to_quat(np.array([0.0, 0.0, yaw])),
                 "velocity_mps": np.zeros(3), "angular_velocity_rads": np.zeros(3),
                 "tilt_rad": np.zeros_like(start["tilt_rad"]), "rotor_thrust_n": 0.0}
    else:
        state = _near_level(start, rng.random(3), yaw)
        state["position_m"] = position = base + np.array([0.0, 0.0, 0.1 + 1.4 * u[2]])
        goal = np.array([0.6 * u[3] - 0.3, 0.6 * u[4] - 0.3, rest_height_m - LANDING_AIM_BELOW_M + 0.08 * u[5]])
        goal[2] = min(goal[2], position[2])
        return state, goal, "landing"
    return state, goal, "takeoff"


LEG_LENGTH_M = (1.5, 4.0)   # a leg fits the training episode (`train_max_steps`) at the cruise speed
LEG_CLIMB_MAX_M = 0.5       # of it, at most this up or down


def sample_leg(start: dict, rng: np.random.Generator) -> tuple[dict, np.ndarray]:
    """A mission leg instead of the airborne `start`: near level and slow where `start` is, and the
    end of the leg its goal moves toward (`FlightConditions.leg_fraction`)."""
    u = rng.random(6)
    bearing, length = 2.0 * math.pi * u[0], LEG_LENGTH_M[0] + (LEG_LENGTH_M[1] - LEG_LENGTH_M[0]) * u[1]
    climb = (2.0 * u[2] - 1.0) * LEG_CLIMB_MAX_M
    level = math.sqrt(length * length - climb * climb)
    end = start["position_m"] + np.array([level * math.cos(bearing), level * math.sin(bearing), climb])
    return _near_level(start, u[3:6], 0.0), end


NEAR_LEVEL_MAX_RAD = 0.2   # roll and pitch of a landing's or a leg's start


def _near_level(start: dict, unit: np.ndarray, yaw_rad: float) -> dict:
    """`start` calmed, as a landing or a leg begins: roll and pitch within +-NEAR_LEVEL_MAX_RAD from
    three uniform draws `unit`, facing `yaw_rad`, at half its speed and 0.3 of its rates and tilts."""
    tilt_small = (2.0 * unit - 1.0) * np.array([NEAR_LEVEL_MAX_RAD, NEAR_LEVEL_MAX_RAD, 0.0])
    return {**start, "quaternion_wxyz": euler_to_quat(tilt_small + np.array([0.0, 0.0, yaw_rad])),
            "velocity_mps": start["velocity_mps"] * 0.5, "angular_velocity_rads": start["angular_velocity_rads"] * 0.3,
            "tilt_rad": start["tilt_rad"] * 0.3}


def _sensing_std(c: FlightConditions) -> np.ndarray:
    """(4, 1): the standard deviations of the position, velocity, attitude and rate errors."""
    return np.array([c.position_noise_m, c.velocity_noise_mps, c.attitude_noise_rad, c.rate_noise_rads])[:, None]


def sensing_bias(conditions: FlightConditions, rng: np.random.Generator) -> np.ndarray:
    """One episode's (4, 3) sensing bias: position, velocity, attitude rotation vector, rates."""
    return rng.standard_normal((4, 3)) * _sensing_std(conditions)


def sensed_state(conditions: FlightConditions, bias: np.ndarray, white: np.ndarray, position_m, velocity_mps,
                 quaternion_wxyz, angular_velocity_rads, tilt_rad) -> tuple[np.ndarray, ...]:
    """The state as the controller sees it: each of position, velocity, attitude (a small body
    rotation) and body rates off by its episode bias plus white noise, the tilts by white noise.

    `bias` (..., 4, 3): position, velocity, attitude rotation vector, rates, drawn per episode
    with the conditions' standard deviations; `white` (..., 16): standard normal draws."""
    off = bias + white[..., :12].reshape(bias.shape) * (WHITE_SHARE * _sensing_std(conditions))
    half = 0.5 * off[..., 2, :]
    turn = np.concatenate([np.ones(half.shape[:-1] + (1,)), half], axis=-1)
    turn /= np.linalg.norm(turn, axis=-1, keepdims=True)
    tilt = np.asarray(tilt_rad)
    if tilt.shape[-1]:
        tilt = tilt + white[..., 12:16] * conditions.tilt_noise_rad
    return (position_m + off[..., 0, :], velocity_mps + off[..., 1, :], quat_multiply(quaternion_wxyz, turn),
            angular_velocity_rads + off[..., 3, :], tilt)
