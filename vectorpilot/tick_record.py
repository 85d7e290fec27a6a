"""The record of one control tick, as the autopilot logs it on /tick: one typed definition.

The log's schema is generated from these records (`vectorpilot.json_schema`), the autopilot's
flight core fills them, and replay reads the same keys. They are TypedDicts: plain dicts at
run time, as cheap to build and to serialise as a literal, checked by a type checker.
Vectors are in the internal frames (world ENU, body FLU). Measured values are float32, the
precision the sim link carries them in; commands keep float64, so that a re-simulation
encodes exactly what was sent.
"""

from __future__ import annotations

from typing import Annotated, Literal, TypedDict

import numpy as np

from vectorpilot.json_schema import field_meta


def _vector(length: int | None = None, doc: str = "", unit: str = "", nullable_items: bool = False) -> dict:
    return field_meta(doc=doc, unit=unit, length=length, nullable_items=nullable_items)


class StateRecord(TypedDict):
    """The simulator's state (the truth)."""

    position_m: Annotated[np.ndarray, _vector(3, "centre of mass, world frame", "m")]
    velocity_mps: Annotated[np.ndarray, _vector(3, "world frame", "m/s")]
    quaternion_wxyz: Annotated[np.ndarray, _vector(4, "body to world")]
    angular_velocity_rads: Annotated[np.ndarray, _vector(3, "body frame", "rad/s")]
    tilt_rad: Annotated[np.ndarray, _vector(None, "rotor tilts (tilt-rotor; empty otherwise)", "rad")]
    rotor_thrust_n: Annotated[np.ndarray, _vector(4, "after the motor lag; front, left, back, right", "N")]


class SensorRecord(TypedDict):
    """The sensor readings of the frame, and the last GPS fix."""

    specific_force_mps2: Annotated[np.ndarray, _vector(3, "accelerometer, body frame", "m/s^2")]
    angular_rate_rads: Annotated[np.ndarray, _vector(3, "gyroscope, body frame", "rad/s")]
    magnetic_field_gauss: Annotated[np.ndarray, _vector(3, "magnetometer, body frame", "gauss")]
    pressure_hpa: Annotated[float, field_meta(doc="barometer", unit="hPa")]
    gps: Annotated[list[float] | None, field_meta(doc="latitude deg, longitude deg, altitude m")]


class EstimateRecord(TypedDict):
    """What the sensor estimator believes."""

    position_m: Annotated[np.ndarray, _vector(3, "world frame", "m")]
    velocity_mps: Annotated[np.ndarray, _vector(3, "world frame", "m/s")]
    quaternion_wxyz: Annotated[np.ndarray, _vector(4, "body to world")]
    angular_velocity_rads: Annotated[np.ndarray, _vector(3, "body frame", "rad/s")]


class SetpointRecord(TypedDict):
    position_m: Annotated[np.ndarray, _vector(3, "the carrot, world frame", "m")]
    yaw_rad: float


class CommandRecord(TypedDict):
    """The actuator command sent (NaN written as null)."""

    thrust_n: Annotated[np.ndarray, _vector(None, "per rotor", "N", nullable_items=True)]
    tilt_rate_rads: Annotated[np.ndarray, _vector(None, "per tilt servo (tilt-rotor)", "rad/s", nullable_items=True)]


class MissionProgress(TypedDict):
    current: int
    total: int
    finished: bool
    reached: int


class TickRecord(TypedDict):
    """One control tick; vectors in the internal frames (world ENU, body FLU)."""

    time_s: Annotated[float, field_meta(doc="simulated time", unit="s")]
    time_usec: int
    state: StateRecord
    sensors: SensorRecord
    estimate: Annotated[EstimateRecord | Literal["state"],
                        field_meta(doc='"state" when the autopilot flies on the simulator\'s state')]
    setpoint: SetpointRecord | None
    observation: Annotated[np.ndarray | None, _vector(None, "the policy's input, when it flies")]
    action: Annotated[np.ndarray | None, _vector(None, "the policy's output, when it flies", nullable_items=True)]
    command: CommandRecord
    controller: Literal["policy", "pid", "idle"]
    reason: Annotated[str, field_meta(doc="why this controller flies")]
    armed: bool
    mode: str
    landed: bool
    mission: MissionProgress
