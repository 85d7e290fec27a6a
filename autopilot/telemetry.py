"""Telemetry: the vehicle's status as the MAVLink messages ground tools read (pure encoders).

Each encoder takes the MAVLink encoder and a `VehicleStatus` snapshot and returns one
message; `STREAMS` names the default rate of each, `ON_REQUEST` what MAV_CMD_REQUEST_MESSAGE
may ask for. Frames are converted in `vectorpilot.frames` only. SYS_STATUS reports the
sensors the simulator provides as present, enabled and healthy, and the pre-arm bit as
healthy when arming would pass, which is what MAVSDK's `health_all_ok` and `is_armable`
read; the geofence bit is present and enabled while a fence is set, and healthy unless the
vehicle is outside it (MAVProxy says "fence breach" whenever that health bit is clear).
EXTENDED_SYS_STATE's landed state follows what the navigator does, as PX4 reports it from
its setpoint: on the ground, taking off, descending to land, or in the air.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.frames import GeodeticOrigin, enu_to_ned, euler_ned_frd, quat_enu_flu_to_ned_frd
from vectorpilot.messages import VehicleState
from autopilot.connect_messages import MSG_ID_CURRENT_MODE, MSG_ID_PROTOCOL_VERSION, AvailableModes, CurrentMode, ProtocolVersion
from vectorpilot.modes import FlightMode, base_mode, mode_label, standard_mode
from vectorpilot.small_vectors import norm

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
GEOFENCE = mavlink.MAV_SYS_STATUS_GEOFENCE
MAVLINK_VERSION = 200   # this autopilot sends MAVLink 2 only (PROTOCOL_VERSION's version, min and max)
FIRMWARE_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255   # 0.1.0, FIRMWARE_VERSION_TYPE_OFFICIAL
# no MISSION_FENCE / MISSION_RALLY (the geofence is GF_MAX_HOR_DIST / GF_MAX_VER_DIST, as PX4's parameter
# fence) and no FTP (autopilot.ftp): QGroundControl then skips those downloads instead of waiting
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


@dataclasses.dataclass
class VehicleStatus:
    """Everything telemetry reports, gathered by the flight core (`FlightCore.status`)."""

    state: VehicleState
    armed: bool
    mode: FlightMode
    landed: bool
    home_m: np.ndarray
    origin: GeodeticOrigin
    mission_seq: int
    mission_total: int
    mission_state: int
    armable: bool
    throttle: float            # mean rotor thrust / maximum, 0-1
    battery_v: float
    battery_a: float
    battery_remaining: float   # 0-1
    gps: tuple[float, float, float] | None = None  # (lat, lon, alt) reported, with the sensor noise; None = true position
    taking_off: bool = False          # climbing to the takeoff altitude (TAKEOFF, a mission's takeoff item)
    landing: bool = False             # descending to land (LAND, a return's descent, a mission's land item)
    fence_enabled: bool = False       # GF_MAX_HOR_DIST or GF_MAX_VER_DIST set
    fence_breached: bool = False      # outside the geofence now
    intended_mode: FlightMode | None = None   # the mode last asked for, unless a failsafe left it; None = unknown

    @property
    def time_boot_ms(self) -> int:
        return int(self.state.time_s * 1000)


def heartbeat(mav, s: VehicleStatus):
    status = mavlink.MAV_STATE_ACTIVE if s.armed else mavlink.MAV_STATE_STANDBY
    return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode(s.armed),
                                s.mode.custom_mode, status)


def sys_status(mav, s: VehicleStatus):
    fence = GEOFENCE if s.fence_enabled else 0
    healthy = SENSORS | (PREARM if s.armable else 0) | (0 if s.fence_breached else GEOFENCE)
    return mav.sys_status_encode(SENSORS | PREARM | fence, SENSORS | PREARM | fence, healthy, 200, int(s.battery_v * 1000),
                                 int(s.battery_a * 100), int(round(s.battery_remaining * 100)), 0, 0, 0, 0, 0, 0)


def system_time(mav, s: VehicleStatus):
    return mav.system_time_encode(int(time.time() * 1e6), s.time_boot_ms)


def attitude(mav, s: VehicleStatus):
    roll, pitch, yaw = euler_ned_frd(s.state.quaternion_wxyz)
    p, q, r = s.state.angular_velocity_rads * np.array([1.0, -1.0, -1.0])  # FLU -> FRD
    return mav.attitude_encode(s.time_boot_ms, roll, pitch, yaw, p, q, r)


def attitude_quaternion(mav, s: VehicleStatus):
    q = quat_enu_flu_to_ned_frd(s.state.quaternion_wxyz)
    p, qr, r = s.state.angular_velocity_rads * np.array([1.0, -1.0, -1.0])
    return mav.attitude_quaternion_encode(s.time_boot_ms, *q, p, qr, r, [1.0, 0.0, 0.0, 0.0])


def local_position_ned(mav, s: VehicleStatus):
    x, y, z = enu_to_ned(s.state.position_m)
    vx, vy, vz = enu_to_ned(s.state.velocity_mps)
    return mav.local_position_ned_encode(s.time_boot_ms, x, y, z, vx, vy, vz)


def _heading_cdeg(s: VehicleStatus) -> int:
    return int(round(math.degrees(euler_ned_frd(s.state.quaternion_wxyz)[2]) % 360 * 100)) % 36000


def _geodetic(s: VehicleStatus) -> tuple[float, float, float]:
    return s.gps if s.gps is not None else s.origin.to_geodetic(s.state.position_m)


def global_position_int(mav, s: VehicleStatus):
    lat, lon, alt = s.origin.to_geodetic(s.state.position_m)
    vx, vy, vz = enu_to_ned(s.state.velocity_mps)
    relative = s.state.position_m[2] - s.home_m[2]
    return mav.global_position_int_encode(s.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(alt * 1000),
                                          int(relative * 1000), int(vx * 100), int(vy * 100), int(vz * 100), _heading_cdeg(s))


def gps_raw_int(mav, s: VehicleStatus):
    lat, lon, alt = _geodetic(s)
    vn, ve, _ = enu_to_ned(s.state.velocity_mps)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000 if speed > 0.2 else 65535
    return mav.gps_raw_int_encode(int(s.state.time_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                  int(round(lon * 1e7)), int(alt * 1000), 80, 120, int(speed * 100), cog, 14)


def vfr_hud(mav, s: VehicleStatus):
    speed = norm(s.state.velocity_mps[:2])
    return mav.vfr_hud_encode(speed, speed, _heading_cdeg(s) // 100, int(round(s.throttle * 100)),
                              s.origin.altitude_m + s.state.position_m[2], s.state.velocity_mps[2])


def battery_status(mav, s: VehicleStatus):
    cells = [int(s.battery_v * 1000 / 4)] * 4 + [65535] * 6
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                     int(s.battery_a * 100), -1, -1, int(round(s.battery_remaining * 100)))


def home_position(mav, s: VehicleStatus):
    lat, lon, alt = s.origin.to_geodetic(s.home_m)
    x, y, z = enu_to_ned(s.home_m)
    return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(alt * 1000), x, y, z,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(s.state.time_s * 1e6))


def extended_sys_state(mav, s: VehicleStatus):
    if s.landed:
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND
    elif s.landing:
        landed = mavlink.MAV_LANDED_STATE_LANDING
    elif s.taking_off:
        landed = mavlink.MAV_LANDED_STATE_TAKEOFF
    else:
        landed = mavlink.MAV_LANDED_STATE_IN_AIR
    return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)


def encode_mission_current(mav, seq: int, total: int, state: int):
    """MISSION_CURRENT, the one encoding for the stream and for the event-driven sends."""
    return mav.mission_current_encode(seq, total, state, 0)


def mission_current(mav, s: VehicleStatus):
    return encode_mission_current(mav, s.mission_seq, s.mission_total, s.mission_state)


def current_mode(mav, s: VehicleStatus):
    intended = s.intended_mode.custom_mode if s.intended_mode is not None else 0
    return CurrentMode(standard_mode(s.mode), s.mode.custom_mode, intended)


MODES = tuple(FlightMode)   # AVAILABLE_MODES' index i (from 1) is MODES[i - 1]


def available_modes(mav, index: int):
    """AVAILABLE_MODES for mode `index`: every mode is user-selectable with DO_SET_MODE / SET_MODE."""
    mode = MODES[index - 1]
    return AvailableModes(len(MODES), index, standard_mode(mode), mode.custom_mode, 0, mode_label(mode).encode())


def protocol_version(mav, s: VehicleStatus | None):
    return ProtocolVersion(MAVLINK_VERSION, MAVLINK_VERSION, MAVLINK_VERSION)


def autopilot_version(mav, s: VehicleStatus):
    return mav.autopilot_version_encode(CAPABILITIES, FIRMWARE_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0, 0, 0x5650_0001, [0] * 18)


# message id -> (encoder, default interval in seconds of simulated time)
STREAMS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: (heartbeat, 1.0),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: (sys_status, 1.0),
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: (system_time, 1.0),
    mavlink.MAVLINK_MSG_ID_ATTITUDE: (attitude, 0.1),
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: (attitude_quaternion, 0.1),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (local_position_ned, 0.1),
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (global_position_int, 0.1),
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: (gps_raw_int, 0.2),
    mavlink.MAVLINK_MSG_ID_VFR_HUD: (vfr_hud, 0.25),
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: (battery_status, 1.0),
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: (home_position, 2.0),
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (extended_sys_state, 1.0),
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: (mission_current, 1.0),
}
# CURRENT_MODE goes out with each HEARTBEAT and on every change of mode (ground_service), not as a stream of
# STREAMS: that table holds the common dialect's messages only
ON_REQUEST = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version, MSG_ID_PROTOCOL_VERSION: protocol_version,
              MSG_ID_CURRENT_MODE: current_mode, **{k: v[0] for k, v in STREAMS.items()}}
WITHOUT_STATUS = (autopilot_version, protocol_version)   # answered before the simulator's first frame too
