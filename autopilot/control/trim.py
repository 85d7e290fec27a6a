"""An integrator around a learned policy: it moves the setpoint the policy is shown against
the steady offset the network leaves, so network and trim together act as a PI controller.

A policy is a proportional controller: where its output balances the vehicle a few
centimetres off the goal (the flight-task quadcopter settles 12 cm high and 8 cm aside), it
stays there. The trim integrates the error it observes, in the setpoint's heading frame
(where a policy's offsets live), only near the setpoint (away from it the policy is
manoeuvring, not holding), clipped, and shows the policy a setpoint shifted by the result;
in equilibrium the vehicle sits on the true setpoint. It is slow (a time constant of
seconds) beside the policy's own loop, and pure: `update` takes the state and returns the
setpoint to show.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.config import param
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.observation import into_heading_frame
from vectorpilot.rotations import yaw_error_rad


@dataclasses.dataclass
class TrimSettings:
    gain_per_s: float = param(0.6, unit="1/s", lo=0.0, hi=5.0, ground="POL_TRIM_GAIN",
                              doc="flight-task policy: integral gain of the setpoint trim (0 = off)")
    limit_m: float = param(0.3, unit="m", lo=0.0, hi=1.0, ground="POL_TRIM_MAX", doc="flight-task policy: largest trim")
    zone_m: float = param(0.3, unit="m", lo=0.01, hi=2.0, ground="POL_TRIM_ZONE",
                          doc="flight-task policy: the trim integrates only within this distance of the setpoint")
    yaw_gain_per_s: float = param(0.2, unit="1/s", lo=0.0, hi=10.0, ground="POL_TRIM_YAW",
                                  doc="flight-task policy: integral gain of the heading trim (0 = off)")
    yaw_zone_rad: float = math.radians(15.0)   # ... and within this heading error


class SetpointTrim:
    """In Python floats: it runs every tick on 3-vectors, where numpy's cost per call dominates."""

    def __init__(self, settings: TrimSettings | None = None):
        self.settings = settings or TrimSettings()
        self.offset_m = [0.0, 0.0, 0.0]   # heading frame
        self.yaw_offset_rad = 0.0

    def reset(self) -> None:
        self.offset_m = [0.0, 0.0, 0.0]
        self.yaw_offset_rad = 0.0

    def update(self, state: VehicleState, setpoint: Setpoint, dt: float) -> Setpoint:
        s = self.settings
        if s.gain_per_s <= 0.0 and s.yaw_gain_per_s <= 0.0:
            return setpoint
        c, n = math.cos(setpoint.yaw_rad), math.sin(setpoint.yaw_rad)
        dx, dy, dz = (state.position_m - setpoint.position_m).tolist()
        error = (*into_heading_frame(c, n, dx, dy), dz)
        yaw_error = yaw_error_rad(state.quaternion_wxyz, setpoint.yaw_rad)
        if math.sqrt(sum(e * e for e in error)) < s.zone_m and abs(yaw_error) < s.yaw_zone_rad:
            step, limit = s.gain_per_s * dt, s.limit_m
            self.offset_m = [min(limit, max(-limit, o + step * e)) for o, e in zip(self.offset_m, error)]
            yaw_limit = s.yaw_zone_rad
            self.yaw_offset_rad = min(yaw_limit, max(-yaw_limit, self.yaw_offset_rad + s.yaw_gain_per_s * dt * yaw_error))
        ox, oy, oz = self.offset_m
        shift = np.array([c * ox - n * oy, n * ox + c * oy, oz])   # the offset back in the world frame
        return Setpoint(position_m=setpoint.position_m - shift, yaw_rad=setpoint.yaw_rad - self.yaw_offset_rad,
                        velocity_mps=setpoint.velocity_mps, max_speed_mps=setpoint.max_speed_mps)
