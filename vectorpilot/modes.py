"""Flight modes and their MAVLink encoding: PX4's, so that MAVSDK, MAVProxy and QGroundControl agree.

The HEARTBEAT says `autopilot = MAV_AUTOPILOT_PX4` and `custom_mode = main << 16 | sub << 24`
(PX4's px4_custom_mode.h); DO_SET_MODE carries (base, main, sub) in params 1-3. pymavlink's
`mode_mapping()` then returns PX4's names, the ones MAVProxy's `mode` command takes.
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import common as mavlink

PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_SUB_AUTO_READY, PX4_SUB_AUTO_TAKEOFF, PX4_SUB_AUTO_LOITER = 1, 2, 3
PX4_SUB_AUTO_MISSION, PX4_SUB_AUTO_RTL, PX4_SUB_AUTO_LAND = 4, 5, 6


class FlightMode(enum.Enum):
    """The modes this autopilot flies, each with PX4's (main, sub) mode numbers."""

    POSCTL = (PX4_MAIN_POSCTL, 0)            # hold the current position (no sticks in SITL)
    HOLD = (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)
    MISSION = (PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION)
    TAKEOFF = (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF)
    LAND = (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
    RTL = (PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return main << 16 | sub << 24

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> "FlightMode | None":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return cls.from_px4(main, sub)

    @classmethod
    def from_px4(cls, main: int, sub: int) -> "FlightMode | None":
        for mode in cls:
            if mode.value == (main, sub) or (main == PX4_MAIN_POSCTL and mode is cls.POSCTL):
                return mode
        if main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_READY:
            return cls.HOLD
        return None


def base_mode(armed: bool) -> int:
    """HEARTBEAT.base_mode: custom modes on, position control (guided/auto), armed flag."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED \
        | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    return flags | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


# MAVLink's standard modes (MAV_STANDARD_MODE) and the names PX4 gives its modes in AVAILABLE_MODES,
# so that QGroundControl and MAVSDK list the modes this autopilot flies from what it announces.
STANDARD_MODES = {
    FlightMode.POSCTL: (mavlink.MAV_STANDARD_MODE_POSITION_HOLD, "Position"),
    FlightMode.HOLD: (mavlink.MAV_STANDARD_MODE_NON_STANDARD, "Hold"),
    FlightMode.MISSION: (mavlink.MAV_STANDARD_MODE_MISSION, "Mission"),
    FlightMode.TAKEOFF: (mavlink.MAV_STANDARD_MODE_TAKEOFF, "Takeoff"),
    FlightMode.LAND: (mavlink.MAV_STANDARD_MODE_LAND, "Land"),
    FlightMode.RTL: (mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY, "Return"),
}


def standard_mode(mode: FlightMode) -> int:
    return STANDARD_MODES[mode][0]


def mode_label(mode: FlightMode) -> str:
    return STANDARD_MODES[mode][1]


def from_standard_mode(standard: int) -> FlightMode | None:
    """The mode MAV_CMD_DO_SET_STANDARD_MODE asks for; None for NON_STANDARD or one this autopilot lacks."""
    if standard == mavlink.MAV_STANDARD_MODE_NON_STANDARD:
        return None
    return next((mode for mode, (number, _) in STANDARD_MODES.items() if number == standard), None)
