"""The one place where the internal frames meet MAVLink's.

Inside: world ENU (x east, y north, z up; MuJoCo's world) and body FLU (x forward, y left,
z up). MAVLink: local NED (x north, y east, z down) and body FRD (x forward, y right,
z down); global positions as latitude, longitude (degrees) and altitude (m, above mean sea
level) around a home point. Everything that crosses the MAVLink boundary goes through
these functions; nothing else converts frames.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.rotations import matrix_to_euler, quat_multiply, quat_to_matrix, quat_to_rows, rows_to_euler

# NED <- ENU is a half turn about (1, 1, 0)/sqrt(2); FLU <- FRD a half turn about x.
_Q_NED_ENU = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])
EARTH_RADIUS_M = 6_378_137.0


_SQRT_HALF = math.sqrt(0.5)


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector(s) ENU -> NED (the map is its own inverse)."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:  # the autopilot's case: one vector per call, where np.stack costs more than the math
        return np.array((v[1], v[0], -v[2]))
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


ned_to_enu = enu_to_ned


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector(s) FLU -> FRD (its own inverse too)."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        return np.array((v[0], -v[1], -v[2]))
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


frd_to_flu = flu_to_frd


def quat_enu_flu_to_ned_frd(q: np.ndarray) -> np.ndarray:
    """Attitude body(FLU)->world(ENU) as the MAVLink attitude body(FRD)->world(NED), (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:  # q_NED_ENU * q * q_FLU_FRD written out
        w, x, y, z = q.tolist()
        sign = _SQRT_HALF if w + z > 0 else -_SQRT_HALF
        return np.array((sign * (w + z), sign * (x + y), sign * (x - y), sign * (w - z)))
    out = quat_multiply(quat_multiply(_Q_NED_ENU, q), _Q_FLU_FRD)
    return out * np.where(out[..., :1] < 0, -1.0, 1.0)


def quat_ned_frd_to_enu_flu(q: np.ndarray) -> np.ndarray:
    """The inverse of `quat_enu_flu_to_ned_frd` (both fixed rotations are half turns)."""
    return quat_enu_flu_to_ned_frd(q)


@dataclasses.dataclass(frozen=True)
class GeodeticOrigin:
    """Home point of the local frame; positions within a few km use a local tangent plane."""

    latitude_deg: float = 47.397742  # PX4 SITL's default home, Zurich
    longitude_deg: float = 8.545594
    altitude_m: float = 488.0

    def to_geodetic(self, position_enu_m: np.ndarray) -> tuple[float, float, float]:
        east, north, up = (float(x) for x in position_enu_m)
        lat = self.latitude_deg + math.degrees(north / EARTH_RADIUS_M)
        lon = self.longitude_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(self.latitude_deg))))
        return lat, lon, self.altitude_m + up

    def to_local(self, latitude_deg: float, longitude_deg: float, altitude_m: float) -> np.ndarray:
        north = math.radians(latitude_deg - self.latitude_deg) * EARTH_RADIUS_M
        east = math.radians(longitude_deg - self.longitude_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.latitude_deg))
        return np.array([east, north, altitude_m - self.altitude_m])


def euler_ned_frd(q_enu_flu: np.ndarray) -> np.ndarray:
    """Internal attitude -> MAVLink's roll, pitch, yaw (rad; yaw 0 = north, clockwise positive)."""
    q_ned_frd = quat_enu_flu_to_ned_frd(q_enu_flu)
    if q_ned_frd.ndim == 1:
        return np.array(rows_to_euler(*quat_to_rows(*q_ned_frd.tolist())))
    return matrix_to_euler(quat_to_matrix(q_ned_frd))


def yaw_from_heading_deg(heading_deg: float) -> float:
    """A MAVLink heading (degrees, 0 = north, clockwise; mission param4, CONDITION_YAW) as the
    internal yaw (rad about z up, 0 = east, counter-clockwise), in [-pi, pi]."""
    return math.remainder(math.pi / 2 - math.radians(heading_deg), 2 * math.pi)


def heading_deg_from_yaw(yaw_rad: float) -> float:
    """The inverse of `yaw_from_heading_deg`: internal yaw -> MAVLink heading in [0, 360)."""
    return math.degrees(math.pi / 2 - yaw_rad) % 360.0
