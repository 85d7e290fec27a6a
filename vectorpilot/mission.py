"""Mission items: the one definition the autopilot, the ground tool and the mission files share.

An item is what MISSION_ITEM_INT carries, with latitude and longitude in degrees (degE7 on
the wire) and altitude in metres. `check_item` says, as a MAV_MISSION_RESULT code and a
sentence, why the autopilot cannot fly an item; the mission protocol answers with that code
and the ground tool shows the sentence.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.config import param
from vectorpilot.frames import GeodeticOrigin

NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT              # p1 hold s, p2 acceptance radius m
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME        # p1 time s
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF                # z = altitude
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED        # p2 speed m/s (-1 = no change)
CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW            # p1 heading deg, p2 rate deg/s, p3 direction, p4 relative

COMMAND_NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME",
                 NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND", NAV_TAKEOFF: "NAV_TAKEOFF",
                 DO_CHANGE_SPEED: "DO_CHANGE_SPEED", CONDITION_YAW: "CONDITION_YAW"}
POSITIONAL = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
HEADING_ITEMS = {NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF}    # param4 is a yaw (NAV_LOITER_TIME's is its xtrack)

FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL                              # altitude above mean sea level
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT    # altitude above home
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_MISSION = mavlink.MAV_FRAME_MISSION                            # items without a position
RELATIVE_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_INT} | RELATIVE_FRAMES

MAX_ITEMS = 1000
MAX_DISTANCE_FROM_HOME_M = 2000.0
MAX_ALTITUDE_M = 120.0   # above home, the usual drone ceiling


@dataclasses.dataclass
class Fence:
    """The geofence around home (PX4's GF_MAX_HOR_DIST and GF_MAX_VER_DIST); 0 = off."""

    max_horizontal_m: float = param(0.0, unit="m", lo=0.0, hi=2000.0, ground="GF_MAX_HOR_DIST",
                                    doc="geofence radius around home (0 off)")
    max_altitude_m: float = param(0.0, unit="m", lo=0.0, hi=120.0, ground="GF_MAX_VER_DIST",
                                  doc="geofence ceiling above home (0 off)")


@dataclasses.dataclass(frozen=True)
class MissionItem:
    """One mission item: a MAVLink command with its seven parameters."""

    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    latitude_deg: float = 0.0   # x
    longitude_deg: float = 0.0  # y
    altitude_m: float = 0.0     # z
    autocontinue: bool = True

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, f"command {self.command}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "MissionItem":
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls)})


def check_item(item: MissionItem, home: GeodeticOrigin, fence: Fence | None = None) -> tuple[int, str] | None:
    """None if the item can be flown (inside `fence` if one is set), else (MAV_MISSION_RESULT, why)."""
    if item.command not in COMMAND_NAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED, f"{item.name} is not supported (supported: {', '.join(COMMAND_NAMES.values())})"
    if item.command == CONDITION_YAW:
        return _check_condition_yaw(item)
    values = (item.param1, item.param2, item.param3, item.param4, item.latitude_deg, item.longitude_deg, item.altitude_m)
    codes = (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID_PARAM2, mavlink.MAV_MISSION_INVALID_PARAM3,
             mavlink.MAV_MISSION_INVALID_PARAM4, mavlink.MAV_MISSION_INVALID_PARAM5_X,
             mavlink.MAV_MISSION_INVALID_PARAM6_Y, mavlink.MAV_MISSION_INVALID_PARAM7)
    positional = item.command in POSITIONAL
    for index, (value, code) in enumerate(zip(values, codes)):
        # NaN in param4 (yaw) means "keep the heading", as MAVLink allows; positions must be numbers
        if not math.isfinite(value) and not (index == 3 or (index >= 4 and not positional)):
            return code, f"{item.name}: param{index + 1} is {value}"
    if not positional:
        if item.command == DO_CHANGE_SPEED and not (item.param2 == -1 or 0 < item.param2 <= 20):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"DO_CHANGE_SPEED: speed {item.param2} m/s is not in (0, 20]"
        return None
    if item.frame not in GLOBAL_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"{item.name}: frame {item.frame} is not supported (use a global frame: 0, 3, 5 or 6)"
    if item.param1 < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM1, f"{item.name}: param1 (hold/loiter time) {item.param1} s is negative"
    if item.command == NAV_WAYPOINT and item.param2 < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM2, f"NAV_WAYPOINT: acceptance radius {item.param2} m is negative"
    if item.command in (NAV_TAKEOFF, NAV_LAND) and item.latitude_deg == 0 and item.longitude_deg == 0:
        return None  # 0, 0 = here (takeoff and land over the current position)
    if not -90 <= item.latitude_deg <= 90:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"{item.name}: latitude {item.latitude_deg} is not in [-90, 90]"
    if not -180 <= item.longitude_deg <= 180:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"{item.name}: longitude {item.longitude_deg} is not in [-180, 180]"
    height = relative_altitude_m(item, home)
    ceiling = fence.max_altitude_m if fence and fence.max_altitude_m > 0 else MAX_ALTITUDE_M
    if item.command != NAV_LAND and not 0 <= height <= ceiling:
        return mavlink.MAV_MISSION_INVALID_PARAM7, f"{item.name}: altitude {height:.1f} m above home is not in [0, {ceiling:g}]"
    distance = math.hypot(*home.to_local(item.latitude_deg, item.longitude_deg, home.altitude_m)[:2])
    radius = fence.max_horizontal_m if fence and fence.max_horizontal_m > 0 else MAX_DISTANCE_FROM_HOME_M
    if distance > radius:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"{item.name}: {distance:.0f} m from home, more than {radius:g} m"
    return None


def _check_condition_yaw(item: MissionItem) -> tuple[int, str] | None:
    angle, rate, direction, relative = item.param1, item.param2, item.param3, item.param4
    if not (math.isfinite(angle) and -360 <= angle <= 360):
        return mavlink.MAV_MISSION_INVALID_PARAM1, f"CONDITION_YAW: angle (param1) {angle} deg is not a number in [-360, 360]"
    if not (math.isfinite(rate) and rate >= 0):
        return mavlink.MAV_MISSION_INVALID_PARAM2, f"CONDITION_YAW: rate (param2) {rate} deg/s is not >= 0 (0: the default rate)"
    if direction not in (-1, 0, 1):
        return mavlink.MAV_MISSION_INVALID_PARAM3, (f"CONDITION_YAW: direction (param3) {direction} is not -1 (counter-clockwise), "
                                                    "0 (shortest) or 1 (clockwise)")
    if relative not in (0, 1):
        return mavlink.MAV_MISSION_INVALID_PARAM4, f"CONDITION_YAW: param4 {relative} is not 0 (absolute) or 1 (relative)"
    return None


def item_heading_deg(item: MissionItem) -> float | None:
    """The heading a positional item commands (its param4, MAVLink degrees), or None: NaN (the
    heading mode MPC_YAW_MODE decides), or an item whose param4 is not a yaw."""
    if item.command in HEADING_ITEMS and math.isfinite(item.param4):
        return float(item.param4)
    return None


def relative_altitude_m(item: MissionItem, home: GeodeticOrigin) -> float:
    """The item's altitude above home, whatever its frame."""
    return item.altitude_m if item.frame in RELATIVE_FRAMES else item.altitude_m - home.altitude_m


def local_position_m(item: MissionItem, home: GeodeticOrigin, here_m: np.ndarray) -> np.ndarray:
    """The item's position in the local ENU frame (latitude = longitude = 0 means over `here_m`)."""
    height = relative_altitude_m(item, home)
    if item.latitude_deg == 0 and item.longitude_deg == 0:
        return np.array([here_m[0], here_m[1], height])
    east, north, _ = home.to_local(item.latitude_deg, item.longitude_deg, home.altitude_m)
    return np.array([east, north, height])


def check_mission(items: list[MissionItem], home: GeodeticOrigin) -> tuple[int, int, str] | None:
    """None if every item can be flown, else (seq of the first bad item, MAV_MISSION_RESULT, why)."""
    if len(items) > MAX_ITEMS:
        return len(items) - 1, mavlink.MAV_MISSION_NO_SPACE, f"{len(items)} items, at most {MAX_ITEMS}"
    for seq, item in enumerate(items):
        problem = check_item(item, home)
        if problem is not None:
            return seq, problem[0], f"item {seq}: {problem[1]}"
    return None


def item_from_message(msg) -> MissionItem:
    """MISSION_ITEM_INT (degE7) or MISSION_ITEM (degrees) -> MissionItem."""
    scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
    return MissionItem(command=msg.command, frame=msg.frame, param1=msg.param1, param2=msg.param2, param3=msg.param3,
                       param4=msg.param4, latitude_deg=msg.x * scale, longitude_deg=msg.y * scale, altitude_m=msg.z,
                       autocontinue=bool(msg.autocontinue))


def item_message(mav, item: MissionItem, seq: int, current: int, target: tuple[int, int], as_int: bool = True):
    args = (target[0], target[1], seq, item.frame, item.command, int(seq == current), int(item.autocontinue),
            item.param1, item.param2, item.param3, item.param4)
    if as_int:
        return mav.mission_item_int_encode(*args, int(round(item.latitude_deg * 1e7)), int(round(item.longitude_deg * 1e7)),
                                           item.altitude_m, mavlink.MAV_MISSION_TYPE_MISSION)
    return mav.mission_item_encode(*args, item.latitude_deg, item.longitude_deg, item.altitude_m, mavlink.MAV_MISSION_TYPE_MISSION)
