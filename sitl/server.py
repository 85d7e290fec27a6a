"""The simulator process: one vehicle, stepped in lockstep with the autopilot over UDP.

Lockstep (the default): the simulator sends the frame for time t and steps one control
period only when the HIL_ACTUATOR_CONTROLS answering t arrives, so a seeded run is
deterministic and runs as fast as both processes allow. Until the first answer it
resends frame 0 every 0.1 s (PX4's "freewheel" start); afterwards it resends the
current frame when no answer came within `resend_s`, for a lost packet. Answers for
older frames (stale or duplicated) are dropped and counted.

Real time (`lockstep=False`): frames go out on the wall clock scaled by `speed`, and the
vehicle keeps flying on the last command when a packet is late.
"""

from __future__ import annotations

import dataclasses
import socket
import time

import mujoco
import numpy as np

from sitl.faults import FaultConfig
from sitl.physics import VehicleBatch
from vectorpilot.simlink import SIM_HOST, SIM_PORT, SensorFrame, SimLinkError, decode_command, encode_sensor_frame, new_mavlink
from vectorpilot.vehicle import VehicleParams

SIM_SYSTEM_ID = 1
SIM_COMPONENT_ID = 154  # MAV_COMP_ID_SIMULATOR... is not defined in common; 154 is unused there


@dataclasses.dataclass
class LinkCounters:
    frames_sent: int = 0
    commands_applied: int = 0
    stale_dropped: int = 0
    malformed: int = 0
    resends: int = 0


class SimServer:
    """The UDP end of the sim link around one `VehicleBatch` vehicle."""

    def __init__(self, params: VehicleParams, *, faults: FaultConfig = FaultConfig(), seed: int = 0,
                 host: str = SIM_HOST, port: int = SIM_PORT, lockstep: bool = True, speed: float = 1.0,
                 control_period_s: float = 0.01, resend_s: float = 0.5, start_position_m=(0.0, 0.0, 0.04)):
        self.params = params
        self.vehicle = VehicleBatch(params, 1, faults=faults, rngs=[np.random.default_rng(seed)])
        self.vehicle.reset(0, position_m=start_position_m, rotor_thrust_n=0.0)
        self.model, self.data = self.vehicle.model, self.vehicle.datas[0]
        mujoco.mj_forward(self.model, self.data)
        self.substeps = max(1, int(round(control_period_s / params.timestep_s)))
        self.period_usec = int(round(self.substeps * params.timestep_s * 1e6))
        self.lockstep, self.speed, self.resend_s = lockstep, speed, resend_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.address = self.sock.getsockname()
        self.mav = new_mavlink(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
        self.rx = new_mavlink(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
        self.peer = None
        self.time_usec = 0
        self.counters = LinkCounters()
        self._accel = self.model.sensor("accelerometer").adr[0]
        self._gyro = self.model.sensor("gyro").adr[0]
        self._thrust = np.zeros((1, 4))
        self._tilt_rate = np.zeros((1, 4)) if params.has_tilt else None

    def frame(self) -> SensorFrame:
        d = self.data
        state = self.vehicle.state(0)
        state.time_s = self.time_usec * 1e-6
        return SensorFrame(time_usec=self.time_usec, state=state,
                           specific_force_mps2=d.sensordata[self._accel:self._accel + 3].copy(),
                           angular_rate_rads=d.sensordata[self._gyro:self._gyro + 3].copy())

    def _send_frame(self) -> None:
        if self.peer is None:
            return
        # the frame's three messages in one datagram: one send, one wake-up of the autopilot
        self.sock.sendto(b"".join(encode_sensor_frame(self.mav, self.frame())), self.peer)
        self.counters.frames_sent += 1

    def _step(self) -> None:
        self.vehicle.step(self._thrust, self._tilt_rate, self.substeps)
        mujoco.mj_forward(self.model, self.data)  # sensors of the new state
        self.time_usec += self.period_usec

    def _receive(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for the command answering the current frame; apply it if it comes."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.sock.settimeout(remaining)
            try:
                data, sender = self.sock.recvfrom(65535)
            except (socket.timeout, BlockingIOError):
                return False
            if self.peer is None:
                self.peer = sender
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    self.counters.malformed += 1
                    continue
                if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
                    continue
                try:
                    answered, command, _armed = decode_command(msg, self.params)
                except SimLinkError:
                    self.counters.malformed += 1
                    continue
                if answered != self.time_usec:
                    self.counters.stale_dropped += 1
                    continue
                self._thrust[0] = command.thrust_n
                if self._tilt_rate is not None:
                    self._tilt_rate[0] = command.tilt_rate_rads
                self.counters.commands_applied += 1
                return True

    def run(self, duration_s: float) -> LinkCounters:
        """Serve until `duration_s` of simulated time has passed."""
        end_usec = int(duration_s * 1e6)
        while self.peer is None:
            self._receive(0.1)
        wall_start = time.monotonic()
        while self.time_usec < end_usec:
            self._send_frame()
            if self.lockstep:
                while not self._receive(self.resend_s if self.counters.commands_applied else 0.1):
                    self.counters.resends += 1
                    self._send_frame()
            else:
                due = wall_start + (self.time_usec + self.period_usec) * 1e-6 / self.speed
                self._receive(max(0.0, due - time.monotonic()))
                sleep = due - time.monotonic()
                if sleep > 0:
                    time.sleep(sleep)
            self._step()
        return self.counters

    def close(self) -> None:
        self.sock.close()
