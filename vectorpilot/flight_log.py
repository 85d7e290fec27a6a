"""The flight log's format and its reader: the channels and their schemas, and `load_log`.

One MCAP file per flight, written by the autopilot (`autopilot.log_writer`); everything
that reads one (`replay`, `fly`'s summary, the tests) reads it here, without the autopilot.

Channels (JSON messages with JSON-schema schemas; NaN is written as null):
  /tick               vectorpilot.Tick (`vectorpilot.tick_record`, the schema generated from it): simulator state, sensors, estimate, setpoint,
                      observation, action, actuator command, controller and reason, mode,
                      mission progress (one per control tick)
  /pose               foxglove.PoseInFrame in frame "world" (ENU, as Foxglove's 3D panel expects), 25 Hz
  /tf                 foxglove.FrameTransform world -> base_link, 25 Hz (the full-rate pose is in /tick)
  /events             foxglove.Log with the event's kind, severity and fields (`vectorpilot.events`):
                      controller switches, mode changes, mission events, failsafes, warnings
  /mission            vectorpilot.Mission: the mission in force (at start and at every accepted upload)
  /mavlink/in, /out   vectorpilot.Mavlink: every ground-link message, type and fields
Log times are simulation time in nanoseconds. A crash loses at most the last chunk; a log
without its index is read record by record up to its last intact chunk.
"""

from __future__ import annotations

import dataclasses
import gc
import struct
from pathlib import Path

import orjson

from vectorpilot.events import LOG_ERROR, LOG_INFO, LOG_WARNING, EventKind
from vectorpilot.json_schema import type_schema, schema_of
from vectorpilot.tick_record import TickRecord

_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
SCHEMAS = {
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}}},
    "foxglove.FrameTransform": {"type": "object", "properties": {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT}},
    "foxglove.Log": {"type": "object", "properties": {
        "timestamp": _TIME, "level": {"type": "integer"}, "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"},
        # beyond foxglove.Log's fields (its Log panel shows the message): the event's kind, severity and fields
        "kind": type_schema(EventKind, {}), "severity": {"type": "integer", "minimum": 0, "maximum": 7},
        "fields": {"type": "object"}}},
    "vectorpilot.Tick": schema_of(TickRecord),
    "vectorpilot.Mavlink": {"type": "object", "properties": {"type": {"type": "string"}, "fields": {"type": "object"}}},
    "vectorpilot.Mission": {"type": "object", "properties": {
        "home": {"type": "object", "properties": {k: {"type": "number"} for k in ("latitude_deg", "longitude_deg", "altitude_m")}},
        "items": {"type": "array", "items": {"type": "object"}}}},
}
TOPICS = {"/tick": "vectorpilot.Tick", "/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
          "/events": "foxglove.Log", "/mavlink/in": "vectorpilot.Mavlink", "/mavlink/out": "vectorpilot.Mavlink",
          "/mission": "vectorpilot.Mission"}
INFO, WARNING, ERROR = LOG_INFO, LOG_WARNING, LOG_ERROR
PARAMETERS_KEY = "parameters"   # the metadata key whose JSON holds the parameters in force at the start



class LogError(ValueError):
    """A file that is not a readable flight log; the message says why in one line."""


@dataclasses.dataclass
class FlightRecord:
    """A flight log read back: its metadata and messages, and whether it ended cleanly."""

    path: Path
    metadata: dict[str, str]
    messages: list[tuple[str, int, dict]]   # (topic, log time ns, message), in file order
    complete: bool                          # the file has its footer (the autopilot closed it)
    note: str = ""                          # how much of a damaged file was recovered
    total: int = 0                          # messages in the file, read or skipped

    def topic(self, name: str) -> list[dict]:
        return [m for t, _, m in self.messages if t == name]


SUMMARY_TOPICS = {"/tick", "/events", "/mission"}


def load_log(path: str | Path, topics: set[str] | None = None) -> FlightRecord:
    """Read a flight log, decoding only `topics` (all if None). A closed log is read through its
    index; a truncated or damaged one (a crash) record by record up to its last intact chunk,
    saying so in `note`. A file that is no MCAP raises LogError."""
    path = Path(path)
    try:
        handle = open(path, "rb")
    except OSError as exc:
        raise LogError(f"{path}: {exc.strerror or exc}") from None
    with handle:
        if handle.read(8) != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not an MCAP file")
        # Millions of new dicts and lists, none of them cyclic: the collector would only rescan
        # them, while they are built and ever after (the first collection once it is enabled again
        # scanned a 10-minute flight's for a third of a second). So it pauses, and what the log
        # became is frozen out of its sight (reference counting still frees it); what was garbage
        # before is collected first, so that the freeze keeps nothing but live objects.
        collecting = gc.isenabled()
        if collecting:
            gc.collect()
        gc.disable()
        try:
            handle.seek(0)
            indexed = _read_indexed(handle, topics)
            if indexed is not None:
                return FlightRecord(path, indexed[0], indexed[1], True, "", indexed[2])
            handle.seek(0)
            return _read_records(path, handle, topics)
        finally:
            if collecting:
                gc.freeze()
                gc.enable()


def _read_records(path: Path, handle, topics: set[str] | None) -> FlightRecord:
    """Record by record, for a log without a usable index."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    channels: dict[int, str] = {}
    metadata: dict[str, str] = {}
    messages: list[tuple[str, int, dict]] = []
    complete, note, total = False, "", 0
    try:
        for record in StreamReader(handle).records:
            if isinstance(record, Message):
                total += 1
                topic = channels.get(record.channel_id)
                if topic is not None and (topics is None or topic in topics):
                    messages.append((topic, record.log_time, orjson.loads(record.data)))
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Metadata):
                metadata.update(record.metadata)
            elif isinstance(record, Footer):
                complete = True
    except (McapError, EOFError, ValueError, struct.error, orjson.JSONDecodeError) as exc:
        note = (f"{path}: damaged or truncated after {len(messages)} messages "
                f"({type(exc).__name__}); read up to the last intact chunk")
    if not complete and not note:
        note = f"{path}: ends without its index (the autopilot did not close it); {len(messages)} messages read"
    return FlightRecord(path, metadata, messages, complete, note, total)


def _read_indexed(handle, topics: set[str] | None):
    """The fast path for a log that was closed properly: its summary section and chunk index.
    None when the file has no usable index (a crash), for the record-by-record path."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        reader = make_reader(handle)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None or not summary.chunk_indexes:
            return None
        metadata = {}
        for entry in reader.iter_metadata():
            metadata.update(entry.metadata)
        wanted = {channel_id: channel.topic for channel_id, channel in summary.channels.items()
                  if topics is None or channel.topic in topics}
        messages: list[tuple[str, int, dict]] = []
        for chunk_index in summary.chunk_indexes:   # in the index's order, as the mcap reader's insert order has them
            if wanted.keys() & chunk_index.message_index_offsets.keys() or not chunk_index.message_index_offsets:
                _chunk_messages(handle, chunk_index, wanted, messages)
        return metadata, messages, summary.statistics.message_count
    except (McapError, EOFError, ValueError, struct.error, orjson.JSONDecodeError):
        return None


_MESSAGE_OPCODE = 0x05
_RECORD_HEAD = struct.Struct("<BQ")          # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")       # channel id, sequence, log time, publish time; the data follows
def _chunk_messages(handle, chunk_index, wanted: dict[int, str], messages: list) -> None:
    """One chunk's messages of the `wanted` channels onto `messages`, in record order, decoded.
    The mcap package reads and decompresses the chunk; its records are walked here with
    `struct`, a message's data decoded only when its channel is wanted (the package's reader
    builds an object for every record, which was most of a replay's time)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    handle.seek(chunk_index.chunk_start_offset + _RECORD_HEAD.size)
    stream, end = get_chunk_data_stream(Chunk.read(ReadDataStream(handle)))
    data = memoryview(stream.read(end))
    at = 0
    while at < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, at)
        body, at = at + _RECORD_HEAD.size, at + _RECORD_HEAD.size + length
        if at > end:
            raise ValueError("a chunk record runs past the end of its chunk")
        if opcode == _MESSAGE_OPCODE:
            channel_id, _sequence, log_time, _published = _MESSAGE_HEAD.unpack_from(data, body)
            topic = wanted.get(channel_id)
            if topic is not None:
                messages.append((topic, log_time, orjson.loads(data[body + _MESSAGE_HEAD.size:at])))


def read_messages(path: str | Path, topics: list[str] | None = None):
    """(topic, log time ns, message dict) for every message of `topics`, in file order."""
    yield from load_log(path, set(topics) if topics else None).messages
