"""The simulated world of one vehicle: physics, faults and when they begin, a scripted gust,
the sensors and GPS, and the simulated clock. No sockets and no MAVLink: the server carries
its frames over the link, and re-simulation drives it from a log.

Every random stream is seeded from the one seed: the physics (faulty servos, random gusts)
from `seed`, GPS noise from `[seed, 1]`, the other sensors from `[seed, 3]` (`[seed, 2]`
is the server's link). A frame's sensor noise is drawn when the frame is read, a fix's
GPS noise when the fix is read, so the caller reads each once per step.
"""

from __future__ import annotations

import numpy as np

from sitl.faults import FaultConfig, ScriptedGust
from sitl.physics import VehicleBatch
from sitl.sensors import SensorModel, SensorNoise
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import ActuatorCommand
from vectorpilot.simlink import GpsFix, SensorFrame
from vectorpilot.vehicle import VehicleParams


class SimWorld:
    """One `VehicleBatch` vehicle stepped one control period at a time on the last command applied."""

    def __init__(self, params: VehicleParams, *, faults: FaultConfig = FaultConfig(), gust: ScriptedGust = ScriptedGust(),
                 noise: SensorNoise = SensorNoise(), seed: int = 0, control_period_s: float = 0.01,
                 gps_period_s: float = 0.1, start_position_m=(0.0, 0.0, 0.04)):
        self.params, self.seed, self.gust = params, seed, gust
        self.vehicle = VehicleBatch(params, 1, faults=faults, rngs=[np.random.default_rng(seed)])
        self._pending_faults = faults if faults.faults_from_s > 0 else None
        if self._pending_faults:
            self.vehicle.set_faults(0, faulty_servos=(), motor_thrust_scale=(1.0, 1.0, 1.0, 1.0))
        self.vehicle.reset(0, position_m=start_position_m, rotor_thrust_n=0.0)
        self.vehicle.forward()
        self._substeps = max(1, int(round(control_period_s / params.timestep_s)))
        self.period_usec = int(round(self._substeps * params.timestep_s * 1e6))
        self.time_usec = 0
        model, sensordata = self.vehicle.model, self.vehicle.sensordata[0]
        self._accel = sensordata[model.sensor("accelerometer").adr[0]:][:3]
        self._gyro = sensordata[model.sensor("gyro").adr[0]:][:3]
        self._thrust = np.zeros((1, 4))
        self._tilt_rate = np.zeros((1, 4)) if params.has_tilt else None
        self.origin = GeodeticOrigin()
        self.gps_noise_m = noise.gps_m
        self.gps_every = max(1, int(round(gps_period_s / (self.period_usec * 1e-6))))
        self._gps_rng = np.random.default_rng([seed, 1])
        self._sensors = SensorModel(noise, np.random.default_rng([seed, 3]), self.origin.altitude_m)

    def frame(self) -> SensorFrame:
        """The state and the sensor readings now (draws this frame's sensor noise)."""
        state = self.vehicle.state(0)
        state.time_s = self.time_usec * 1e-6
        reading = self._sensors.read(self._accel, self._gyro, state.quaternion_wxyz, state.position_m)
        return SensorFrame(time_usec=self.time_usec, state=state, specific_force_mps2=reading.specific_force_mps2,
                           angular_rate_rads=reading.angular_rate_rads, magnetic_field_gauss=reading.magnetic_field_gauss,
                           pressure_hpa=reading.pressure_hpa)

    def gps_fix(self, frame: SensorFrame) -> GpsFix | None:
        """The GPS fix that goes with `frame` when one is due this period (draws its noise), else None."""
        if (self.time_usec // self.period_usec) % self.gps_every:
            return None
        position = frame.state.position_m
        if self.gps_noise_m:
            position = position + self._gps_rng.normal(0.0, self.gps_noise_m, 3)
        return GpsFix(self.time_usec, self.origin.to_geodetic(position), frame.state.velocity_mps)

    def apply(self, command: ActuatorCommand) -> None:
        """Fly `command` from the next step on, until another is applied."""
        self._thrust[0] = command.thrust_n
        if self._tilt_rate is not None:
            self._tilt_rate[0] = command.tilt_rate_rads

    @property
    def motors_running(self) -> bool:
        """Whether the command flown asks any rotor for thrust."""
        return bool(self._thrust.any())

    def cut_motors(self) -> None:
        """Motors off and servos still, as when the autopilot is gone."""
        self._thrust[:] = 0.0
        if self._tilt_rate is not None:
            self._tilt_rate[:] = 0.0

    def step(self) -> None:
        """One control period on the applied command: the faults begin when their time comes,
        the gust pushes while it lasts, and the sensors are computed for the new state."""
        if self._pending_faults and self.time_usec * 1e-6 >= self._pending_faults.faults_from_s:
            f, self._pending_faults = self._pending_faults, None
            self.vehicle.set_faults(0, faulty_servos=f.faulty_servos, motor_thrust_scale=f.motor_thrust_scale)
        if self.gust.duration_s > 0:
            self.vehicle.push_n[0] = self.gust.force_at(self.time_usec * 1e-6)
        self.vehicle.step(self._thrust, self._tilt_rate, self._substeps, sense=True)
        self.time_usec += self.period_usec
