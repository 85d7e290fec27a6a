"""The record of one control tick, as the autopilot logs it on /tick: one typed definition.

The log's schema is generated from these classes (`vectorpilot.json_schema`), the autopilot's
flight core fills them, and replay reads the same field names. Vectors are in the internal
frames (world ENU, body FLU). Measured values are float32, the precision the sim link carries
them in; commands keep float64, so that a re-simulation encodes exactly what was sent.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from vectorpilot.json_schema import field_meta

_slots = dataclasses.dataclass(slots=True)


def _vector(length: int | None = None, doc: str = "", unit: str = "", nullable_items: bool = False):
    return dataclasses.field(metadata=field_meta(doc=doc, unit=unit, length=length, nullable_items=nullable_items))


@_slots
class StateRecord:
    """The simulator's state (the truth)."""

    position_m: np.ndarray = _vector(3, "centre of mass, world frame", "m")
    velocity_mps: np.ndarray = _vector(3, "world frame", "m/s")
    quaternion_wxyz: np.ndarray = _vector(4, "body to world")
    angular_velocity_rads: np.ndarray = _vector(3, "body frame", "rad/s")
    tilt_rad: np.ndarray = _vector(None, "rotor tilts (tilt-rotor; empty otherwise)", "rad")
    rotor_thrust_n: np.ndarray = _vector(4, "after the motor lag; front, left, back, right", "N")


@_slots
class SensorRecord:
    """The sensor readings of the frame, and the last GPS fix."""

    specific_force_mps2: np.ndarray = _vector(3, "accelerometer, body frame", "m/s^2")
    angular_rate_rads: np.ndarray = _vector(3, "gyroscope, body frame", "rad/s")
    magnetic_field_gauss: np.ndarray = _vector(3, "magnetometer, body frame", "gauss")
    pressure_hpa: float = dataclasses.field(metadata=field_meta(doc="barometer", unit="hPa"))
    gps: list[float] | None = dataclasses.field(metadata=field_meta(doc="latitude deg, longitude deg, altitude m"))


@_slots
class EstimateRecord:
    """What the sensor estimator believes."""

    position_m: np.ndarray = _vector(3, "world frame", "m")
    velocity_mps: np.ndarray = _vector(3, "world frame", "m/s")
    quaternion_wxyz: np.ndarray = _vector(4, "body to world")
    angular_velocity_rads: np.ndarray = _vector(3, "body frame", "rad/s")


@_slots
class SetpointRecord:
    position_m: np.ndarray = _vector(3, "the carrot, world frame", "m")
    yaw_rad: float = 0.0


@_slots
class CommandRecord:
    """The actuator command sent (NaN written as null)."""

    thrust_n: np.ndarray = _vector(None, "per rotor", "N", nullable_items=True)
    tilt_rate_rads: np.ndarray = _vector(None, "per tilt servo (tilt-rotor)", "rad/s", nullable_items=True)


@_slots
class MissionProgress:
    current: int
    total: int
    finished: bool
    reached: int


@_slots
class TickRecord:
    """One control tick; vectors in the internal frames (world ENU, body FLU)."""

    time_s: float = dataclasses.field(metadata=field_meta(doc="simulated time", unit="s"))
    time_usec: int
    state: StateRecord
    sensors: SensorRecord
    estimate: EstimateRecord | Literal["state"] = dataclasses.field(
        metadata=field_meta(doc='"state" when the autopilot flies on the simulator\'s state'))
    setpoint: SetpointRecord | None
    observation: np.ndarray | None = _vector(None, "the policy's input, when it flies")
    action: np.ndarray | None = _vector(None, "the policy's output, when it flies", nullable_items=True)
    command: CommandRecord
    controller: Literal["policy", "pid", "idle"]
    reason: str = dataclasses.field(metadata=field_meta(doc="why this controller flies"))
    armed: bool
    mode: str
    landed: bool
    mission: MissionProgress
