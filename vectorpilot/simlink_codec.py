"""Pre-packed MAVLink 2 for the sim link's own messages: numbers straight to bytes and back
through precompiled structs, without a pymavlink message object per packet (the link runs
both ways at every tick, and building, packing and parsing objects char by char was most of
its cost).

The layouts are pymavlink's (its dialect is the one definition of the wire format); encoding
is byte for byte what `msg.pack(mav)` writes (header, trailing-zero truncation, X.25 CRC
with the message's CRC_EXTRA), and it advances `mav.seq` as `MAVLink.send` does, so packets
from one sender count up whichever way they were packed. Decoding takes unsigned MAVLink 2
packets of these messages with a valid CRC; everything else in a datagram (hellos, other
ids, MAVLink 1, signed packets, damage) goes through pymavlink's parser as before, so those
behave as they always did. Decoded fields are tuples in wire order (`Layout.index` names them).
"""

from __future__ import annotations

import dataclasses
import functools
import struct

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_MAGIC_V1 = mavlink.PROTOCOL_MARKER_V1
_HEADER_AFTER_MAGIC = struct.Struct("<BBBBBBHB")  # length, incompat, compat, seq, system, component, id (24 bits)
_HEADER_LEN = mavlink.HEADER_LEN_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_CRC = struct.Struct("<H")
_MAGIC_BYTE = bytes([MAGIC_V2])
_MAGIC_V1_BYTE = bytes([_MAGIC_V1])


@dataclasses.dataclass(frozen=True)
class Layout:
    """One message's wire layout: its id, CRC_EXTRA and payload struct, fields in wire order
    (pymavlink's `ordered_fieldnames`: largest types first, arrays flattened)."""

    name: str
    msg_id: int
    crc_extra: bytes      # one byte, appended to what the CRC covers
    payload: struct.Struct
    index: dict[str, slice]  # field name -> its place in the decoded tuple
    array_lengths: tuple[int, ...]

    @classmethod
    def of(cls, message_class) -> Layout:
        index, at = {}, 0
        for name, length in zip(message_class.ordered_fieldnames, message_class.array_lengths):
            index[name] = slice(at, at + max(length, 1))
            at += max(length, 1)
        return cls(message_class.msgname, message_class.id, bytes([message_class.crc_extra]),
                   struct.Struct(message_class.unpacker.format), index, tuple(message_class.array_lengths))

    def span(self, first: str, last: str) -> slice:
        """The decoded tuple's places from field `first` to field `last`, both included."""
        return slice(self.index[first].start, self.index[last].stop)

    def at(self, name: str) -> int:
        """The place of a scalar field in the decoded tuple."""
        return self.index[name].start

    def wire_values(self, msg) -> tuple:
        """A pymavlink message of this type as the tuple `decode_datagram` gives for it."""
        values = []
        for name, length in zip(self.index, self.array_lengths):
            value = getattr(msg, name)
            if length:
                values.extend(value)
            else:
                values.append(value)
        return tuple(values)


HIL_SENSOR = Layout.of(mavlink.MAVLink_hil_sensor_message)
HIL_GPS = Layout.of(mavlink.MAVLink_hil_gps_message)
ODOMETRY = Layout.of(mavlink.MAVLink_odometry_message)
ACTUATOR_OUTPUT_STATUS = Layout.of(mavlink.MAVLink_actuator_output_status_message)
HIL_ACTUATOR_CONTROLS = Layout.of(mavlink.MAVLink_hil_actuator_controls_message)
LAYOUTS = {layout.msg_id: layout for layout in (HIL_SENSOR, HIL_GPS, ODOMETRY, ACTUATOR_OUTPUT_STATUS,
                                               HIL_ACTUATOR_CONTROLS)}


def _take_seq(mav: mavlink.MAVLink) -> int:
    """The sender's sequence number for this packet, advanced for the next (as `MAVLink.send` does)."""
    seq = mav.seq
    mav.seq = (seq + 1) % 256
    return seq


def pack(mav: mavlink.MAVLink, layout: Layout, *values) -> bytes:
    """One packet of `layout` from its field values in wire order, from `mav`'s system and
    component with its next sequence number: the bytes `msg.pack(mav)` would give."""
    if mav.signing.sign_outgoing:
        raise ValueError("the sim link codec writes unsigned packets; this MAVLink object signs what it sends")
    payload = layout.payload.pack(*values).rstrip(b"\0") or b"\0"  # MAVLink 2 drops trailing zeros, keeps one byte
    msg_id = layout.msg_id
    covered = _HEADER_AFTER_MAGIC.pack(len(payload), 0, 0, _take_seq(mav), mav.srcSystem, mav.srcComponent,
                                       msg_id & 0xFFFF, msg_id >> 16) + payload
    return _MAGIC_BYTE + covered + _CRC.pack(mcrf4xx(covered + layout.crc_extra))


@functools.cache
def _class_layout(message_class) -> Layout | None:
    """The layout of a pymavlink message class whose fields are all numbers; None for one with
    text (pymavlink encodes its strings)."""
    unpacker = getattr(message_class, "unpacker", None)
    return Layout.of(message_class) if unpacker is not None and "s" not in unpacker.format else None


def pack_object(mav: mavlink.MAVLink, msg) -> bytes:
    """A pymavlink message as the bytes `msg.pack(mav)` gives, with the sequence number advanced
    as for `pack`. Numbers-only messages take `pack` (the ground link's telemetry: pymavlink's
    header objects and byte loops were a quarter of a message's cost); text, a signing sender
    or values the layout does not take go through pymavlink itself."""
    layout = None if mav.signing.sign_outgoing else _class_layout(type(msg))
    if layout is not None:
        try:
            return pack(mav, layout, *layout.wire_values(msg))
        except (struct.error, TypeError):
            pass   # pymavlink's own packing says what is wrong with them, or takes them its way
    data = msg.pack(mav)
    _take_seq(mav)
    return data


def _fast_packet(data: bytes, start: int, end: int) -> tuple[str, tuple] | None:
    """The fields of the packet at data[start:end] when it is an unsigned MAVLink 2 packet of
    one of `LAYOUTS` with a valid CRC; None for anything pymavlink has to judge."""
    if data[start] != MAGIC_V2 or data[start + 2]:
        return None
    layout = LAYOUTS.get(data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16)
    if layout is None or mcrf4xx(data[start + 1:end - 2] + layout.crc_extra) != data[end - 2] | data[end - 1] << 8:
        return None
    payload = layout.payload
    length = end - start - _HEADER_LEN - 2
    if length >= payload.size:  # a longer payload (a newer dialect's extensions): its known part
        return layout.name, payload.unpack_from(data, start + _HEADER_LEN)
    return layout.name, payload.unpack(data[start + _HEADER_LEN:end - 2] + bytes(payload.size - length))


def _next_marker(data: bytes, start: int) -> int:
    found = [at for at in (data.find(_MAGIC_BYTE, start), data.find(_MAGIC_V1_BYTE, start)) if at >= 0]
    return min(found, default=len(data))


def parse_datagram(mav: mavlink.MAVLink, data: bytes) -> list:
    """The messages of one UDP datagram as pymavlink's objects. A datagram holds whole packets,
    so the parser starts afresh: the tail of a truncated or hostile datagram must not swallow
    the next one."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    return mav.parse_buffer(data) or []


def _by_pymavlink(mav: mavlink.MAVLink, data: bytes) -> list[tuple[str, object]]:
    out = []
    for msg in parse_datagram(mav, data):
        layout = LAYOUTS.get(msg.get_msgId())
        out.append((layout.name, layout.wire_values(msg)) if layout is not None and msg.get_type() == layout.name
                   else (msg.get_type(), msg))
    return out


def decode_datagram(mav: mavlink.MAVLink, data: bytes) -> list[tuple[str, object]]:
    """The messages of one UDP datagram, in order, as (message name, body): for the messages of
    `LAYOUTS` the body is the tuple of field values in wire order, however the packet came
    (MAVLink 1 and signed ones through pymavlink); for any other it is pymavlink's message
    object, "BAD_DATA" included, exactly as `parse_datagram` gives them.

    Packets are framed as pymavlink frames them (a byte that is no start marker begins a run
    of bad data up to the next marker; a marker's packet is as long as its header says), so
    what is left to pymavlink starts where pymavlink would have started anyway."""
    if mav.signing.secret_key is not None:
        return _by_pymavlink(mav, data)  # a keyed receiver judges every signature: pymavlink's work
    out: list[tuple[str, object]] = []
    size, at, left = len(data), 0, 0  # data[left:at] waits for pymavlink
    while size - at >= 3:
        marker = data[at]
        if marker == MAGIC_V2:
            end = at + data[at + 1] + _HEADER_LEN + 2 + (_SIGNATURE_LEN if data[at + 2] & _SIGNED else 0)
        elif marker == _MAGIC_V1:
            end = at + data[at + 1] + mavlink.HEADER_LEN_V1 + 2
        else:
            at = _next_marker(data, at + 1)
            continue
        if end > size:
            break  # a truncated packet: pymavlink waits for the rest, which no datagram brings
        fields = _fast_packet(data, at, end)
        if fields is not None:
            if left < at:
                out.extend(_by_pymavlink(mav, data[left:at]))
            out.append(fields)
            left = end
        at = end
    if left < size:
        out.extend(_by_pymavlink(mav, data[left:] if left else data))
    return out
