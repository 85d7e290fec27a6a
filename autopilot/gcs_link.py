"""The ground link's sockets: MAVLink 2 over UDP to ground stations and APIs (I/O only).

Like PX4 SITL it sends to 127.0.0.1:14550 (ground stations) and 127.0.0.1:14540 (APIs)
from one bound port, and answers any peer that talks to it. Datagrams that do not parse
are counted and dropped; a peer that went away (ICMP port unreachable) is not an error.
Every message in and out goes to `on_traffic` (the flight log).
"""

from __future__ import annotations

import socket
from typing import Callable

from vectorpilot import signing
from vectorpilot.simlink import new_mavlink, parse_datagram

GCS_PORT = 14550
API_PORT = 14540
GCS_BIND_PORT = 18570
MAX_DATAGRAMS_PER_POLL = 32  # per call: the control loop comes back between batches


class GcsLink:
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
        if signing_key is not None:
            signing.enable(self.mav, signing_key)
            signing.enable(self.rx, signing_key, allow_unsigned=lambda msg_id: msg_id in signing.READ_ONLY)

    def receive(self, now: float) -> list[tuple[object, tuple]]:
        """Every message waiting on the socket, with its sender's address; malformed ones counted and dropped."""
        out = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, sender = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue
            try:
                messages = parse_datagram(self.rx, data)
            except Exception:  # noqa: BLE001 - a hostile datagram must not stop the autopilot
                self.malformed += 1
                continue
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
                out.append((msg, sender))
        return out

    def destinations(self) -> list[tuple]:
        return list(dict.fromkeys([*self.targets, *self.peers]))

    def send(self, msg, address: tuple | None = None) -> None:
        """One message to `address`, or to every target and peer."""
        packet = msg.pack(self.mav)
        if self.on_traffic:
            self.on_traffic("out", msg)
        for destination in [address] if address is not None else self.destinations():
            try:
                self.sock.sendto(packet, destination)
            except (ConnectionRefusedError, BlockingIOError, OSError):
                pass  # nobody listening there (yet), or the kernel buffer is full: telemetry is best effort

    def close(self) -> None:
        self.sock.close()
