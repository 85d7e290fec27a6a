"""State estimators: the simulator's state (the paper's assumption), or the state from the sensors.

`SensorEstimator` is a complementary filter, the small cousin of PX4's EKF:
- attitude (Mahony): the gyro integrated, corrected toward the measured specific force and
  magnetic field. The specific-force reference is gravity plus the acceleration seen in the
  GPS velocity, so a multirotor's accelerometer (which reads thrust, not gravity) does not
  drag the attitude toward level while it accelerates; an integral term learns gyro bias;
- position and velocity: the accelerometer rotated into the world and integrated, pulled
  toward each GPS fix (position and velocity) and toward the barometric height every tick.
Rotor tilts and thrusts come from the actuators' own feedback (ACTUATOR_OUTPUT_STATUS).
Pure: frames in, `VehicleState` out; the gains are fixed time constants.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.environment import EARTH_FIELD_ENU_GAUSS, pressure_altitude_m
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import VehicleState
from vectorpilot.rotations import cross, quat_to_rows
from vectorpilot.simlink import GpsFix, SensorFrame
from vectorpilot.vehicle import GRAVITY_MPS2

ESTIMATORS = ("truth", "sensors")


@dataclasses.dataclass
class EstimatorGains:
    accel_correction: float = 0.2      # rad/s per unit of direction error (the gyro is good: trust it)
    mag_correction: float = 0.2
    gyro_bias_gain: float = 0.05       # 1/s^2
    gps_position_gain: float = 1.5     # 1/s
    gps_velocity_gain: float = 2.0     # 1/s
    baro_gain: float = 2.0             # 1/s
    reference_smoothing_s: float = 0.2  # low-pass of the GPS-velocity acceleration
    # Arming waits this long after the first GPS fix (three time constants of the position
    # correction): the first fix alone is 0.3 m off per axis with typical noise, and a vehicle
    # that took off on it drifted toward the truth all through its climb (PX4's EKF checks).
    settle_s: float = 2.0


def _triad(specific_force: np.ndarray, field: np.ndarray) -> np.ndarray:
    """Attitude quaternion (w, x, y, z) from body-frame up and magnetic vectors at rest."""
    up_b = specific_force / np.linalg.norm(specific_force)
    east_b = cross(field, up_b)
    east_b /= np.linalg.norm(east_b)
    north_b = cross(up_b, east_b)
    world_e = cross(EARTH_FIELD_ENU_GAUSS, np.array([0.0, 0.0, 1.0]))
    world_e /= np.linalg.norm(world_e)
    world_n = cross(np.array([0.0, 0.0, 1.0]), world_e)
    body = np.column_stack([east_b, north_b, up_b])
    world = np.column_stack([world_e, world_n, [0.0, 0.0, 1.0]])
    rot = world @ body.T  # body -> world
    w = math.sqrt(max(1e-12, 1.0 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2.0
    q = np.array([w, (rot[2, 1] - rot[1, 2]) / (4 * w), (rot[0, 2] - rot[2, 0]) / (4 * w), (rot[1, 0] - rot[0, 1]) / (4 * w)])
    return q / np.linalg.norm(q)


_FIELD_DIRECTION = tuple((EARTH_FIELD_ENU_GAUSS / np.linalg.norm(EARTH_FIELD_ENU_GAUSS)).tolist())


def _attitude_step(q: list[float], bias: list[float], force: list[float], rate: list[float], field: list[float],
                   reference_accel: list[float], g: EstimatorGains, dt: float) -> tuple[list[float], list[float]]:
    """One Mahony step of the attitude and gyro bias, in Python floats: on 3-vectors numpy's
    cost per operation was most of the estimator's 115 us a tick."""
    correction = [0.0, 0.0, 0.0]
    force_norm = math.hypot(*force)
    if force_norm > 1.0:
        reference = [reference_accel[0], reference_accel[1], reference_accel[2] + GRAVITY_MPS2]
        up = _rotate_back(q, [r / math.hypot(*reference) for r in reference])
        correction = [c + g.accel_correction * e for c, e in zip(correction, _cross([f / force_norm for f in force], up))]
    field_norm = math.hypot(*field)
    if field_norm > 0:
        north = _rotate_back(q, _FIELD_DIRECTION)
        correction = [c + g.mag_correction * e for c, e in zip(correction, _cross([f / field_norm for f in field], north))]
    bias = [b - g.gyro_bias_gain * c * dt for b, c in zip(bias, correction)]
    tx, ty, tz = ((r - b + c) * dt / 2 for r, b, c in zip(rate, bias, correction))
    w, x, y, z = q
    q = [w - x * tx - y * ty - z * tz, w * tx + x + y * tz - z * ty, w * ty - x * tz + y + z * tx, w * tz + x * ty - y * tx + z]
    length = math.hypot(*q)
    sign = -1.0 if q[0] < 0 else 1.0
    return [sign * c / length for c in q], bias


def _rotate(q: list[float], v: list[float]) -> list[float]:
    """R(q) v: a body vector in the world."""
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in quat_to_rows(*q)]


def _rotate_back(q: list[float], v) -> list[float]:
    """R(q)^T v: a world vector in the body."""
    r = quat_to_rows(*q)
    return [r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2] for i in range(3)]


def _cross(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


class SensorEstimator:
    def __init__(self, origin: GeodeticOrigin, gains: EstimatorGains | None = None):
        self.origin = origin
        self.gains = gains or EstimatorGains()
        self.q: np.ndarray | None = None
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.gyro_bias = np.zeros(3)
        self.reference_accel = np.zeros(3)
        self._last_fix: GpsFix | None = None
        self._settling = True
        self._first_fix_s: float | None = None   # when the first GPS fix set the position (None: none yet)
        self._time_s = 0.0

    @property
    def settled(self) -> bool:
        """Attitude aligned and position fused for `settle_s`: the estimate can be flown on."""
        return (not self._settling and self._first_fix_s is not None
                and self._time_s - self._first_fix_s >= self.gains.settle_s)

    def update(self, frame: SensorFrame, fix: GpsFix | None, dt: float) -> VehicleState:
        g = self.gains
        self._time_s = frame.state.time_s
        force, rate, field = frame.specific_force_mps2, frame.angular_rate_rads, frame.magnetic_field_gauss
        if self.q is None or self._settling:
            # at rest the accelerometer reads gravity: align with it and the magnetic field (TRIAD)
            at_rest = abs(np.linalg.norm(force) - GRAVITY_MPS2) < 0.1 * GRAVITY_MPS2 and np.linalg.norm(field) > 0
            self.q = _triad(force, field) if at_rest else np.array([1.0, 0.0, 0.0, 0.0])
            self._settling = not at_rest
        if fix is not None and (self._last_fix is None or fix.time_usec != self._last_fix.time_usec):
            self._gps(fix)
        q, bias = _attitude_step(self.q.tolist(), self.gyro_bias.tolist(), force.tolist(), rate.tolist(), field.tolist(),
                                 self.reference_accel.tolist(), g, dt)
        self.q, self.gyro_bias = np.array(q), np.array(bias)
        omega = rate - self.gyro_bias
        accel = _rotate(q, force.tolist())
        accel[2] -= GRAVITY_MPS2
        vx, vy, vz = (v + a * dt for v, a in zip(self.velocity.tolist(), accel))
        px, py, pz = (p + v * dt for p, v in zip(self.position.tolist(), (vx, vy, vz)))
        if frame.pressure_hpa > 0:
            height = pressure_altitude_m(frame.pressure_hpa) - self.origin.altitude_m
            if self._first_fix_s is None:
                pz = height
            pz += (1.0 - math.exp(-g.baro_gain * dt)) * (height - pz)
        self.velocity, self.position = np.array((vx, vy, vz)), np.array((px, py, pz))
        s = frame.state
        return VehicleState(frame.state.time_s, self.position.copy(), self.velocity.copy(), self.q.copy(), omega,
                            tilt_rad=s.tilt_rad, rotor_thrust_n=s.rotor_thrust_n)

    def _gps(self, fix: GpsFix) -> None:
        g = self.gains
        measured = self.origin.to_local(*fix.geodetic)
        if self._last_fix is None:
            self.position[:2] = measured[:2]
            self.velocity = fix.velocity_mps.copy()
            self._first_fix_s = self._time_s
        else:
            interval = max(1e-3, (fix.time_usec - self._last_fix.time_usec) * 1e-6)
            seen = (fix.velocity_mps - self._last_fix.velocity_mps) / interval
            blend = 1.0 - math.exp(-interval / g.reference_smoothing_s)
            self.reference_accel += blend * (seen - self.reference_accel)
            self.position[:2] += (1.0 - math.exp(-g.gps_position_gain * interval)) * (measured[:2] - self.position[:2])
            self.velocity += (1.0 - math.exp(-g.gps_velocity_gain * interval)) * (fix.velocity_mps - self.velocity)
        self._last_fix = fix
