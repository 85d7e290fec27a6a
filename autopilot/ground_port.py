"""The ground link's sockets: MAVLink 2 over UDP to ground stations and APIs (I/O only).

Like PX4 SITL it sends to 127.0.0.1:14550 (ground stations) and 127.0.0.1:14540 (APIs)
from one bound port, and answers any peer that talks to it. Datagrams that do not parse
are counted and dropped; a peer that went away (ICMP port unreachable) is not an error.
Every message in and out goes to `on_traffic` (the flight log).

A flood from one sender must not starve the others, or the control loop: datagrams are
taken off the socket into a queue per sender (at most `MAX_READS_PER_CALL` a call; a sender
more than `PEER_QUEUE` datagrams ahead loses its oldest, counted as shed) and served one
per sender in turn until the caller's time is up.
"""

from __future__ import annotations

import socket
import time
from collections import deque
from typing import Callable, Iterator

from vectorpilot import signing
from vectorpilot.simlink import new_mavlink
from vectorpilot.simlink_codec import pack_object, parse_datagram

GCS_PORT = 14550
API_PORT = 14540
GCS_BIND_PORT = 18570
MAX_READS_PER_CALL = 256   # datagrams taken off the socket per call: reading is bounded too
PEER_QUEUE = 64            # datagrams waiting per sender; beyond that the sender's oldest are shed
MAX_QUEUED = 1024          # datagrams waiting in all; beyond that new ones are shed


class GroundPort:
    """The autopilot's UDP port to the ground tools (its other end is `vectorpilot.ground_station`)."""

    def __init__(self, system_id: int, component_id: int, bind: tuple[str, int] = ("127.0.0.1", GCS_BIND_PORT),
                 targets: list[tuple[str, int]] | None = None,
                 on_traffic: Callable[[str, object], None] | None = None, signing_key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.mav = new_mavlink(system_id, component_id)
        self.rx = new_mavlink(system_id, component_id)
        self.system_id = system_id
        self.targets = list(targets if targets is not None else [("127.0.0.1", GCS_PORT), ("127.0.0.1", API_PORT)])
        self.peers: dict[tuple, float] = {}   # address -> wall time last heard
        self.on_traffic = on_traffic
        self.malformed = 0
        self.incomplete = 0
        self.received = 0
        self.rejected_unsigned = 0   # with a key: unsigned, badly signed or replayed messages that would change state
        self.shed = 0                # datagrams dropped unread because their sender was too far ahead
        self._queues: dict[tuple, deque] = {}
        self.queued = 0
        if signing_key is not None:
            signing.enable(self.mav, signing_key)
            signing.enable(self.rx, signing_key, allow_unsigned=lambda msg_id: msg_id in signing.READ_ONLY)

    def _take_from_socket(self) -> None:
        for _ in range(MAX_READS_PER_CALL):
            try:
                data, sender = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            if self.queued >= MAX_QUEUED:
                self.shed += 1
                continue
            queue = self._queues.setdefault(sender, deque())
            if len(queue) >= PEER_QUEUE:
                queue.popleft()
                self.shed += 1
                self.queued -= 1
            queue.append(data)
            self.queued += 1

    def receive(self, now: float, until: float | None = None) -> Iterator[tuple[object, tuple]]:
        """The messages waiting, with their senders' addresses, one datagram per sender in turn,
        until time.monotonic() reaches `until`; malformed ones counted and dropped."""
        self._take_from_socket()
        while self._queues:
            for sender in list(self._queues):
                if until is not None and time.monotonic() >= until:
                    return
                queue = self._queues[sender]
                data = queue.popleft()
                self.queued -= 1
                if not queue:
                    del self._queues[sender]
                yield from self._parse(data, sender, now)

    def _parse(self, data: bytes, sender: tuple, now: float) -> Iterator[tuple[object, tuple]]:
        try:
            messages = parse_datagram(self.rx, data)
        except Exception:  # noqa: BLE001 - a hostile datagram must not stop the autopilot
            self.malformed += 1
            return
        if not messages:
            self.incomplete += 1   # a truncated packet or noise without a packet start
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")):
                    self.rejected_unsigned += 1
                else:
                    self.malformed += 1
                continue
            if msg.get_type() == "SETUP_SIGNING":
                self.rejected_unsigned += 1  # keys are not set over the air, and never logged
                continue
            self.peers[sender] = now
            self.received += 1
            if self.on_traffic:
                self.on_traffic("in", msg)
            yield msg, sender

    def count_shed(self, count: int) -> None:
        """Work dropped above the port (queued parameter lists), counted with the datagrams shed here."""
        self.shed += max(count, 0)

    def destinations(self) -> list[tuple]:
        return list(dict.fromkeys([*self.targets, *self.peers]))

    def send(self, msg, address: tuple | None = None) -> None:
        """One message to `address`, or to every target and peer: one packet, with the next
        sequence number (ground tools count a gap in them as lost packets)."""
        packet = pack_object(self.mav, msg)
        if self.on_traffic:
            self.on_traffic("out", msg)
        for destination in [address] if address is not None else self.destinations():
            try:
                self.sock.sendto(packet, destination)
            except (ConnectionRefusedError, BlockingIOError, OSError):
                pass  # nobody listening there (yet), or the kernel buffer is full: telemetry is best effort

    def close(self) -> None:
        self.sock.close()
