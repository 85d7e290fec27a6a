"""The autopilot's end of the sim link: UDP I/O only, no control."""

from __future__ import annotations

import collections
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.messages import ActuatorCommand
from vectorpilot.timing import poll_stamped, recv_stamped, stamp_arrivals
from vectorpilot.simlink import (SIM_HOST, SIM_PORT, GpsFix, SensorFrame, SensorFrameAssembler, SimLinkError, decode_gps,
                                 encode_command, encode_timesync_request, is_timesync_request, new_mavlink,
                                 timesync_round_trip_s)
from vectorpilot.simlink_codec import decode_datagram, pack_object
from vectorpilot.vehicle import VehicleParams

AUTOPILOT_SYSTEM_ID = 1
AUTOPILOT_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
RESET_BACKWARDS_USEC = 500_000
ASKED_KEPT = 20   # TIMESYNC requests awaiting an answer (4 s at 5 a second): older answers are not the link's now


class SimClient:
    """Receives sensor frames from the simulator and sends actuator commands back."""

    def __init__(self, params: VehicleParams, sim_host: str = SIM_HOST, sim_port: int = SIM_PORT):
        self.params = params
        self.sim = (sim_host, sim_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = new_mavlink(AUTOPILOT_SYSTEM_ID, AUTOPILOT_COMPONENT_ID)
        self.rx = new_mavlink(AUTOPILOT_SYSTEM_ID, AUTOPILOT_COMPONENT_ID)
        self.frames = SensorFrameAssembler(params.has_tilt)
        self.rejected = 0            # frames refused (non-finite values, not a unit quaternion)
        self.malformed = 0           # bad CRCs, noise, cut packets: dropped
        self.duplicates = 0
        self.last_answer: bytes | None = None   # the last command sent, resent if its frame comes again
        self.answered_usec = -1
        self.resets = 0
        self.gps: GpsFix | None = None  # the last HIL_GPS fix
        self.last_time_usec = -1
        self.arrival_s = 0.0        # when the datagram of the frame last returned arrived (monotonic)
        self.first_arrival_s = 0.0  # when the first frame of that poll arrived: later ones passed it over
        self.passed_over = 0
        self.round_trips_s: list[float] = []  # TIMESYNC round trips measured since the shell last took them
        self._asked_ns: collections.deque[int] = collections.deque(maxlen=ASKED_KEPT)  # our requests' stamps
        stamp_arrivals(self.sock)

    def hello(self) -> None:
        """Tell the simulator where we are (it answers the first peer that talks to it)."""
        heartbeat = self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0,
                                              mavlink.MAV_STATE_STANDBY)
        self.sock.sendto(pack_object(self.mav, heartbeat), self.sim)

    def request_timesync(self) -> None:
        """A MAVLink TIMESYNC request stamped with our clock: the simulator's answer gives the link's round trip."""
        now_ns = time.monotonic_ns()
        self._asked_ns.append(now_ns)
        self.sock.sendto(encode_timesync_request(self.mav, now_ns), self.sim)

    def connect(self, timeout_s: float, retry_s: float = 0.5) -> SensorFrame | None:
        """Say hello every `retry_s` until the first frame arrives (the simulator may start later)."""
        waited = 0.0
        while waited < timeout_s:
            self.hello()
            frame = self.receive_frame(retry_s)
            if frame is not None:
                return frame
            waited += retry_s
        return None

    def receive_frame(self, timeout_s: float) -> SensorFrame | None:
        """The next complete frame newer than the last one, or None after `timeout_s`."""
        self.sock.settimeout(timeout_s)
        while True:
            try:
                data, _, arrival = recv_stamped(self.sock)
            except socket.timeout:
                return None
            frame = self._parse(data, arrival)
            if frame is not None:
                self.arrival_s = self.first_arrival_s = arrival
                self.passed_over = 0
                return frame

    def poll_frame(self, spin_s: float = 0.0, drain: bool = True) -> SensorFrame | None:
        """The newest complete frame waiting on the socket, polling for up to `spin_s` without sleeping.

        Polling a little before sleeping in select() keeps the core awake for the lockstep
        answer (a few tenths of a millisecond away), which saves the wake-up latency of two processes per tick.
        Older frames drained on the way are counted in `passed_over` (ticks the loop missed). Without
        `drain` the first frame is returned as it comes: in lockstep the simulator sends the next frame
        only for our answer, so nothing newer can wait behind it (a resent copy is read on the next poll)."""
        newest, count = None, 0
        give_up = time.perf_counter() + spin_s
        while (received := poll_stamped(self.sock, 0.0 if newest is not None else give_up - time.perf_counter())) is not None:
            frame = self._parse(received[0], received[2])
            if frame is not None:
                if newest is None:
                    self.first_arrival_s = received[2]
                newest, count, self.arrival_s = frame, count + 1, received[2]
                if not drain:
                    break
        self.passed_over = max(count - 1, 0)
        return newest

    def _parse(self, data: bytes, arrival_s: float) -> SensorFrame | None:
        frame = None
        for name, body in decode_datagram(self.rx, data):
            if name == "BAD_DATA":
                self.malformed += 1
                continue
            if name == "TIMESYNC":
                if not is_timesync_request(body) and body.ts1 in self._asked_ns:   # an answer to one of ours, once
                    self._asked_ns.remove(body.ts1)
                    self.round_trips_s.append(timesync_round_trip_s(body, arrival_s))
                continue
            if name == "HIL_GPS":
                self.gps = decode_gps(body)
                continue
            try:
                complete = self.frames.add(name, body)
            except SimLinkError:
                self.rejected += 1
                continue
            if complete is None:
                continue
            if complete.time_usec < self.last_time_usec - RESET_BACKWARDS_USEC or \
                    (complete.time_usec == 0 and self.last_time_usec > 0):
                self.resets += 1  # time went backwards: the simulator restarted
                self.last_time_usec = -1
            if complete.time_usec > self.last_time_usec:
                self.last_time_usec = complete.time_usec
                frame = complete
            else:
                self.duplicates += 1
                if complete.time_usec == self.answered_usec and self.last_answer is not None:
                    self.sock.sendto(self.last_answer, self.sim)  # our answer was lost: the simulator asks again
        return frame

    def send(self, time_usec: int, command: ActuatorCommand, armed: bool = True) -> None:
        self.last_answer = encode_command(self.mav, time_usec, command, self.params, armed)
        self.answered_usec = time_usec
        self.sock.sendto(self.last_answer, self.sim)

    def close(self) -> None:
        self.sock.close()
