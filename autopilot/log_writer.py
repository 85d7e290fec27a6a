"""The flight log's writer: one MCAP file per flight, every tick, chunked and zstd-compressed.

The channels and schemas are the shared core's (`vectorpilot.flight_log`). Chunks are small
and the file is flushed as each one is written, so a crash loses at most the last chunk;
`close()` writes the index.
"""

from __future__ import annotations

import enum
import json
from pathlib import Path

import orjson
from mcap.writer import CompressionType, Writer

from vectorpilot.events import Event
from vectorpilot.flight_log import SCHEMAS, TOPICS
from vectorpilot.tick_record import TickRecord

CHUNK_BYTES = 128 * 1024  # about 0.9 s of flight: a crash loses at most that
POSE_PERIOD_NS = 40_000_000  # 25 Hz is smooth in Foxglove's 3D panel and saves two thirds of the encoding


def _stamp(time_ns: int) -> dict:
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def _bytes_as_list(value):
    """orjson's fallback: MAVLink char and uint8 arrays arrive as bytes; enums (a failsafe's mode) by name."""
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, enum.Enum):
        return value.name
    raise TypeError(f"cannot log a {type(value).__name__}")


class FlightLog:
    def __init__(self, path: str | Path, metadata: dict[str, str]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="vectorpilot")
        self._writer.add_metadata("flight", {k: str(v) for k, v in metadata.items()})
        schema_ids = {name: self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
                      for name, schema in SCHEMAS.items()}
        self._channels = {topic: self._writer.register_channel(topic, "json", schema_ids[schema])
                          for topic, schema in TOPICS.items()}
        self._written_since_flush = 0
        self._next_pose_ns = 0
        self.time_ns = 0
        self.closed = False

    def _add(self, topic: str, message: dict) -> None:
        # orjson writes numpy arrays directly and NaN as null, ten times faster than json (this runs every tick)
        data = orjson.dumps(message, default=_bytes_as_list, option=orjson.OPT_SERIALIZE_NUMPY)
        self._writer.add_message(self._channels[topic], self.time_ns, data, self.time_ns)
        self._written_since_flush += len(data)
        if self._written_since_flush > CHUNK_BYTES:
            self._file.flush()
            self._written_since_flush = 0

    def tick(self, record: TickRecord) -> None:
        """One /tick record, and the pose at 25 Hz."""
        self.time_ns = int(round(record["time_s"] * 1e9))
        self._add("/tick", record)
        if self.time_ns < self._next_pose_ns:
            return
        self._next_pose_ns = self.time_ns + POSE_PERIOD_NS
        stamp = _stamp(self.time_ns)
        state = record["state"]
        x, y, z = (float(v) for v in state["position_m"])
        w, qx, qy, qz = (float(v) for v in state["quaternion_wxyz"])
        self._add("/pose", {"timestamp": stamp, "frame_id": "world", "pose": {
            "position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": w}}})
        self._add("/tf", {"timestamp": stamp, "parent_frame_id": "world", "child_frame_id": "base_link",
                          "translation": {"x": x, "y": y, "z": z}, "rotation": {"x": qx, "y": qy, "z": qz, "w": w}})

    def event(self, event: Event, name: str = "autopilot") -> None:
        self._add("/events", {"timestamp": _stamp(self.time_ns), "level": event.log_level, "message": event.text,
                              "name": name, "file": "", "line": 0, "kind": event.kind.value,
                              "severity": int(event.severity), "fields": event.fields})

    def mission(self, items, home) -> None:
        self._add("/mission", {"home": {"latitude_deg": home.latitude_deg, "longitude_deg": home.longitude_deg,
                                        "altitude_m": home.altitude_m}, "items": [i.to_dict() for i in items]})

    def mavlink(self, direction: str, msg) -> None:
        kind = msg.get_type()
        fields = {name: getattr(msg, name) for name in msg.get_fieldnames()}
        self._add(f"/mavlink/{direction}", {"type": kind, "fields": fields})

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.finish()
            self._file.close()
