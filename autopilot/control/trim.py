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

The heading shown also waits for the body to come level (`heading_shown`): a policy trained
to track its heading at any tilt yaws by differential tilt while it rights a thrown body, and
from 50-70 deg off level near the hover cube's face that loses the start. PX4's attitude
control gives yaw way to roll and pitch the same way (MC_YAW_WEIGHT).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.config import param
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.observation import into_heading_frame
from vectorpilot.rotations import tilt_cosine, yaw_error_rad, yaw_of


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
    yaw_level_power: float = param(4.0, lo=0.0, hi=16.0, ground="POL_YAW_LEVEL",
                                   doc="flight-task policy: the heading error shown is scaled by cos(tilt from level) to "
                                   "this power, so a tilted vehicle rights itself before it turns (0 = the whole error at any tilt)")


def heading_shown(quaternion_wxyz: np.ndarray, yaw_rad: float, level_power: float) -> float:
    """The setpoint heading a policy is shown: its own heading plus the error to `yaw_rad`
    scaled by cos(tilt)^`level_power` (none once the body is on its side or past it)."""
    if level_power <= 0.0:
        return yaw_rad
    weight = max(tilt_cosine(quaternion_wxyz), 0.0) ** level_power
    if weight >= 1.0:
        return yaw_rad
    own = yaw_of(quaternion_wxyz)
    return own + weight * math.remainder(yaw_rad - own, 2.0 * math.pi)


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
            return self._level_first(state, setpoint)
        c, n = math.cos(setpoint.yaw_rad), math.sin(setpoint.yaw_rad)
        goal = setpoint.position_m.tolist()
        dx, dy, dz = (p - g for p, g in zip(state.position_m.tolist(), goal))
        error = (*into_heading_frame(c, n, dx, dy), dz)
        yaw_error = yaw_error_rad(state.quaternion_wxyz, setpoint.yaw_rad)
        if math.sqrt(sum(e * e for e in error)) < s.zone_m and abs(yaw_error) < s.yaw_zone_rad:
            step, limit = s.gain_per_s * dt, s.limit_m
            self.offset_m = [min(limit, max(-limit, o + step * e)) for o, e in zip(self.offset_m, error)]
            yaw_limit = s.yaw_zone_rad
            self.yaw_offset_rad = min(yaw_limit, max(-yaw_limit, self.yaw_offset_rad + s.yaw_gain_per_s * dt * yaw_error))
        ox, oy, oz = self.offset_m
        shift = (c * ox - n * oy, n * ox + c * oy, oz)   # the offset back in the world frame
        yaw = heading_shown(state.quaternion_wxyz, setpoint.yaw_rad - self.yaw_offset_rad, s.yaw_level_power)
        return Setpoint(position_m=np.array([g - d for g, d in zip(goal, shift)]), yaw_rad=yaw,
                        velocity_mps=setpoint.velocity_mps, max_speed_mps=setpoint.max_speed_mps)

    def _level_first(self, state: VehicleState, setpoint: Setpoint) -> Setpoint:
        yaw = heading_shown(state.quaternion_wxyz, setpoint.yaw_rad, self.settings.yaw_level_power)
        return setpoint if yaw == setpoint.yaw_rad else dataclasses.replace(setpoint, yaw_rad=yaw)
