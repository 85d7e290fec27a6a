"""The flight log's writer: the log's channels, each message built and encoded once, logged to
whatever listens: the MCAP file (one per flight, every tick, chunked and zstd-compressed) and
the live view's WebSocket server (`autopilot.live_view`).

The channels and schemas are the shared core's (`vectorpilot.flight_log`); they live on a
foxglove-sdk `Context`, whose sinks are the file (foxglove-sdk's MCAP writer: measured faster
per tick than the pure-Python `mcap` writer, README "Live view in Foxglove") and the live
view's server. A channel nothing listens to (no file, no subscribed client) encodes nothing.
Chunks are small and each goes to the file as it fills, so a crash loses at most the last
chunk; `close()` writes the index.
"""

from __future__ import annotations

import collections
import enum
import json
from pathlib import Path

import foxglove
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from vectorpilot.events import Event
from vectorpilot.flight_log import PARAMETERS_KEY, SCHEMAS, TOPICS
from vectorpilot.tick_record import TickRecord

CHUNK_BYTES = 128 * 1024  # about 0.9 s of flight: a crash loses at most that
POSE_PERIOD_NS = 40_000_000  # 25 Hz is smooth in Foxglove's 3D panel and saves two thirds of the encoding
TICK_TOPICS = ("/tick", "/pose", "/tf")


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
    """The log's channels on their own foxglove `Context`; written to `path` when one is given."""

    def __init__(self, path: str | Path | None, metadata: dict[str, str]):
        self.path = Path(path) if path is not None else None
        self.context = foxglove.Context()
        # each channel's BaseChannel: our bytes straight to the sinks, past the wrapper's type checks (this runs every tick)
        self._channels = {topic: foxglove.Channel(topic, message_encoding="json", context=self.context, schema=foxglove.Schema(
                              name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode())).base
                          for topic, schema in TOPICS.items()}
        self._tick_channels = [self._channels[topic] for topic in TICK_TOPICS]
        self._file = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # compression in this thread: the 2-core machine has no core to spare for zstd's workers. Level 1:
            # a flight's chunks come out no larger than at the default level, for about 20% less of the tick's time
            options = MCAPWriteOptions(chunk_size=CHUNK_BYTES, compression=MCAPCompression.Zstd, compression_threads=0,
                                       compression_level=1, profile="")
            self._file = foxglove.open_mcap(str(self.path), allow_overwrite=True, context=self.context, writer_options=options)
            self._file.write_metadata("flight", {k: str(v) for k, v in metadata.items()})
        self.logged: collections.Counter[str] = collections.Counter()  # messages encoded and logged, by topic
        self._next_pose_ns = 0
        self.time_ns = 0
        self.closed = False

    def parameters(self, values: dict[str, float]) -> None:
        """The parameters in force at the start, as the metadata record "parameters" (one key,
        `PARAMETERS_KEY`, holding them as JSON): a log then has them even when no ground tool asked."""
        if self._file is not None:
            self._file.write_metadata("parameters", {PARAMETERS_KEY: json.dumps(values)})

    def wants_ticks(self) -> bool:
        """Whether anything listens to the tick's channels: if not, the tick record need not be built."""
        return any(channel.has_sinks() for channel in self._tick_channels)

    def _add(self, topic: str, message: dict) -> None:
        channel = self._channels[topic]
        if channel.has_sinks():
            # orjson writes numpy arrays directly and NaN as null, ten times faster than json (this runs every tick)
            channel.log(orjson.dumps(message, default=_bytes_as_list, option=orjson.OPT_SERIALIZE_NUMPY), self.time_ns, None)
            self.logged[topic] += 1

    def clock(self, time_s: float) -> None:
        """The tick's simulated time, for the messages that follow it (log time is simulation time)."""
        self.time_ns = int(round(time_s * 1e9))

    def tick(self, record: TickRecord) -> None:
        """One /tick record, and the pose at 25 Hz."""
        self.clock(record["time_s"])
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
        channel = self._channels[f"/mavlink/{direction}"]
        if channel.has_sinks():
            fields = {name: getattr(msg, name) for name in msg.get_fieldnames()}
            self._add(f"/mavlink/{direction}", {"type": msg.get_type(), "fields": fields})

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self._file is not None:
                self._file.close()
