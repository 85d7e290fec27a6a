"""The simulator process: one vehicle, stepped in lockstep with the autopilot over UDP.

Lockstep (the default): the simulator sends the frame for time t and steps one control
period only when the HIL_ACTUATOR_CONTROLS answering t arrives, so a seeded run is
deterministic and runs as fast as both processes allow. Until the first answer it
resends frame 0 every 0.1 s (PX4's "freewheel" start); afterwards it resends the
current frame when no answer came within `resend_s`, for a lost packet. Answers for
older frames (stale or duplicated) are dropped and counted.

Real time (`lockstep=False`): frames go out on the wall clock scaled by `speed`, and the
vehicle keeps flying on the last command when a packet is late (a late answer to an older
frame is flown too, if nothing newer has come: link latency does not ground the vehicle); the lateness of every frame
against its wall-clock due time is recorded, and an answer is on time or late by the kernel's
stamp of its arrival, not by when this process got round to reading it. After 0.5 s of simulated time without a
command the autopilot is taken for gone and the motors are cut.

Link faults (`LinkFaults`, seeded): datagrams lost in both directions, frames duplicated or
delayed on the way out. A scripted gust pushes the vehicle for a while. HIL_GPS goes out at
10 Hz with white position noise.
"""

from __future__ import annotations

import dataclasses
import select
import socket
import time

import mujoco
import numpy as np

from sitl.faults import FaultConfig, LinkFaults, ScriptedGust
from sitl.physics import VehicleBatch
from sitl.sensors import SensorModel, SensorNoise
from vectorpilot.timing import DurationHistogram, poll_stamped, stamp_arrivals
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.simlink import (SIM_HOST, SIM_PORT, SensorFrame, SimLinkError, decode_command, encode_gps,
                                 encode_sensor_frame, new_mavlink, parse_datagram)
from vectorpilot.vehicle import VehicleParams

SIM_SYSTEM_ID = 1
SPIN_S = 0.0003
SILENCE_SAFE_USEC = 500_000  # real time: no command for 0.5 s of simulated time -> motors off
SIM_COMPONENT_ID = 154  # MAV_COMP_ID_SIMULATOR... is not defined in common; 154 is unused there


@dataclasses.dataclass
class LinkCounters:
    frames_sent: int = 0
    commands_applied: int = 0
    stale_dropped: int = 0
    malformed: int = 0
    resends: int = 0
    peer_changes: int = 0
    late_applied: int = 0        # real time: answers to an older frame, flown because nothing newer had come
    link_dropped: int = 0        # datagrams the link-fault model dropped
    link_duplicated: int = 0
    late_frames: int = 0         # real time: frames whose answer had not arrived when the next frame was due
    late_log: list = dataclasses.field(default_factory=list)  # real time, per late frame: (simulated time s, how late
    # it went out s, its answer's arrival after it went out s or None)
    safed_at_s: list = dataclasses.field(default_factory=list)  # real time: when a silent autopilot got its motors cut
    lateness: DurationHistogram = dataclasses.field(default_factory=DurationHistogram)  # real time: send time minus due time
    answer_delay: DurationHistogram = dataclasses.field(default_factory=DurationHistogram)  # frame sent to its answer's arrival


class SimServer:
    """The UDP end of the sim link around one `VehicleBatch` vehicle."""

    def __init__(self, params: VehicleParams, *, faults: FaultConfig = FaultConfig(), seed: int = 0,
                 host: str = SIM_HOST, port: int = SIM_PORT, lockstep: bool = True, speed: float = 1.0,
                 control_period_s: float = 0.01, resend_s: float = 0.05, start_position_m=(0.0, 0.0, 0.04),
                 link: LinkFaults = LinkFaults(), gust: ScriptedGust = ScriptedGust(), noise: SensorNoise = SensorNoise(),
                 gps_period_s: float = 0.1):
        self.params = params
        self.vehicle = VehicleBatch(params, 1, faults=faults, rngs=[np.random.default_rng(seed)])
        self._pending_faults = faults if faults.faults_from_s > 0 else None
        if self._pending_faults:
            self.vehicle.set_faults(0, faulty_servos=(), motor_thrust_scale=(1.0, 1.0, 1.0, 1.0))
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
        self.link, self.gust = link, gust
        self.gps_noise_m = noise.gps_m
        self.gps_every = max(1, int(round(gps_period_s / (self.period_usec * 1e-6))))
        self.origin = GeodeticOrigin()
        self._gps_rng = np.random.default_rng([seed, 1])
        self.sensors = SensorModel(noise, np.random.default_rng([seed, 3]), self.origin.altitude_m)
        self._link_rng = np.random.default_rng([seed, 2])
        self._outbox: list[tuple[float, bytes]] = []   # delayed datagrams: (wall time due, data)
        self._last_answered = -1
        self._datagram: bytes | None = None   # the current frame, encoded
        self._sent_at = 0.0                   # when it last went out (monotonic)
        self._answer_after: float | None = None  # real time: its answer's arrival after that
        stamp_arrivals(self.sock)

    def frame(self) -> SensorFrame:
        d = self.data
        state = self.vehicle.state(0)
        state.time_s = self.time_usec * 1e-6
        reading = self.sensors.read(d.sensordata[self._accel:self._accel + 3], d.sensordata[self._gyro:self._gyro + 3],
                                    state.quaternion_wxyz, state.position_m)
        return SensorFrame(time_usec=self.time_usec, state=state, specific_force_mps2=reading.specific_force_mps2,
                           angular_rate_rads=reading.angular_rate_rads, magnetic_field_gauss=reading.magnetic_field_gauss,
                           pressure_hpa=reading.pressure_hpa)

    def _frame_datagram(self) -> bytes:
        """The current frame's messages in one datagram (one send, one wake-up of the autopilot),
        built once per step: a resent frame is the same bytes, its sensor noise drawn once."""
        frame = self.frame()
        packets = encode_sensor_frame(self.mav, frame)
        if (self.time_usec // self.period_usec) % self.gps_every == 0:
            noisy = frame.state.position_m + self._gps_rng.normal(0.0, self.gps_noise_m, 3) if self.gps_noise_m else frame.state.position_m
            packets.append(encode_gps(self.mav, self.time_usec, self.origin.to_geodetic(noisy), frame.state.velocity_mps,
                                      self.gps_noise_m))
        return b"".join(packets)

    def _send_frame(self) -> None:
        if self.peer is None:
            return
        if self._datagram is None:
            self._datagram = self._frame_datagram()
        self._sent_at = time.monotonic()
        self._transmit(self._datagram)
        self.counters.frames_sent += 1

    def _transmit(self, data: bytes) -> None:
        link = self.link
        if link.enabled:
            if self._link_rng.random() < link.loss_probability:
                self.counters.link_dropped += 1
                return
            copies = 2 if self._link_rng.random() < link.duplicate_probability else 1
            self.counters.link_duplicated += copies - 1
            if link.delay_ms > 0 or link.jitter_ms > 0:
                for _ in range(copies):
                    due = time.monotonic() + (link.delay_ms + link.jitter_ms * self._link_rng.random()) * 1e-3
                    self._outbox.append((due, data))
                self._outbox.sort(key=lambda entry: entry[0])
                return
            for _ in range(copies - 1):
                self.sock.sendto(data, self.peer)
        self.sock.sendto(data, self.peer)

    def _release_delayed(self) -> float:
        """Send the delayed datagrams that are due; the seconds until the next one (or inf)."""
        now = time.monotonic()
        while self._outbox and self._outbox[0][0] <= now:
            self.sock.sendto(self._outbox.pop(0)[1], self.peer)
        return self._outbox[0][0] - now if self._outbox else float("inf")

    def _step(self) -> None:
        if self._pending_faults and self.time_usec * 1e-6 >= self._pending_faults.faults_from_s:
            f, self._pending_faults = self._pending_faults, None
            self.vehicle.set_faults(0, faulty_servos=f.faulty_servos, motor_thrust_scale=f.motor_thrust_scale)
        if self.gust.duration_s > 0:
            self.vehicle.push_n[0] = self.gust.force_at(self.time_usec * 1e-6)
        self.vehicle.step(self._thrust, self._tilt_rate, self.substeps)
        mujoco.mj_forward(self.model, self.data)  # sensors of the new state
        self.time_usec += self.period_usec
        self._datagram = None

    def _next_datagram(self, wait_s: float):
        """The next datagram within `wait_s` (what has already arrived is read even when the wait
        is over), with its kernel arrival time; None if none came. In lockstep the answer is a few
        hundred microseconds away: poll for it before sleeping, which saves two wake-ups per tick."""
        received = poll_stamped(self.sock, min(SPIN_S, wait_s) if self.lockstep else 0.0)
        if received is not None or wait_s <= 0:
            return received
        if not select.select([self.sock], [], [], wait_s)[0]:
            return None
        return poll_stamped(self.sock)

    def _receive(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for the command answering the current frame; apply it if it comes.
        True when it arrived within the time (by the kernel's stamp, so a stall of this process
        after it arrived does not make it late)."""
        deadline = time.monotonic() + timeout_s
        while True:
            wait = deadline - time.monotonic()
            if self._outbox:
                wait = min(wait, self._release_delayed())
            received = self._next_datagram(max(wait, 0.0))
            if received is None:
                if time.monotonic() >= deadline:
                    return False
                continue
            data, sender, arrival = received
            if self.peer is None:
                self.peer = sender
            if self.link.loss_probability and self._link_rng.random() < self.link.loss_probability:
                self.counters.link_dropped += 1
                continue
            for msg in parse_datagram(self.rx, data):
                if msg.get_type() == "BAD_DATA":
                    self.counters.malformed += 1
                    continue
                if msg.get_type() == "HEARTBEAT" and sender != self.peer:
                    self.peer = sender  # a (re)started autopilot says hello: frames go to it from now on
                    self.counters.peer_changes += 1
                    self._send_frame()
                    continue
                if msg.get_type() != "HIL_ACTUATOR_CONTROLS" or sender != self.peer:
                    continue
                try:
                    answered, command, _armed = decode_command(msg, self.params)
                except SimLinkError:
                    self.counters.malformed += 1
                    continue
                if self.lockstep and answered != self.time_usec:
                    self.counters.stale_dropped += 1
                    continue
                if not self.lockstep and not self._last_answered < answered <= self.time_usec:
                    self.counters.stale_dropped += 1  # real time: older than one already applied, or from the future
                    continue
                self._last_answered = answered
                self._thrust[0] = command.thrust_n
                if self._tilt_rate is not None:
                    self._tilt_rate[0] = command.tilt_rate_rads
                self.counters.commands_applied += 1
                if answered != self.time_usec:
                    self.counters.late_applied += 1
                    continue  # a late answer is flown; the answer to this frame may still come
                self._answer_after = arrival - self._sent_at
                self.counters.answer_delay.add(self._answer_after)
                return self.lockstep or arrival <= deadline

    def run(self, duration_s: float) -> LinkCounters:
        """Serve until `duration_s` of simulated time has passed.

        In real time the answer is awaited until the next frame is due; the step and the next
        frame are computed as soon as it comes, so the next frame leaves on time. A frame this
        process sent late (it was itself descheduled) still gives the autopilot a whole period
        to answer: the simulator catches up at the pace of the answers, rather than flying a row
        of old commands for its own stall. After a late answer the schedule rules again, so a
        silent or slow autopilot cannot slow the simulator down."""
        end_usec = int(duration_s * 1e6)
        while self.peer is None:
            self._receive(0.1)
        wall_start, previous_late = time.monotonic(), False
        period_wall_s = self.period_usec * 1e-6 / self.speed
        while self.time_usec < end_usec:
            if self.lockstep:
                self._send_frame()
                while not self._receive(self.resend_s if self.counters.commands_applied else 0.1):
                    self.counters.resends += 1
                    self._send_frame()
                self._step()
                continue
            send_at = wall_start + self.time_usec * 1e-6 / self.speed
            due = send_at + period_wall_s
            if self.time_usec > 0:
                if send_at > time.monotonic():
                    time.sleep(send_at - time.monotonic())
                self.counters.lateness.add(time.monotonic() - send_at)
            self._send_frame()
            self._answer_after = None
            deadline = due if previous_late else max(due, self._sent_at + period_wall_s)
            previous_late = not self._receive(max(0.0, deadline - time.monotonic()))
            if previous_late:
                self.counters.late_frames += 1
                self.counters.late_log.append((self.time_usec * 1e-6, self._sent_at - send_at, self._answer_after))
            silent = self._last_answered >= 0 and self.time_usec - self._last_answered >= SILENCE_SAFE_USEC
            if silent and self._thrust.any():
                self._thrust[:] = 0.0  # the autopilot is gone: motors off, servos still
                if self._tilt_rate is not None:
                    self._tilt_rate[:] = 0.0
                self.counters.safed_at_s.append(self.time_usec * 1e-6)
            self._step()
            self._datagram = self._frame_datagram()
        return self.counters

    def close(self) -> None:
        self.sock.close()
