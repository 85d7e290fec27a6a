"""PX4's ULog file format, version 1, as bytes: the header, the definitions and the data messages.

Follows https://docs.px4.io/main/en/dev_log/ulog_file_format.html: little endian; every message
is (uint16 size, uint8 type, payload); the flag bits message comes first, then formats, info
and initial parameters (the definitions), then subscriptions and data. Each data message carries
its topic's fields packed in the declared order, `uint64_t timestamp` first (microseconds), as
PX4 writes them and as PlotJuggler's parser reads them. Rows are numpy structured arrays with
the message header built in, so that a whole topic is encoded by one `tobytes()`.
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
_SCALARS = {"int8_t": "<i1", "uint8_t": "<u1", "int16_t": "<i2", "uint16_t": "<u2", "int32_t": "<i4",
            "uint32_t": "<u4", "int64_t": "<i8", "uint64_t": "<u8", "float": "<f4", "double": "<f8", "bool": "<u1"}
_HEADER = [("_size", "<u2"), ("_type", "u1"), ("_msg_id", "<u2")]  # the data message's header and its msg_id


class ULogFormatError(ValueError):
    """A topic or value ULog cannot hold; the message says which."""


@dataclasses.dataclass(frozen=True)
class Topic:
    """One message format: its name and (ULog type, field name) pairs, `uint64_t timestamp` first.
    Types are ULog's: `float`, `uint8_t`, `bool`, arrays as `float[4]`, strings as `char[64]`."""

    name: str
    fields: tuple[tuple[str, str], ...]

    def __post_init__(self):
        if not self.fields or self.fields[0] != ("uint64_t", "timestamp"):
            raise ULogFormatError(f"{self.name}: the first field must be `uint64_t timestamp`")
        for kind, _ in self.fields:
            _numpy_type(kind, self.name)

    @property
    def dtype(self) -> np.dtype:
        """The payload's packed layout; a char[N] field is N bytes, null-padded."""
        return np.dtype([(name, _numpy_type(kind, self.name)) for kind, name in self.fields])

    def format_message(self) -> bytes:
        text = self.name + ":" + "".join(f"{kind} {name};" for kind, name in self.fields)
        return _message(b"F", text.encode())

    def rows(self, msg_id: int, count: int) -> np.ndarray:
        """`count` data messages of this topic, headers filled, fields zero: fill them by name."""
        rows = np.zeros(count, dtype=np.dtype(_HEADER + [(name, self.dtype.fields[name][0]) for _, name in self.fields]))
        rows["_size"] = rows.dtype.itemsize - 3
        rows["_type"] = ord("D")
        rows["_msg_id"] = msg_id
        return rows


def _numpy_type(kind: str, topic: str):
    base, _, count = kind.partition("[")
    if base == "char":
        if not count.endswith("]") or not count[:-1].isdigit():
            raise ULogFormatError(f"{topic}: a string field needs a length, as char[64], got {kind!r}")
        return f"S{count[:-1]}"
    if base not in _SCALARS:
        raise ULogFormatError(f"{topic}: {kind!r} is not a ULog type")
    if not count:
        return _SCALARS[base]
    if not count.endswith("]") or not count[:-1].isdigit():
        raise ULogFormatError(f"{topic}: bad array type {kind!r}")
    return (_SCALARS[base], (int(count[:-1]),))


def _message(kind: bytes, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ULogFormatError(f"a ULog message holds at most 65535 bytes, this {kind.decode()} message has {len(payload)}")
    return struct.pack("<HB", len(payload), kind[0]) + payload


def file_header(start_timestamp_us: int) -> bytes:
    """The 16-byte header and the flag bits message, which must follow it: no flags set (no
    appended data, nothing a reader must understand beyond version 1)."""
    flags = bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0)
    return MAGIC + bytes([VERSION]) + struct.pack("<Q", start_timestamp_us) + _message(b"B", flags)


def _typed_value(key: str, value) -> bytes:
    """`type key` and the value, as info and parameter messages carry them."""
    if isinstance(value, str):
        data = value.encode()
        kind = f"char[{len(data)}]"
    elif isinstance(value, bool):
        kind, data = "bool", struct.pack("<?", value)
    elif isinstance(value, int):
        kind, data = "int32_t", struct.pack("<i", value)
    elif isinstance(value, float):
        kind, data = "float", struct.pack("<f", value)
    else:
        raise ULogFormatError(f"{key}: ULog holds strings, integers and floats, not {type(value).__name__}")
    type_key = f"{kind} {key}".encode()
    if len(type_key) > 255:
        raise ULogFormatError(f"{key}: a ULog key and its type hold at most 255 bytes")
    return bytes([len(type_key)]) + type_key + data


def info_message(key: str, value: str | int | float) -> bytes:
    """An 'I' message: a key and its value (PX4's keys: sys_name, ver_sw, ver_hw, ...)."""
    return _message(b"I", _typed_value(key, value))


def parameter_message(name: str, value: int | float) -> bytes:
    """A 'P' message: in the definitions an initial value, in the data section a change."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ULogFormatError(f"parameter {name}: ULog parameters are int32_t or float, not {value!r}")
    return _message(b"P", _typed_value(name, value))


def add_logged_message(msg_id: int, multi_id: int, topic: Topic) -> bytes:
    """An 'A' message: subscribe `msg_id` to a topic instance (multi_id 0, 1, ... like PX4's instances)."""
    return _message(b"A", struct.pack("<BH", multi_id, msg_id) + topic.name.encode())


def logging_message(severity: int, timestamp_us: int, text: str) -> bytes:
    """An 'L' message: a logged string; the level is syslog's (MAVLink's MAV_SEVERITY) as an ASCII digit."""
    if not 0 <= severity <= 7:
        raise ULogFormatError(f"log level {severity}: syslog levels are 0 (emergency) to 7 (debug)")
    return _message(b"L", struct.pack("<BQ", ord("0") + severity, timestamp_us) + text.encode())


def interleave(blocks: list[np.ndarray]) -> np.ndarray:
    """Rows of several topics sampled at the same times, as one array whose row i holds row i of
    each block back to back: the file order PX4's logger gives messages of one instant."""
    combined = np.empty(len(blocks[0]), dtype=np.dtype([(f"m{i}", block.dtype) for i, block in enumerate(blocks)]))
    for i, block in enumerate(blocks):
        combined[f"m{i}"] = block
    return combined


def merge(handle, times_us: np.ndarray, rows: np.ndarray, sparse: list[tuple[int, int, bytes]]) -> None:
    """Write `rows` (sampled at the non-decreasing `times_us`) with the `sparse` messages
    (timestamp, order, bytes) slotted in by time: after every row of the same timestamp, in `order`."""
    sparse = sorted(sparse, key=lambda item: (item[0], item[1]))
    cuts = np.searchsorted(times_us, np.array([t for t, _, _ in sparse], dtype=np.int64), side="right")
    raw, size = memoryview(rows.tobytes()), rows.dtype.itemsize
    done = 0
    for cut, (_, _, message) in zip(cuts.tolist(), sparse):
        if cut > done:
            handle.write(raw[done * size:cut * size])
            done = cut
        handle.write(message)
    handle.write(raw[done * size:])
