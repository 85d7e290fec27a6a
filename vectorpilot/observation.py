"""The one observation builder (Sec. 3.4 of the paper), shared by training and the autopilot.

| index | name    | meaning                                        | unit  |
|-------|---------|------------------------------------------------|-------|
| 0:3   | e_p     | position - goal, world frame                    | m     |
| 3:6   | e_v     | velocity - desired velocity (0), world frame    | m/s   |
| 6:15  | R       | rotation matrix R_{B/E}, row-major flattened    | -     |
| 15:18 | e_omega | body rates - desired rates (0), body frame      | rad/s |
| 18:22 | e_tilt  | tilt angles - desired tilts (0), tilt-rotor only | rad   |
"""

from __future__ import annotations

import numpy as np

from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.rotations import quat_to_matrix

E_P = slice(0, 3)
E_V = slice(3, 6)
ROTATION = slice(6, 15)
E_OMEGA = slice(15, 18)
E_TILT = slice(18, 22)
BASE_DIM = 18
TILT_DIM = 22


def observation_dim(has_tilt: bool) -> int:
    return TILT_DIM if has_tilt else BASE_DIM


def build_observation(position_m, velocity_mps, quaternion_wxyz, angular_velocity_rads,
                      tilt_rad, goal_m, out: np.ndarray | None = None) -> np.ndarray:
    """Observation(s) from state arrays; every argument may carry a leading batch dimension.

    `tilt_rad` of last dimension 0 gives the 18-D quadcopter observation, 4 the 22-D one.
    """
    position_m = np.asarray(position_m)
    has_tilt = np.shape(tilt_rad)[-1] == 4
    shape = position_m.shape[:-1] + (observation_dim(has_tilt),)
    if out is None:
        out = np.empty(shape)
    out[..., E_P] = position_m - goal_m
    out[..., E_V] = velocity_mps
    out[..., ROTATION] = quat_to_matrix(quaternion_wxyz).reshape(shape[:-1] + (9,))
    out[..., E_OMEGA] = angular_velocity_rads
    if has_tilt:
        out[..., E_TILT] = tilt_rad
    return out


def observe(state: VehicleState, setpoint: Setpoint) -> np.ndarray:
    """The policy's observation of one vehicle state relative to a setpoint."""
    obs = build_observation(state.position_m, state.velocity_mps - setpoint.velocity_mps,
                            state.quaternion_wxyz, state.angular_velocity_rads, state.tilt_rad,
                            setpoint.position_m)
    return obs
