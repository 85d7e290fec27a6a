"""Failsafes: what the autopilot does by itself when the ground link or the battery runs out.

PX4's parameters and defaults: COM_DL_LOSS_T (ground link lost after 10 s of silence) with
NAV_DLL_ACT (0 disabled, the default; 1 hold, 2 return, 3 land), and BAT_LOW_THR /
BAT_CRIT_THR (15% / 7% remaining) with COM_LOW_BAT_ACT (0 warn only, the default; 2 land at
critical; 3 return at low, land at critical); the geofence (GF_MAX_HOR_DIST, GF_MAX_VER_DIST
around home, 0 = off) with GF_ACTION (0 none, 1 warn, 2 hold, 3 return, 5 land; the same
fence refuses mission items beyond it at upload). Pure: the loop passes the clock and the
state and applies the mode it is given.
"""

from __future__ import annotations

import dataclasses
import math

from vectorpilot.config import param
from vectorpilot.mission import Fence
from vectorpilot.modes import FlightMode

LINK_ACTIONS = {1: FlightMode.HOLD, 2: FlightMode.RTL, 3: FlightMode.LAND}
FENCE_ACTIONS = {2: FlightMode.HOLD, 3: FlightMode.RTL, 5: FlightMode.LAND}


@dataclasses.dataclass
class FailsafeSettings:
    link_loss_timeout_s: float = param(10.0, unit="s", lo=1.0, hi=300.0, ground="COM_DL_LOSS_T",
                                       doc="ground link lost after this silence")
    link_loss_action: int = param(0, lo=0, hi=3, ground="NAV_DLL_ACT", doc="ground link loss: 0 none, 1 hold, 2 return, 3 land")
    battery_low: float = param(0.15, lo=0.0, hi=0.5, ground="BAT_LOW_THR", doc="low battery, fraction remaining")
    battery_critical: float = param(0.07, lo=0.0, hi=0.5, ground="BAT_CRIT_THR", doc="critical battery, fraction remaining")
    battery_action: int = param(0, lo=0, hi=3, ground="COM_LOW_BAT_ACT",
                                doc="battery: 0 warn, 2 land at critical, 3 return at low and land at critical")
    actuator_failure_action: int = param(0, lo=0, hi=3, ground="COM_ACT_FAIL_ACT",
                                         doc="an actuator that does not deliver but leaves a control margin: "
                                             "0 warn, 1 hold, 2 land, 3 return")
    fence: Fence = dataclasses.field(default_factory=Fence)
    fence_action: int = param(2, lo=0, hi=5, ground="GF_ACTION",
                              doc="geofence breach: 0 none, 1 warn, 2 hold, 3 return, 5 land (PX4's default: hold)")


@dataclasses.dataclass
class FailsafeEvent:
    message: str
    mode: FlightMode | None   # the mode to switch to, or None to warn only


class Failsafe:
    def __init__(self, settings: FailsafeSettings | None = None):
        self.settings = settings or FailsafeSettings()
        self._link_lost = False
        self._battery_level = 0   # 0 fine, 1 low, 2 critical (each reported once)
        self._outside_fence = False

    @property
    def outside_fence(self) -> bool:
        """Outside the geofence at the last check (SYS_STATUS reports it as the geofence's health)."""
        return self._outside_fence

    def check(self, now_s: float, last_ground_heard_s: float | None, flying: bool,
              battery_remaining: float, from_home_m=None) -> list[FailsafeEvent]:
        """`from_home_m`: the vehicle's position relative to home (ENU), for the geofence."""
        s, events = self.settings, []
        if from_home_m is not None:
            events += self._fence(from_home_m, flying)
        if last_ground_heard_s is not None:
            silent = now_s - last_ground_heard_s > s.link_loss_timeout_s
            if silent and not self._link_lost:
                self._link_lost = True
                action = LINK_ACTIONS.get(s.link_loss_action) if flying else None
                events.append(FailsafeEvent(f"ground link lost for {s.link_loss_timeout_s:g} s"
                                            + (f": {action.name}" if action else ""), action))
            elif not silent and self._link_lost:
                self._link_lost = False
                events.append(FailsafeEvent("ground link regained", None))
        level = 2 if battery_remaining <= s.battery_critical else 1 if battery_remaining <= s.battery_low else 0
        if level > self._battery_level:
            self._battery_level = level
            action = None
            if flying and level == 2 and s.battery_action in (2, 3):
                action = FlightMode.LAND
            elif flying and level == 1 and s.battery_action == 3:
                action = FlightMode.RTL
            word = "critical" if level == 2 else "low"
            events.append(FailsafeEvent(f"battery {word}: {battery_remaining:.0%} left"
                                        + (f": {action.name}" if action else ""), action))
        return events

    def _fence(self, from_home_m, flying: bool) -> list[FailsafeEvent]:
        fence = self.settings.fence
        horizontal = math.hypot(from_home_m[0], from_home_m[1])
        outside = (fence.max_horizontal_m > 0 and horizontal > fence.max_horizontal_m) or \
            (fence.max_altitude_m > 0 and from_home_m[2] > fence.max_altitude_m)
        if outside == self._outside_fence:
            return []
        self._outside_fence = outside
        if not outside:
            return [FailsafeEvent("back inside the geofence", None)]
        if self.settings.fence_action == 0:
            return []
        action = FENCE_ACTIONS.get(self.settings.fence_action) if flying else None
        return [FailsafeEvent(f"geofence breached ({horizontal:.1f} m out, {from_home_m[2]:.1f} m up)"
                              + (f": {action.name}" if action else ""), action)]
