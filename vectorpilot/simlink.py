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
both ways, the link's round trip (`autopilot.link_delay`):
  TIMESYNC (111)               the autopilot's request: tc1 = 0, ts1 = its monotonic clock (ns);
                               the simulator's answer over the link its frames take: tc1 = its
                               clock, ts1 echoed (MAVLink's time synchronisation protocol)

Internal values are ENU/FLU (`vectorpilot.frames` converts at this boundary only). The packets
are packed and parsed by `vectorpilot.simlink_codec` (pymavlink's wire format, byte for byte,
without a message object per packet); decoded messages are tuples of fields in wire order.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot import simlink_codec as codec
from vectorpilot.frames import enu_to_ned, flu_to_frd, frd_to_flu, ned_to_enu, quat_enu_flu_to_ned_frd, quat_ned_frd_to_enu_flu
from vectorpilot.environment import pressure_altitude_m
from vectorpilot.messages import NO_TILT, ActuatorCommand, VehicleState
from vectorpilot.vehicle import VehicleParams

SIM_HOST = "127.0.0.1"
SIM_PORT = 4560
HIL_SENSOR_FIELDS = 0b1011_1111_1111  # acc, gyro, mag, abs pressure, pressure altitude updated
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
LOCKSTEP_FLAG = 1
# In lockstep each end polls this long for the other's answer (a few hundred microseconds away)
# before sleeping, which saves a wake-up per message; 0 where flights outnumber the cores. The
# tilt-rotor's autopilot answers about 320 us of CPU after its frame, past the 300 us this was,
# so the simulator's poll ran out before the answer came (README, Performance).
LOCKSTEP_SPIN_S = 0.001
_NAN21 = (float("nan"),) * 21
_ZEROS32 = (0.0,) * 32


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


def _signed_permutation(convert) -> tuple[list[int], list[float]]:
    """A `frames` vector conversion read off the basis vectors as (source component, sign) per
    component, so that all the vectors of a frame convert in one numpy operation with exactly
    `convert`'s results (multiplying by -1.0 is negating). It must be a signed permutation."""
    images = convert(np.eye(3))  # row i: where basis vector i goes
    source = np.abs(images).argmax(axis=0)
    sign = images[source, np.arange(3)]
    probe = np.array([0.5, -2.0, 3.25])
    if not np.array_equal(convert(probe), probe[source] * sign):
        raise RuntimeError(f"{convert.__name__} is no signed permutation of a vector's components")
    return source.tolist(), sign.tolist()


def _conversion(*segments) -> tuple[np.ndarray, np.ndarray]:
    """Where each value of a row of consecutive segments comes from, and its sign: a segment is a
    vector conversion from `frames` (3 values) or a count of values kept as they are."""
    source, sign = [], []
    for segment in segments:
        at = len(source)
        if isinstance(segment, int):
            source += range(at, at + segment)
            sign += [1.0] * segment
        else:
            components, signs = _signed_permutation(segment)
            source += [at + c for c in components]
            sign += signs
    return np.array(source), np.array(sign)


# specific force, angular rate, magnetic field (FLU -> FRD), position, velocity (ENU -> NED), body rates (FLU -> FRD)
_TO_WIRE = _conversion(flu_to_frd, flu_to_frd, flu_to_frd, enu_to_ned, enu_to_ned, flu_to_frd)
_ODOMETRY_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD)


def encode_sensor_frame(mav: mavlink.MAVLink, frame: SensorFrame) -> list[bytes]:
    """A frame's HIL_SENSOR, ODOMETRY and ACTUATOR_OUTPUT_STATUS packets (fields in wire order)."""
    s, t = frame.state, int(frame.time_usec)
    pressure = frame.pressure_hpa
    source, sign = _TO_WIRE
    wire = (np.concatenate((frame.specific_force_mps2, frame.angular_rate_rads, frame.magnetic_field_gauss, s.position_m,
                            s.velocity_mps, s.angular_velocity_rads))[source] * sign).tolist()
    sensor = codec.pack(mav, codec.HIL_SENSOR, t, *wire[0:9], pressure, 0.0,
                        pressure_altitude_m(pressure) if pressure > 0 else 0.0, 15.0, HIL_SENSOR_FIELDS, 0)
    motion = wire[9:12] + quat_enu_flu_to_ned_frd(s.quaternion_wxyz).tolist() + wire[12:18]
    odometry = codec.pack(mav, codec.ODOMETRY, t, *motion, *_NAN21, *_NAN21, *_ODOMETRY_FRAMES, 0,
                          mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)
    actuators = s.rotor_thrust_n.tolist() + s.tilt_rad.tolist()  # thrusts 0-3, tilts 4-7
    outputs = codec.pack(mav, codec.ACTUATOR_OUTPUT_STATUS, t, 0xFF if s.tilt_rad.size else 0b1111, *actuators,
                         *_ZEROS32[len(actuators):])
    return [sensor, odometry, outputs]


def encode_gps(mav: mavlink.MAVLink, time_usec: int, geodetic: tuple[float, float, float], velocity_enu_mps: np.ndarray,
               noise_m: float) -> bytes:
    lat, lon, alt = geodetic
    vn, ve, vd = enu_to_ned(velocity_enu_mps).tolist()
    accuracy_cm = max(int(noise_m * 100), 10)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000 if speed > 0.2 else 65535
    return codec.pack(mav, codec.HIL_GPS, int(time_usec), int(round(lat * 1e7)), int(round(lon * 1e7)),
                      int(round(alt * 1000)), accuracy_cm, accuracy_cm, int(speed * 100), int(vn * 100), int(ve * 100),
                      int(vd * 100), cog, 3, 12, 0, 0)


@dataclasses.dataclass(frozen=True)
class GpsFix:
    time_usec: int
    geodetic: tuple[float, float, float]   # latitude deg, longitude deg, altitude m above mean sea level
    velocity_mps: np.ndarray               # world ENU


_GPS_LAT, _GPS_LON, _GPS_ALT = (codec.HIL_GPS.at(name) for name in ("lat", "lon", "alt"))
_GPS_VELOCITY = codec.HIL_GPS.span("vn", "vd")


def decode_gps(fields: tuple) -> GpsFix:
    """HIL_GPS's fields (wire order, as `simlink_codec.decode_datagram` gives them) -> a fix."""
    velocity = ned_to_enu(np.array(fields[_GPS_VELOCITY], dtype=float) * 0.01)
    return GpsFix(int(fields[0]), (fields[_GPS_LAT] * 1e-7, fields[_GPS_LON] * 1e-7, fields[_GPS_ALT] * 1e-3), velocity)


_FRAME_MESSAGES = (codec.HIL_SENSOR.name, codec.ODOMETRY.name, codec.ACTUATOR_OUTPUT_STATUS.name)


class SensorFrameAssembler:
    """Collects the three messages of a frame; a frame is complete when all share one time."""

    def __init__(self, has_tilt: bool):
        self.has_tilt = has_tilt
        self._parts: dict[int, dict[str, tuple]] = {}

    def add(self, name: str, fields: tuple) -> SensorFrame | None:
        """One decoded message (its name and its fields in wire order, time_usec first); the frame
        it completes, or None. Messages of other kinds are not part of a frame."""
        if name not in _FRAME_MESSAGES:
            return None
        time_usec = int(fields[0])
        parts = self._parts.setdefault(time_usec, {})
        parts[name] = fields
        if len(parts) < 3:
            if len(self._parts) > 8:  # frames that never completed (a lost packet): forget the oldest
                del self._parts[min(self._parts)]
            return None
        del self._parts[time_usec]
        for older in [t for t in self._parts if t < time_usec]:
            del self._parts[older]
        return _frame(parts, self.has_tilt)


# one array per frame: ODOMETRY x .. yawspeed, the first 8 actuator outputs, HIL_SENSOR xacc .. abs_pressure
_ODOMETRY_MOTION = codec.ODOMETRY.span("x", "yawspeed")
_ACTUATOR_OUTPUTS = codec.ACTUATOR_OUTPUT_STATUS.index["actuator"]
_ACTUATORS_USED = slice(_ACTUATOR_OUTPUTS.start, _ACTUATOR_OUTPUTS.start + 8)
_SENSOR_USED = codec.HIL_SENSOR.span("xacc", "abs_pressure")
_POSITION, _QUATERNION, _VELOCITY, _RATES = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)
_ACTUATORS, _ACC, _GYRO, _MAG, _PRESSURE = slice(13, 21), slice(21, 24), slice(24, 27), slice(27, 30), 30
_FRAME_FIELDS = (("ODOMETRY position", _POSITION), ("ODOMETRY.q", _QUATERNION), ("ODOMETRY velocity", _VELOCITY),
                 ("ODOMETRY rates", _RATES), ("ACTUATOR_OUTPUT_STATUS.actuator", _ACTUATORS), ("HIL_SENSOR acc", _ACC),
                 ("HIL_SENSOR gyro", _GYRO), ("HIL_SENSOR mag", _MAG), ("HIL_SENSOR abs_pressure", slice(_PRESSURE, _PRESSURE + 1)))
# the frame's values back: vectors to ENU/FLU; the quaternion (kept here) converts on its own, actuators and pressure stay
_FROM_WIRE = _conversion(ned_to_enu, 4, ned_to_enu, frd_to_flu, 8, frd_to_flu, frd_to_flu, frd_to_flu, 1)


def _frame(parts: dict, has_tilt: bool) -> SensorFrame:
    odometry = parts["ODOMETRY"]
    # one array and one finiteness check for the whole frame (this runs at every tick; the check on
    # the decoded floats, before the array, costs a third of numpy's on it)
    raw = odometry[_ODOMETRY_MOTION] + parts["ACTUATOR_OUTPUT_STATUS"][_ACTUATORS_USED] + parts["HIL_SENSOR"][_SENSOR_USED]
    values = np.array(raw, dtype=np.float64)
    if not all(map(math.isfinite, raw)):
        bad = next(name for name, part in _FRAME_FIELDS if not np.isfinite(values[part]).all())
        raise SimLinkError(f"{bad} has non-finite values")
    quat = values[_QUATERNION]
    norm = math.sqrt(float(np.dot(quat, quat)))   # np.dot: `@`'s dot product, without matmul's dispatch
    if not 0.9 < norm < 1.1:
        raise SimLinkError(f"ODOMETRY.q is not a unit quaternion (norm {norm:.3f})")
    source, sign = _FROM_WIRE
    internal = values[source] * sign   # this frame's own array: its fields are views of it, each its own slice
    actuators = internal[_ACTUATORS]
    time_usec = int(odometry[0])
    state = VehicleState(
        time_s=time_usec * 1e-6,
        position_m=internal[_POSITION],
        velocity_mps=internal[_VELOCITY],
        quaternion_wxyz=quat_ned_frd_to_enu_flu(quat / norm),
        angular_velocity_rads=internal[_RATES],
        tilt_rad=actuators[4:8] if has_tilt else NO_TILT,
        rotor_thrust_n=actuators[0:4],
    )
    return SensorFrame(time_usec=time_usec, state=state, specific_force_mps2=internal[_ACC],
                       angular_rate_rads=internal[_GYRO], magnetic_field_gauss=internal[_MAG],
                       pressure_hpa=float(values[_PRESSURE]))


_NO_CONTROLS = (0.0,) * 16
_CONTROLS = codec.HIL_ACTUATOR_CONTROLS.index["controls"]
_CONTROLS_USED = slice(_CONTROLS.start, _CONTROLS.start + 8)
_MODE = codec.HIL_ACTUATOR_CONTROLS.at("mode")


def control_delay_periods(delay_s: float, period_s: float) -> int:
    """The whole periods a command answering a `delay_s`-old frame acts late: the simulator flies an
    answer from the step during which it arrives (`sitl.server`), so a 30 ms link at 100 Hz is 3.
    Training's delay, a trial's and the one the autopilot tells its policy are all this."""
    return max(0, math.floor(delay_s / period_s + 1e-9))


def periods_text(periods: int, unit: str = "period") -> str:
    return f"{periods} {unit}" if periods == 1 else f"{periods} {unit}s"


def encode_timesync_request(mav: mavlink.MAVLink, now_ns: int) -> bytes:
    return codec.pack_object(mav, mav.timesync_encode(0, now_ns))


def encode_timesync_answer(mav: mavlink.MAVLink, now_ns: int, request) -> bytes:
    return codec.pack_object(mav, mav.timesync_encode(now_ns, request.ts1))


def is_timesync_request(msg) -> bool:
    return msg.tc1 == 0


def timesync_round_trip_s(answer, arrival_s: float) -> float:
    """The round trip an answer to our request measured: it arrived at `arrival_s` (monotonic)."""
    return arrival_s - answer.ts1 * 1e-9


def encode_command(mav: mavlink.MAVLink, time_usec: int, command: ActuatorCommand, params: VehicleParams,
                   armed: bool, lockstep: bool = True) -> bytes:
    """Physical commands -> normalised HIL_ACTUATOR_CONTROLS answering frame `time_usec`."""
    controls = _NO_CONTROLS
    if armed:  # clipped as np.clip clips, in floats: a command is a handful of numbers
        thrust_max, rate_max = params.thrust_max_n, params.tilt_rate_max_rads
        used = [min(max(v / thrust_max, 0.0), 1.0) for v in command.thrust_n.tolist()]
        if params.has_tilt:
            used += [min(max(v / rate_max, -1.0), 1.0) for v in command.tilt_rate_rads.tolist()]
        controls = (*used, *_NO_CONTROLS[len(used):])
    return codec.pack(mav, codec.HIL_ACTUATOR_CONTROLS, int(time_usec), LOCKSTEP_FLAG if lockstep else 0, *controls,
                      ARMED if armed else 0)


def decode_command(fields: tuple, params: VehicleParams) -> tuple[int, ActuatorCommand, bool]:
    """HIL_ACTUATOR_CONTROLS's fields (wire order) -> (answered time_usec, physical command, armed).
    Disarmed means motors off."""
    controls = fields[_CONTROLS_USED]
    if not all(map(math.isfinite, controls)):
        raise SimLinkError("HIL_ACTUATOR_CONTROLS.controls has non-finite values")
    armed = bool(fields[_MODE] & ARMED)
    if armed:  # clipped as np.clip clips, in floats
        thrust_max, rate_max = params.thrust_max_n, params.tilt_rate_max_rads
        thrust = np.array([min(max(c, 0.0), 1.0) * thrust_max for c in controls[0:4]])
        tilt = np.array([min(max(c, -1.0), 1.0) * rate_max for c in controls[4:8]]) if params.has_tilt else NO_TILT
    else:
        thrust, tilt = np.zeros(4), (np.zeros(4) if params.has_tilt else NO_TILT)
    return int(fields[0]), ActuatorCommand(thrust_n=thrust, tilt_rate_rads=tilt), armed
