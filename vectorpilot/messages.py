"""The typed messages that flow between estimator, controllers, simulator and log.

One definition each, imported everywhere (PX4's msg/*.msg are the model): time first,
units and frames in every field name. Frames are the internal convention of
`vectorpilot.rotations` (world x forward, z up; body x forward, z up).
"""

from __future__ import annotations

import dataclasses

import numpy as np

NO_TILT = np.zeros(0)


@dataclasses.dataclass
class VehicleState:
    """The vehicle's full state, as the simulator knows it or the estimator believes it."""

    time_s: float
    position_m: np.ndarray            # (3,) world frame, centre of mass
    velocity_mps: np.ndarray          # (3,) world frame
    quaternion_wxyz: np.ndarray       # (4,) body to world
    angular_velocity_rads: np.ndarray  # (3,) body frame (p, q, r)
    tilt_rad: np.ndarray = dataclasses.field(default_factory=lambda: NO_TILT)  # (4,) tilt-rotor only
    rotor_thrust_n: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4))  # (4,) after the motor lag


@dataclasses.dataclass
class Setpoint:
    """Where the controller should take the vehicle: hover at a position with a heading."""

    position_m: np.ndarray                     # (3,) world frame
    yaw_rad: float = 0.0
    velocity_mps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))  # (3,) feed-forward
    max_speed_mps: float = 0.0                 # 0 = the controller's default


@dataclasses.dataclass
class ActuatorCommand:
    """Physical actuator commands: rotor thrusts and (tilt-rotor) tilt rates."""

    thrust_n: np.ndarray                  # (4,) rotor order front, left, back, right
    tilt_rate_rads: np.ndarray = dataclasses.field(default_factory=lambda: NO_TILT)  # (4,) or (0,)
