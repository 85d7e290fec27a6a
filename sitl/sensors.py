"""The simulated sensors: IMU from MuJoCo's accelerometer and gyro, magnetometer and barometer
from the true attitude and altitude, each with optional white noise (seeded)."""

from __future__ import annotations

import dataclasses

import numpy as np

from vectorpilot.config import param
from vectorpilot.environment import EARTH_FIELD_ENU_GAUSS, pressure_hpa
from vectorpilot.rotations import quat_to_matrix

TYPICAL = {"accel_mps2": 0.05, "gyro_rads": 0.005, "mag_gauss": 0.003, "baro_hpa": 0.03, "gps_m": 0.3}
_VALUES = (3, 3, 3, 1)   # a reading's values: specific force, angular rate, magnetic field, pressure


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
    """The readings of the true state, with white noise drawn from `rng` in one call a reading:
    the accelerometer's, gyro's, magnetometer's and barometer's draws in that order, each only
    where its standard deviation is positive, the same stream as a draw per sensor."""

    def __init__(self, noise: SensorNoise, rng: np.random.Generator, home_altitude_m: float):
        self.noise, self.rng, self.home_altitude_m = noise, rng, home_altitude_m
        per_value = np.repeat([noise.accel_mps2, noise.gyro_rads, noise.mag_gauss, noise.baro_hpa], _VALUES)
        noisy = np.flatnonzero(per_value > 0)
        self._std = per_value[noisy]
        self._draws = len(noisy)
        # A run of values is noised through a slice, cheaper than an index array.
        contiguous = self._draws and noisy[-1] - noisy[0] == self._draws - 1
        self._noisy = slice(noisy[0], noisy[-1] + 1) if contiguous else noisy

    def read(self, specific_force_mps2, angular_rate_rads, quaternion_wxyz, position_m) -> SensorReading:
        values = np.empty(sum(_VALUES))
        values[0:3] = specific_force_mps2
        values[3:6] = angular_rate_rads
        values[6:9] = quat_to_matrix(quaternion_wxyz).T @ EARTH_FIELD_ENU_GAUSS
        values[9] = pressure_hpa(self.home_altitude_m + float(position_m[2]))
        if self._draws:
            # 0.0 + std * z: what Generator.normal(0.0, std) computes from the same draw z.
            values[self._noisy] += 0.0 + self._std * self.rng.standard_normal(self._draws)
        return SensorReading(values[0:3], values[3:6], values[6:9], float(values[9]))
