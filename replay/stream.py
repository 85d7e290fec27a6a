"""Re-send a flight's recorded telemetry as MAVLink at its recorded pace, so MAVProxy,
QGroundControl or MAVSDK watch the recorded flight as if it were live."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.flight_log import FlightRecord
from vectorpilot.simlink import new_mavlink


def rebuild(kind: str, fields: dict):
    """A pymavlink message from a logged (type, fields); char fields back to bytes, nulls to NaN."""
    cls = getattr(mavlink, f"MAVLink_{kind.lower()}_message")
    values = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        value = fields[name]
        if ftype == "char" and isinstance(value, str):
            value = value.encode()
        elif value is None:
            value = float("nan")
        elif isinstance(value, list):
            value = [float("nan") if v is None else v for v in value]
        values[name] = value
    return cls(**values)


def parse_target(text: str) -> tuple[str, int]:
    scheme, _, rest = text.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udp" or not port.isdigit():
        raise ValueError(f"{text!r}: expected udp:HOST:PORT")
    return host or "127.0.0.1", int(port)


def stream(record: FlightRecord, target: tuple[str, int], speed: float = 1.0, system_id: int = 1) -> int:
    """Send every recorded outgoing message at its log time / `speed`; returns how many were sent."""
    mav = new_mavlink(system_id, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    outgoing = [(time_ns, m) for topic, time_ns, m in record.messages if topic == "/mavlink/out"]
    if not outgoing:
        return 0
    start_wall, start_log = time.monotonic(), outgoing[0][0]
    sent = 0
    for time_ns, message in outgoing:
        due = start_wall + (time_ns - start_log) * 1e-9 / speed
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        try:
            packet = rebuild(message["type"], message["fields"]).pack(mav)
        except (AttributeError, KeyError, TypeError, ValueError):
            continue  # a message this pymavlink cannot rebuild
        try:
            sock.sendto(packet, target)
        except ConnectionRefusedError:
            pass
        sent += 1
    sock.close()
    return sent
