"""Cascaded PID: position -> velocity -> attitude -> body rates -> allocation (PX4's structure).

Position error gives a velocity setpoint (P, limited), velocity error an acceleration
(PI, limited), the acceleration plus gravity a thrust vector. The attitude that points
the body z axis along it (tilt first, yaw weighted down) gives a rate setpoint (P), and
the rate error a torque (PID on the nominal inertia, plus the gyroscopic term). The
mixer turns collective thrust and torque into rotor thrusts.

On the tilt-rotor the servos add what the body attitude cannot give at once: the
lateral part of the thrust vector in the body frame, and yaw torque by differential
tilt. Near hover that part is zero, so the tilts settle to zero (Fig. 5c of the paper);
from a thrown start it is large, so the rotors swing toward the needed force before the
body has turned.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from autopilot.control.allocation import Mixer, tilt_targets
from vectorpilot.config import load_yaml, param
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.rotations import cross, quat_conjugate, quat_multiply, quat_to_matrix
from vectorpilot.small_vectors import clip
from vectorpilot.vehicle import GRAVITY_MPS2, VehicleParams

GAINS_DIR = Path(__file__).resolve().parent.parent / "config"


@dataclasses.dataclass(frozen=True)
class PIDGains:
    """Gains and limits of the cascade; units say which loop each belongs to."""

    position_p: tuple[float, ...] = param((1.8, 1.8, 2.0), unit="1/s", lo=0.0, hi=50.0, length=3, doc="velocity setpoint per metre of error", ground="PID_POS_P", axes="XYZ")
    max_speed_xy_mps: float = param(3.0, unit="m/s", lo=0.1, hi=50.0, doc="horizontal speed limit", ground="PID_VXY_MAX")
    max_speed_z_mps: float = param(2.5, unit="m/s", lo=0.1, hi=50.0, doc="vertical speed limit", ground="PID_VZ_MAX")
    velocity_p: tuple[float, ...] = param((4.0, 4.0, 6.0), unit="1/s", lo=0.0, hi=100.0, length=3, doc="acceleration per m/s of velocity error", ground="PID_VEL_P", axes="XYZ")
    velocity_i: tuple[float, ...] = param((1.0, 1.0, 2.0), unit="1/s^2", lo=0.0, hi=100.0, length=3, doc="integral gain of the velocity loop", ground="PID_VEL_I", axes="XYZ")
    velocity_integral_limit_mps2: float = param(3.0, unit="m/s^2", lo=0.0, hi=50.0, doc="clamp on the velocity integral's acceleration")
    max_accel_xy_mps2: float = param(10.0, unit="m/s^2", lo=0.1, hi=100.0, doc="horizontal acceleration limit")
    max_accel_up_mps2: float = param(25.0, unit="m/s^2", lo=0.1, hi=100.0, doc="upward acceleration limit (the rotors give 4 g)")
    max_accel_down_mps2: float = param(8.0, unit="m/s^2", lo=0.1, hi=9.81, doc="downward acceleration limit, below 1 g")
    max_tilt_rad: float = param(0.9, unit="rad", lo=0.05, hi=1.5, doc="largest body tilt the position loop asks for", ground="PID_TILT_MAX")
    attitude_p: tuple[float, ...] = param((7.0, 7.0, 3.0), unit="1/s", lo=0.0, hi=100.0, length=3, doc="rate setpoint per radian of attitude error", ground="PID_ATT_P", axes="RPY")
    yaw_weight: float = param(0.4, lo=0.0, hi=1.0, doc="share of the yaw error corrected with the tilt (PX4's yaw weight)")
    max_rate_rads: tuple[float, ...] = param((12.0, 12.0, 4.0), unit="rad/s", lo=0.1, hi=100.0, length=3, doc="body-rate setpoint limits", ground="PID_RATE_MAX", axes="RPY")
    rate_p: tuple[float, ...] = param((14.0, 14.0, 8.0), unit="1/s", lo=0.0, hi=500.0, length=3, doc="angular acceleration per rad/s of rate error", ground="PID_RATE_P", axes="RPY")
    rate_i: tuple[float, ...] = param((5.0, 5.0, 3.0), unit="1/s^2", lo=0.0, hi=500.0, length=3, doc="integral gain of the rate loop", ground="PID_RATE_I", axes="RPY")
    rate_d: tuple[float, ...] = param((0.0, 0.0, 0.0), unit="-", lo=0.0, hi=10.0, length=3, doc="derivative gain on measured rate", ground="PID_RATE_D", axes="RPY")
    rate_integral_limit_rads2: float = param(20.0, unit="rad/s^2", lo=0.0, hi=1000.0, doc="clamp on the rate integral")
    tilt_p: float = param(12.0, unit="1/s", lo=0.0, hi=200.0, doc="tilt-rotor: tilt-rate command per radian of tilt error", ground="PID_SERVO_P")
    lateral_share: float = param(0.3, lo=0.0, hi=1.0, doc="tilt-rotor: share of the body-frame lateral force given by the tilts")
    yaw_tilt_share: float = param(0.5, lo=0.0, hi=1.0, doc="tilt-rotor: share of yaw torque given by differential tilt")


def load_gains(vehicle: str) -> PIDGains:
    """The bundled gains for 'quadcopter' or 'tiltrotor', or a YAML file by path."""
    path = GAINS_DIR / f"pid_{vehicle}.yaml" if vehicle in ("quadcopter", "tiltrotor") else Path(vehicle)
    return load_yaml(PIDGains, path)


_PER_AXIS = ("position_p", "velocity_p", "velocity_i", "attitude_p", "max_rate_rads", "rate_p", "rate_i", "rate_d")


class CascadedPID:
    """Position-holding cascaded PID for both airframes; integrators are its only state."""

    def __init__(self, params: VehicleParams, gains: PIDGains | None = None):
        self.params = params
        self.gains = gains or load_gains(params.kind)
        self.mixer = Mixer(params)
        self.inertia = np.asarray(params.inertia_kgm2)
        self.reset()

    @property
    def gains(self) -> PIDGains:
        return self._gains

    @gains.setter
    def gains(self, gains: PIDGains) -> None:
        """Take new gains (a ground tool's PARAM_SET), with the per-axis ones as arrays once,
        not on every update."""
        self._gains = gains
        self._axes = {name: np.asarray(getattr(gains, name), dtype=float) for name in _PER_AXIS}

    def degrade_motor(self, index: int, share: float) -> None:
        """Allocate around a motor that delivers only `share` of what it is commanded."""
        self.mixer.motor_share[index] = min(max(share, 0.05), 1.0)

    def reset(self) -> None:
        self._velocity_integral = np.zeros(3)
        self._rate_integral = np.zeros(3)
        self._last_rate: np.ndarray | None = None

    def update(self, state: VehicleState, setpoint: Setpoint, dt: float) -> ActuatorCommand:
        g, p = self.gains, self.params
        rot = quat_to_matrix(state.quaternion_wxyz)
        tilt = state.tilt_rad if p.has_tilt else np.zeros(4)
        accel = self._acceleration(state, setpoint, dt)
        force_world = p.mass_kg * (accel + np.array([0.0, 0.0, GRAVITY_MPS2]))
        force_world = _limit_tilt(force_world, g.max_tilt_rad)
        rate_sp = self._rate_setpoint(state.quaternion_wxyz, rot, force_world, setpoint.yaw_rad)
        torque = self._torque(state.angular_velocity_rads, rate_sp, dt)
        force_body = rot.T @ force_world
        thrust_z = max(float(force_body[2]), 0.0)
        if not p.has_tilt:
            return ActuatorCommand(thrust_n=self.mixer.allocate(thrust_z, torque, tilt))
        tilt_yaw = g.yaw_tilt_share * torque[2]
        thrust = self.mixer.allocate(thrust_z, torque, tilt)
        target = tilt_targets(p, g.lateral_share * force_body[:2], tilt_yaw, thrust * np.cos(tilt))
        rate = clip(g.tilt_p * (target - tilt), -p.tilt_rate_max_rads, p.tilt_rate_max_rads)
        return ActuatorCommand(thrust_n=thrust, tilt_rate_rads=rate)

    def _acceleration(self, state: VehicleState, setpoint: Setpoint, dt: float) -> np.ndarray:
        g = self.gains
        max_xy = setpoint.max_speed_mps if setpoint.max_speed_mps > 0 else g.max_speed_xy_mps
        axes = self._axes
        velocity_sp = axes["position_p"] * (setpoint.position_m - state.position_m) + setpoint.velocity_mps
        velocity_sp[:2] = _limit_norm(velocity_sp[:2], max_xy)
        velocity_sp[2] = clip(float(velocity_sp[2]), -g.max_speed_z_mps, g.max_speed_z_mps)
        error = velocity_sp - state.velocity_mps
        limit = g.velocity_integral_limit_mps2
        self._velocity_integral = clip(self._velocity_integral + axes["velocity_i"] * error * dt, -limit, limit)
        accel = axes["velocity_p"] * error + self._velocity_integral
        accel[:2] = _limit_norm(accel[:2], g.max_accel_xy_mps2)
        accel[2] = clip(float(accel[2]), -g.max_accel_down_mps2, g.max_accel_up_mps2)
        return accel

    def _rate_setpoint(self, quat: np.ndarray, rot: np.ndarray, force_world: np.ndarray, yaw_rad: float) -> np.ndarray:
        """PX4's attitude law: align the thrust axis first, then yaw with weight `yaw_weight`."""
        g = self.gains
        z_desired = force_world / np.linalg.norm(force_world)
        q_desired = _attitude_from_axis(z_desired, yaw_rad)
        z_now = rot[:, 2]
        q_reduced = quat_multiply(_shortest_arc(z_now, z_desired), quat)
        q_mix = quat_multiply(quat_conjugate(q_reduced), q_desired)
        yaw_error = 2.0 * math.atan2(q_mix[3], q_mix[0])
        yaw_error = (yaw_error + math.pi) % (2 * math.pi) - math.pi
        weighted = g.yaw_weight * yaw_error / 2.0
        q_target = quat_multiply(q_reduced, np.array([math.cos(weighted), 0.0, 0.0, math.sin(weighted)]))
        q_error = quat_multiply(quat_conjugate(quat), q_target)
        axis_error = 2.0 * np.sign(q_error[0] if q_error[0] != 0 else 1.0) * q_error[1:]
        rate_sp = self._axes["attitude_p"] * axis_error
        top = self._axes["max_rate_rads"]
        return clip(rate_sp, -top, top)

    def _torque(self, rate: np.ndarray, rate_sp: np.ndarray, dt: float) -> np.ndarray:
        g = self.gains
        error = rate_sp - rate
        limit = g.rate_integral_limit_rads2
        axes = self._axes
        self._rate_integral = clip(self._rate_integral + axes["rate_i"] * error * dt, -limit, limit)
        rate_change = np.zeros(3) if self._last_rate is None or dt <= 0 else (rate - self._last_rate) / dt
        self._last_rate = rate.copy()
        angular_accel = axes["rate_p"] * error + self._rate_integral - axes["rate_d"] * rate_change
        return self.inertia * angular_accel + cross(rate, self.inertia * rate)


def _limit_norm(v: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.hypot(v[0], v[1]))
    return v * (limit / norm) if norm > limit else v


def _limit_tilt(force: np.ndarray, max_tilt_rad: float) -> np.ndarray:
    """Keep the thrust vector within `max_tilt_rad` of vertical, and pointing up."""
    vertical = max(float(force[2]), 1e-3)
    horizontal = float(np.hypot(force[0], force[1]))
    max_horizontal = vertical * math.tan(max_tilt_rad)
    out = force.copy()
    out[2] = vertical
    if horizontal > max_horizontal:
        out[:2] *= max_horizontal / horizontal
    return out


def _attitude_from_axis(z_axis: np.ndarray, yaw_rad: float) -> np.ndarray:
    """The quaternion whose body z is `z_axis` and whose heading is `yaw_rad`."""
    x_course = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    y_axis = cross(z_axis, x_course)
    norm = np.linalg.norm(y_axis)
    y_axis = y_axis / norm if norm > 1e-6 else np.array([0.0, 1.0, 0.0])
    x_axis = cross(y_axis, z_axis)
    return _matrix_to_quat(np.column_stack([x_axis, y_axis, z_axis]))


def _matrix_to_quat(r: np.ndarray) -> np.ndarray:
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def _shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (world frame) taking unit vector a onto unit vector b."""
    axis_sin = cross(a, b)
    dot = float(a @ b)
    if dot < -0.999999:
        axis = cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + dot, *axis_sin])
    return q / np.linalg.norm(q)
