"""The simulator's link: one `SimWorld` (sitl/world.py) carried to the autopilot over UDP,
stepped in lockstep with it or on the wall clock. The world knows no sockets; this module
knows no physics: it encodes the world's frames, applies the answers, and keeps the time.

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

It answers MAVLink TIMESYNC requests over the same link, so the autopilot can measure the
frames' delay (`autopilot.link_delay`).

Link faults (`LinkFaults`, seeded from `[seed, 2]` of the world's seed): datagrams lost in
both directions, frames duplicated or delayed on the way out. A frame and its GPS fix, when
one is due, go out in one datagram.
"""

from __future__ import annotations

import dataclasses
import select
import socket
import time

import numpy as np

from sitl.faults import LinkFaults
from sitl.world import SimWorld
from vectorpilot.simlink import (LOCKSTEP_SPIN_S, SIM_HOST, SIM_PORT, SimLinkError, decode_command, encode_gps,
                                 encode_sensor_frame, encode_timesync_answer, is_timesync_request, new_mavlink)
from vectorpilot.simlink_codec import decode_datagram
from vectorpilot.timing import DurationHistogram, poll_stamped, stamp_arrivals

SIM_SYSTEM_ID = 1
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
    """The UDP end of the sim link around one `SimWorld`: peers, link faults, lockstep and real-time scheduling."""

    def __init__(self, world: SimWorld, *, host: str = SIM_HOST, port: int = SIM_PORT, lockstep: bool = True,
                 speed: float = 1.0, resend_s: float = 0.05, link: LinkFaults = LinkFaults(),
                 spin_s: float = LOCKSTEP_SPIN_S):
        self.world = world
        self.lockstep, self.speed, self.resend_s, self.spin_s = lockstep, speed, resend_s, spin_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.address = self.sock.getsockname()
        self.mav = new_mavlink(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
        self.rx = new_mavlink(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
        self.peer = None
        self.counters = LinkCounters()
        self.link = link
        self._link_rng = np.random.default_rng([world.seed, 2])
        self._outbox: list[tuple[float, bytes]] = []   # delayed datagrams: (wall time due, data)
        self._last_answered = -1
        self._datagram: bytes | None = None   # the current frame, encoded
        self._sent_at = 0.0                   # when it last went out (monotonic)
        self._answer_after: float | None = None  # real time: its answer's arrival after that
        stamp_arrivals(self.sock)

    def _frame_datagram(self) -> bytes:
        """The current frame's messages in one datagram (one send, one wake-up of the autopilot),
        built once per step: a resent frame is the same bytes, its sensor noise drawn once."""
        world = self.world
        frame = world.frame()
        packets = encode_sensor_frame(self.mav, frame)
        fix = world.gps_fix(frame)
        if fix is not None:
            packets.append(encode_gps(self.mav, fix.time_usec, fix.geodetic, fix.velocity_mps, world.gps_noise_m))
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

    def _answer_timesync(self, request) -> None:
        """MAVLink TIMESYNC: our clock in tc1, the request's ts1 echoed, over the link the frames take
        (delayed and lost as they are), so the autopilot measures the frames' delay."""
        self._transmit(encode_timesync_answer(self.mav, time.monotonic_ns(), request))

    def _release_delayed(self) -> float:
        """Send the delayed datagrams that are due; the seconds until the next one (or inf)."""
        now = time.monotonic()
        while self._outbox and self._outbox[0][0] <= now:
            self.sock.sendto(self._outbox.pop(0)[1], self.peer)
        return self._outbox[0][0] - now if self._outbox else float("inf")

    def _step(self) -> None:
        self.world.step()
        self._datagram = None

    def _next_datagram(self, wait_s: float):
        """The next datagram within `wait_s` (what has already arrived is read even when the wait
        is over), with its kernel arrival time; None if none came. In lockstep the answer is a few
        hundred microseconds away: poll for it before sleeping, which saves two wake-ups per tick."""
        received = poll_stamped(self.sock, min(self.spin_s, wait_s) if self.lockstep else 0.0)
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
            for name, body in decode_datagram(self.rx, data):
                if name == "BAD_DATA":
                    self.counters.malformed += 1
                    continue
                if name == "HEARTBEAT" and sender != self.peer:
                    self.peer = sender  # a (re)started autopilot says hello: frames go to it from now on
                    self.counters.peer_changes += 1
                    self._send_frame()
                    continue
                if name == "TIMESYNC":
                    if sender == self.peer and is_timesync_request(body):
                        self._answer_timesync(body)
                    continue
                if name != "HIL_ACTUATOR_CONTROLS" or sender != self.peer:
                    continue
                try:
                    answered, command, _armed = decode_command(body, self.world.params)
                except SimLinkError:
                    self.counters.malformed += 1
                    continue
                now_usec = self.world.time_usec
                if self.lockstep and answered != now_usec:
                    self.counters.stale_dropped += 1
                    continue
                if not self.lockstep and not self._last_answered < answered <= now_usec:
                    self.counters.stale_dropped += 1  # real time: older than one already applied, or from the future
                    continue
                self._last_answered = answered
                self.world.apply(command)
                self.counters.commands_applied += 1
                if answered != now_usec:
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
        world = self.world
        while self.peer is None:
            self._receive(0.1)
        wall_start, previous_late = time.monotonic(), False
        period_wall_s = world.period_usec * 1e-6 / self.speed
        while world.time_usec < end_usec:
            if self.lockstep:
                self._send_frame()
                while not self._receive(self.resend_s if self.counters.commands_applied else 0.1):
                    self.counters.resends += 1
                    self._send_frame()
                self._step()
                continue
            send_at = wall_start + world.time_usec * 1e-6 / self.speed
            due = send_at + period_wall_s
            if world.time_usec > 0:
                if send_at > time.monotonic():
                    time.sleep(send_at - time.monotonic())
                self.counters.lateness.add(time.monotonic() - send_at)
            self._send_frame()
            self._answer_after = None
            deadline = due if previous_late else max(due, self._sent_at + period_wall_s)
            previous_late = not self._receive(max(0.0, deadline - time.monotonic()))
            if previous_late:
                self.counters.late_frames += 1
                self.counters.late_log.append((world.time_usec * 1e-6, self._sent_at - send_at, self._answer_after))
            silent = self._last_answered >= 0 and world.time_usec - self._last_answered >= SILENCE_SAFE_USEC
            if silent and world.motors_running:
                world.cut_motors()  # the autopilot is gone
                self.counters.safed_at_s.append(world.time_usec * 1e-6)
            self._step()
            self._datagram = self._frame_datagram()
        return self.counters

    def close(self) -> None:
        self.sock.close()
