"""The one observation builder, shared by training and the autopilot, in two layouts.

The paper's layout (`PAPER`, Sec. 3.4): errors in the world frame, nothing else.

| index | name    | meaning                                        | unit  |
|-------|---------|------------------------------------------------|-------|
| 0:3   | e_p     | position - goal, world frame                    | m     |
| 3:6   | e_v     | velocity - desired velocity, world frame        | m/s   |
| 6:15  | R       | rotation matrix R_{B/E}, row-major flattened    | -     |
| 15:18 | e_omega | body rates - desired rates (0), body frame      | rad/s |
| 18:22 | e_tilt  | tilt angles - desired tilts (0), tilt-rotor only | rad   |

The flight layout (`ObservationLayout(heading_frame=True, action_history=H)`): e_p, e_v
and R are expressed in the setpoint's heading frame (the world turned by the setpoint's
yaw about z, as PX4's RAPTOR does), so the heading error is part of R and one policy
tracks any heading; and the last H actions follow, so a policy flying through a delayed
link can tell what it has already commanded. With `delay_input`, the control delay the
policy flies through (in control periods: how many periods late its command reaches the
rotors) follows them, so one policy can be firm on a fast link and gentle on a slow one.
The base part (what the quadcopter sees, and what the tilt-rotor's transferred layers see)
is e_p, e_v, R, e_omega, then the H previous thrust actions (most recent first), then the
delay; the tilt-rotor's tilt part is e_tilt, then the H previous tilt-rate actions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.rotations import quat_to_matrix, quat_to_rows

E_P = slice(0, 3)
E_V = slice(3, 6)
ROTATION = slice(6, 15)
E_OMEGA = slice(15, 18)
E_TILT = slice(18, 22)
BASE_DIM = 18
TILT_DIM = 22
STATE_DIM = 18            # e_p, e_v, R, e_omega: the part every layout starts with
ROTORS = 4                # thrust actions, and tilt-rate actions of a tilt-rotor


@dataclasses.dataclass(frozen=True)
class ObservationLayout:
    """What a policy observes; a policy file records it (`name`, `action_history`, `delay_input`)."""

    heading_frame: bool = False
    action_history: int = 0
    delay_input: bool = False

    def __post_init__(self) -> None:
        if self.action_history < 0 or (self.action_history and not self.heading_frame):
            raise ValueError(f"the paper's layout has no action history (got {self.action_history})")
        if self.delay_input and not self.heading_frame:
            raise ValueError("the paper's layout has no delay input")

    @property
    def name(self) -> str:
        return "flight" if self.heading_frame else "paper"

    @classmethod
    def named(cls, name: str, action_history: int = 0, delay_input: bool = False) -> "ObservationLayout":
        if name == "paper":
            return cls(False, action_history, delay_input)   # refuses what the paper's layout has not
        if name == "flight":
            return cls(True, action_history, delay_input)
        raise ValueError(f"unknown observation layout {name!r} (known: paper, flight)")

    @property
    def base_dim(self) -> int:
        return STATE_DIM + ROTORS * self.action_history + (1 if self.delay_input else 0)

    @property
    def tilt_dim(self) -> int:
        return ROTORS + ROTORS * self.action_history

    def dim(self, has_tilt: bool) -> int:
        return self.base_dim + (self.tilt_dim if has_tilt else 0)

    def tilt_slice(self) -> slice:
        return slice(self.base_dim, self.base_dim + ROTORS)

    def history_slices(self, has_tilt: bool) -> tuple[slice, slice | None]:
        """Where the previous thrust actions and (tilt-rotor) tilt-rate actions sit."""
        thrust = slice(STATE_DIM, STATE_DIM + ROTORS * self.action_history)
        tilt = slice(self.base_dim + ROTORS, self.dim(True)) if has_tilt else None
        return thrust, tilt

    @property
    def delay_index(self) -> int:
        """Where the delay input sits (the base part's last value); only with `delay_input`."""
        return self.base_dim - 1


PAPER = ObservationLayout()


def observation_dim(has_tilt: bool, layout: ObservationLayout = PAPER) -> int:
    return layout.dim(has_tilt)


def heading_rotation(yaw_rad) -> np.ndarray:
    """(..., 3, 3) rotations of the world into the heading frame: Rz(-yaw)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    rot = np.zeros(np.shape(yaw_rad) + (3, 3))
    rot[..., 0, 0], rot[..., 0, 1], rot[..., 1, 0], rot[..., 1, 1], rot[..., 2, 2] = c, s, -s, c, 1.0
    return rot


def into_heading_frame(cos_yaw: float, sin_yaw: float, x: float, y: float) -> tuple[float, float]:
    """A world-frame (x, y) in the heading frame, in Python floats: `heading_rotation`'s Rz(-yaw)
    for per-tick code that stays in floats."""
    return cos_yaw * x + sin_yaw * y, cos_yaw * y - sin_yaw * x


def build_observation(position_m, velocity_mps, quaternion_wxyz, angular_velocity_rads,
                      tilt_rad, goal_m, out: np.ndarray | None = None, *, layout: ObservationLayout = PAPER,
                      goal_yaw_rad=0.0, action_history=None, delay_periods=0.0) -> np.ndarray:
    """Observation(s) from state arrays; every argument may carry a leading batch dimension.

    `tilt_rad` of last dimension 0 gives a quadcopter's observation, 4 a tilt-rotor's.
    The flight layout also takes the setpoint's yaw and the previous actions, shape
    (..., action_history, n_actuators), most recent first, and with `delay_input` the control
    delay in periods (a scalar or one per vehicle).
    """
    position_m = np.asarray(position_m)
    if position_m.ndim == 1 and out is None and not layout.heading_frame and not layout.action_history:
        # one vehicle in the paper's layout: the same values, copied in one call (this runs every tick)
        return np.concatenate((position_m - goal_m, velocity_mps, quat_to_matrix(quaternion_wxyz).ravel(),
                               angular_velocity_rads, tilt_rad))
    if position_m.ndim == 1 and out is None:
        return _one_flight_observation(position_m, velocity_mps, quaternion_wxyz, angular_velocity_rads, tilt_rad,
                                       goal_m, layout, float(goal_yaw_rad), action_history, float(delay_periods))
    has_tilt = np.shape(tilt_rad)[-1] == ROTORS
    shape = position_m.shape[:-1] + (layout.dim(has_tilt),)
    if out is None:
        out = np.empty(shape)
    error = position_m - goal_m
    rot = quat_to_matrix(quaternion_wxyz)
    if layout.heading_frame:
        turn = heading_rotation(np.broadcast_to(goal_yaw_rad, shape[:-1]))
        error = np.einsum("...ij,...j->...i", turn, error)
        velocity_mps = np.einsum("...ij,...j->...i", turn, velocity_mps)
        rot = turn @ rot
    out[..., E_P] = error
    out[..., E_V] = velocity_mps
    out[..., ROTATION] = rot.reshape(shape[:-1] + (9,))
    out[..., E_OMEGA] = angular_velocity_rads
    if has_tilt:
        out[..., layout.tilt_slice()] = tilt_rad
    if layout.action_history:
        history = np.asarray(action_history)
        thrust, tilt = layout.history_slices(has_tilt)
        out[..., thrust] = history[..., :ROTORS].reshape(shape[:-1] + (-1,))
        if has_tilt:
            out[..., tilt] = history[..., ROTORS:].reshape(shape[:-1] + (-1,))
    if layout.delay_input:
        out[..., layout.delay_index] = delay_periods
    return out


def _one_flight_observation(position_m, velocity_mps, quaternion_wxyz, angular_velocity_rads, tilt_rad, goal_m,
                            layout: ObservationLayout, goal_yaw_rad: float, action_history,
                            delay_periods: float) -> np.ndarray:
    """build_observation of one vehicle in the flight layout, in Python floats: the same values
    as the batched path (to rounding), at a fifth of its cost, since the autopilot builds one
    every tick."""
    c, s = math.cos(goal_yaw_rad), math.sin(goal_yaw_rad)
    ex, ey, ez = (p - g for p, g in zip(position_m.tolist(), np.asarray(goal_m, dtype=float).tolist()))
    vx, vy, vz = np.asarray(velocity_mps, dtype=float).tolist()
    r0, r1, r2 = quat_to_rows(*np.asarray(quaternion_wxyz, dtype=float).tolist())
    turned0, turned1 = zip(*(into_heading_frame(c, s, a, b) for a, b in zip(r0, r1)))  # Rz(-yaw) R: rows 0 and 1 mix
    values = [*into_heading_frame(c, s, ex, ey), ez, *into_heading_frame(c, s, vx, vy), vz, *turned0, *turned1, *r2,
              *np.asarray(angular_velocity_rads, dtype=float).tolist()]
    history = np.asarray(action_history, dtype=float) if layout.action_history else None
    if history is not None:
        values += history[:, :ROTORS].ravel().tolist()
    if layout.delay_input:
        values.append(delay_periods)
    if np.shape(tilt_rad)[-1] == ROTORS:
        values += np.asarray(tilt_rad, dtype=float).tolist()
        if history is not None:
            values += history[:, ROTORS:].ravel().tolist()
    return np.array(values)


def heading_error_rad(obs: np.ndarray) -> np.ndarray:
    """The heading error a flight-layout observation carries (the yaw of R in the heading frame)."""
    return np.arctan2(obs[..., ROTATION.start + 3], obs[..., ROTATION.start])


def observe(state: VehicleState, setpoint: Setpoint, layout: ObservationLayout = PAPER,
            action_history=None, delay_periods: float = 0.0) -> np.ndarray:
    """The policy's observation of one vehicle state relative to a setpoint."""
    return build_observation(state.position_m, state.velocity_mps - setpoint.velocity_mps,
                             state.quaternion_wxyz, state.angular_velocity_rads, state.tilt_rad,
                             setpoint.position_m, layout=layout, goal_yaw_rad=setpoint.yaw_rad,
                             action_history=action_history, delay_periods=delay_periods)
