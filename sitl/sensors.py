"""The simulated sensors: IMU from MuJoCo's accelerometer and gyro, magnetometer and barometer
from the true attitude and altitude, each with optional white noise (seeded)."""

from __future__ import annotations

import dataclasses

import numpy as np

from vectorpilot.config import param
from vectorpilot.environment import EARTH_FIELD_ENU_GAUSS, pressure_hpa
from vectorpilot.rotations import quat_to_matrix

TYPICAL = {"accel_mps2": 0.05, "gyro_rads": 0.005, "mag_gauss": 0.003, "baro_hpa": 0.03, "gps_m": 0.3}


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white noise per sample; zero by default (the paper's perfect state)."""

    accel_mps2: float = param(0.0, unit="m/s^2", lo=0.0, hi=10.0, doc="accelerometer, per axis")
    gyro_rads: float = param(0.0, unit="rad/s", lo=0.0, hi=1.0, doc="gyro, per axis")
    mag_gauss: float = param(0.0, unit="G", lo=0.0, hi=1.0, doc="magnetometer, per axis")
    baro_hpa: float = param(0.0, unit="hPa", lo=0.0, hi=10.0, doc="barometer (0.03 hPa is about 0.25 m)")
    gps_m: float = param(0.0, unit="m", lo=0.0, hi=50.0, doc="GPS position, per axis")

    @classmethod
    def typical(cls) -> "SensorNoise":
        """Values of a hobby-grade MEMS IMU, magnetometer, barometer and GPS."""
        return cls(**TYPICAL)


@dataclasses.dataclass
class SensorReading:
    specific_force_mps2: np.ndarray   # body FLU
    angular_rate_rads: np.ndarray     # body FLU
    magnetic_field_gauss: np.ndarray  # body FLU
    pressure_hpa: float


class SensorModel:
    def __init__(self, noise: SensorNoise, rng: np.random.Generator, home_altitude_m: float):
        self.noise, self.rng, self.home_altitude_m = noise, rng, home_altitude_m

    def _noisy(self, value, std: float):
        return value + self.rng.normal(0.0, std, np.shape(value)) if std > 0 else value

    def read(self, specific_force_mps2, angular_rate_rads, quaternion_wxyz, position_m) -> SensorReading:
        n = self.noise
        field_body = quat_to_matrix(quaternion_wxyz).T @ EARTH_FIELD_ENU_GAUSS
        return SensorReading(self._noisy(np.asarray(specific_force_mps2, float), n.accel_mps2),
                             self._noisy(np.asarray(angular_rate_rads, float), n.gyro_rads),
                             self._noisy(field_body, n.mag_gauss),
                             float(self._noisy(pressure_hpa(self.home_altitude_m + float(position_m[2])), n.baro_hpa)))
