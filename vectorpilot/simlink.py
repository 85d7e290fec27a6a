"""The sim link: the one definition of what sitl and autopilot exchange (MAVLink 2 over UDP).

sitl -> autopilot, every physics frame, all stamped with the same simulation time:
  HIL_SENSOR (107)             IMU: specific force (m/s^2) and rates (rad/s), magnetic field (gauss),
                               body FRD; absolute pressure (hPa) and pressure altitude (m)
  ODOMETRY (331)               full state as floats: position and velocity in local NED,
                               attitude body FRD -> NED, body rates FRD (HIL_STATE's integer
                               fields lose precision; PX4 SITL does the same)
  ACTUATOR_OUTPUT_STATUS (375) rotor thrusts after the motor lag (N, 0-3) and tilt angles
                               (rad, 4-7): what the vehicle's actuators are really doing
  HIL_GPS (113)                10 Hz: position (degE7, mm above mean sea level) with the configured
                               noise, NED velocity (cm/s); the home point is frames.GeodeticOrigin()
autopilot -> sitl:
  HIL_ACTUATOR_CONTROLS (93)   controls 0-3 thrust / F_max in [0, 1], 4-7 tilt rate / rate_max in
                               [-1, 1]; time_usec echoes the sensor frame it answers (lockstep);
                               mode carries the armed flag, flags bit 0 the lockstep request

Internal values are ENU/FLU (`vectorpilot.frames` converts at this boundary only).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.frames import enu_to_ned, flu_to_frd, frd_to_flu, ned_to_enu, quat_enu_flu_to_ned_frd, quat_ned_frd_to_enu_flu
from vectorpilot.environment import pressure_altitude_m
from vectorpilot.messages import NO_TILT, ActuatorCommand, VehicleState
from vectorpilot.vehicle import VehicleParams

SIM_HOST = "127.0.0.1"
SIM_PORT = 4560
HIL_SENSOR_FIELDS = 0b1011_1111_1111  # acc, gyro, mag, abs pressure, pressure altitude updated
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
LOCKSTEP_FLAG = 1
_NAN21 = [float("nan")] * 21


class SimLinkError(ValueError):
    """A sim-link message that cannot be used (wrong type, non-finite or out-of-range values)."""


@dataclasses.dataclass
class SensorFrame:
    """One frame from the simulator: the time, the full state and the IMU."""

    time_usec: int
    state: VehicleState
    specific_force_mps2: np.ndarray   # (3,) body FLU, what an accelerometer reads
    angular_rate_rads: np.ndarray     # (3,) body FLU, what a gyro reads
    magnetic_field_gauss: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))  # (3,) body FLU
    pressure_hpa: float = 0.0


def new_mavlink(system_id: int, component_id: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder/decoder with no file attached (packets are sent by the caller)."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


def parse_datagram(mav: mavlink.MAVLink, data: bytes) -> list:
    """The messages of one UDP datagram. A datagram holds whole packets, so the parser starts
    afresh: the tail of a truncated or hostile datagram must not swallow the next one."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    return mav.parse_buffer(data) or []


def encode_sensor_frame(mav: mavlink.MAVLink, frame: SensorFrame) -> list[bytes]:
    s, t = frame.state, int(frame.time_usec)
    acc, gyro = flu_to_frd(frame.specific_force_mps2), flu_to_frd(frame.angular_rate_rads)
    mag = flu_to_frd(frame.magnetic_field_gauss)
    sensor = mav.hil_sensor_encode(t, *acc, *gyro, *mag, frame.pressure_hpa, 0.0, pressure_altitude_m(frame.pressure_hpa)
                                   if frame.pressure_hpa > 0 else 0.0, 15.0, HIL_SENSOR_FIELDS, 0)
    odometry = mav.odometry_encode(t, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                   *enu_to_ned(s.position_m), list(quat_enu_flu_to_ned_frd(s.quaternion_wxyz)),
                                   *enu_to_ned(s.velocity_mps), *flu_to_frd(s.angular_velocity_rads),
                                   _NAN21, _NAN21, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)
    actuators = [0.0] * 32
    actuators[0:4] = [float(v) for v in s.rotor_thrust_n]
    active = 0b1111
    if s.tilt_rad.size:
        actuators[4:8] = [float(v) for v in s.tilt_rad]
        active = 0xFF
    outputs = mav.actuator_output_status_encode(t, active, actuators)
    return [m.pack(mav) for m in (sensor, odometry, outputs)]


def encode_gps(mav: mavlink.MAVLink, time_usec: int, geodetic: tuple[float, float, float], velocity_enu_mps: np.ndarray,
               noise_m: float) -> bytes:
    lat, lon, alt = geodetic
    vn, ve, vd = (float(v) for v in enu_to_ned(velocity_enu_mps))
    accuracy_cm = max(int(noise_m * 100), 10)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000 if speed > 0.2 else 65535
    return mav.hil_gps_encode(int(time_usec), 3, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                              accuracy_cm, accuracy_cm, int(speed * 100), int(vn * 100), int(ve * 100), int(vd * 100), cog,
                              12).pack(mav)


@dataclasses.dataclass(frozen=True)
class GpsFix:
    time_usec: int
    geodetic: tuple[float, float, float]   # latitude deg, longitude deg, altitude m above mean sea level
    velocity_mps: np.ndarray               # world ENU


def decode_gps(msg) -> GpsFix:
    velocity = ned_to_enu(np.array([msg.vn, msg.ve, msg.vd], dtype=float) * 0.01)
    return GpsFix(int(msg.time_usec), (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3), velocity)


class SensorFrameAssembler:
    """Collects the three messages of a frame; a frame is complete when all share one time."""

    def __init__(self, has_tilt: bool):
        self.has_tilt = has_tilt
        self._parts: dict[int, dict[str, object]] = {}

    def add(self, msg) -> SensorFrame | None:
        kind = msg.get_type()
        if kind not in ("HIL_SENSOR", "ODOMETRY", "ACTUATOR_OUTPUT_STATUS"):
            return None
        parts = self._parts.setdefault(int(msg.time_usec), {})
        parts[kind] = msg
        if len(parts) < 3:
            if len(self._parts) > 8:  # frames that never completed (a lost packet): forget the oldest
                del self._parts[min(self._parts)]
            return None
        del self._parts[int(msg.time_usec)]
        for older in [t for t in self._parts if t < int(msg.time_usec)]:
            del self._parts[older]
        return _frame(parts, self.has_tilt)


def _finite(values, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise SimLinkError(f"{what} has non-finite values")
    return array


_FRAME_FIELDS = ("ODOMETRY position", "ODOMETRY velocity", "ODOMETRY rates", "ODOMETRY.q",
                 "ACTUATOR_OUTPUT_STATUS.actuator", "HIL_SENSOR acc", "HIL_SENSOR gyro", "HIL_SENSOR mag",
                 "HIL_SENSOR abs_pressure")
_FRAME_SLICES = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 13), slice(13, 21), slice(21, 24), slice(24, 27),
                 slice(27, 30), slice(30, 31))


def _frame(parts: dict, has_tilt: bool) -> SensorFrame:
    sensor, odo, outputs = parts["HIL_SENSOR"], parts["ODOMETRY"], parts["ACTUATOR_OUTPUT_STATUS"]
    # one array and one finiteness check for the whole frame (this runs at every tick)
    values = np.array((odo.x, odo.y, odo.z, odo.vx, odo.vy, odo.vz, odo.rollspeed, odo.pitchspeed, odo.yawspeed,
                       *odo.q, *outputs.actuator[:8], sensor.xacc, sensor.yacc, sensor.zacc,
                       sensor.xgyro, sensor.ygyro, sensor.zgyro, sensor.xmag, sensor.ymag, sensor.zmag,
                       sensor.abs_pressure), dtype=np.float64)
    if not np.isfinite(values).all():
        bad = next(name for name, part in zip(_FRAME_FIELDS, _FRAME_SLICES) if not np.isfinite(values[part]).all())
        raise SimLinkError(f"{bad} has non-finite values")
    quat = values[9:13]
    norm = math.sqrt(float(quat @ quat))
    if not 0.9 < norm < 1.1:
        raise SimLinkError(f"ODOMETRY.q is not a unit quaternion (norm {norm:.3f})")
    actuators = values[13:21]
    state = VehicleState(
        time_s=int(odo.time_usec) * 1e-6,
        position_m=ned_to_enu(values[0:3]),
        velocity_mps=ned_to_enu(values[3:6]),
        quaternion_wxyz=quat_ned_frd_to_enu_flu(quat / norm),
        angular_velocity_rads=frd_to_flu(values[6:9]),
        tilt_rad=actuators[4:8].copy() if has_tilt else NO_TILT,
        rotor_thrust_n=actuators[0:4].copy(),
    )
    return SensorFrame(time_usec=int(odo.time_usec), state=state, specific_force_mps2=frd_to_flu(values[21:24]),
                       angular_rate_rads=frd_to_flu(values[24:27]), magnetic_field_gauss=frd_to_flu(values[27:30]),
                       pressure_hpa=float(values[30]))


def encode_command(mav: mavlink.MAVLink, time_usec: int, command: ActuatorCommand, params: VehicleParams,
                   armed: bool, lockstep: bool = True) -> bytes:
    """Physical commands -> normalised HIL_ACTUATOR_CONTROLS answering frame `time_usec`."""
    controls = [0.0] * 16
    if armed:
        controls[0:4] = [float(v) for v in np.clip(command.thrust_n / params.thrust_max_n, 0.0, 1.0)]
        if params.has_tilt:
            controls[4:8] = [float(v) for v in np.clip(command.tilt_rate_rads / params.tilt_rate_max_rads, -1.0, 1.0)]
    mode = ARMED if armed else 0
    flags = LOCKSTEP_FLAG if lockstep else 0
    return mav.hil_actuator_controls_encode(int(time_usec), controls, mode, flags).pack(mav)


def decode_command(msg, params: VehicleParams) -> tuple[int, ActuatorCommand, bool]:
    """HIL_ACTUATOR_CONTROLS -> (answered time_usec, physical command, armed). Disarmed means motors off."""
    if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
        raise SimLinkError(f"expected HIL_ACTUATOR_CONTROLS, got {msg.get_type()}")
    controls = _finite(msg.controls[:8], "HIL_ACTUATOR_CONTROLS.controls")
    armed = bool(msg.mode & ARMED)
    thrust = np.clip(controls[0:4], 0.0, 1.0) * params.thrust_max_n if armed else np.zeros(4)
    tilt = (np.clip(controls[4:8], -1.0, 1.0) * params.tilt_rate_max_rads if armed else np.zeros(4)) \
        if params.has_tilt else NO_TILT
    return int(msg.time_usec), ActuatorCommand(thrust_n=thrust, tilt_rate_rads=tilt), armed
