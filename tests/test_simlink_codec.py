"""The pre-packed sim-link codec writes exactly pymavlink's bytes and reads datagrams exactly as
pymavlink's parser does, hostile ones included."""

import math
import struct

import pytest
from hypothesis import given, settings, strategies as st
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot import simlink_codec as codec
from vectorpilot.simlink import new_mavlink
from vectorpilot.simlink_codec import parse_datagram

LAYOUTS = list(codec.LAYOUTS.values())
MAVLINK1_LAYOUTS = [layout for layout in LAYOUTS if layout.msg_id < 256]  # MAVLink 1 ids are one byte
_INTEGER_RANGES = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1),
                   "i": (-2**31, 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-2**63, 2**63 - 1)}


def field_codes(layout):
    """The struct code of each value in wire order ("<QI32f" -> Q, I, f, f, ...)."""
    codes, count = [], ""
    for char in layout.payload.format.lstrip("<"):
        if char.isdigit():
            count += char
        else:
            codes += [char] * int(count or 1)
            count = ""
    return codes


def value_of(code):
    if code in "fd":  # every float32, NaN, infinities, -0.0 and subnormals included, and many zeros to truncate
        return st.one_of(st.just(0.0), st.floats(width=32), st.sampled_from([float("nan"), -0.0, 3.4028235e38, 1e-45]))
    low, high = _INTEGER_RANGES[code]
    return st.one_of(st.just(0), st.sampled_from([low, high]), st.integers(low, high))


@st.composite
def wire_values(draw, layout):
    return tuple(draw(value_of(code)) for code in field_codes(layout))


@st.composite
def layout_and_values(draw, layouts=LAYOUTS):
    layout = draw(st.sampled_from(layouts))
    return layout, draw(wire_values(layout))


def message_of(layout, values):
    """A pymavlink message object holding `values` (wire order)."""
    arguments = {name: list(values[place]) if length else values[place.start]
                 for (name, place), length in zip(layout.index.items(), layout.array_lengths)}
    return mavlink.mavlink_map[layout.msg_id](**arguments)


def sender(seq=0, system=1, component=154):
    mav = new_mavlink(system, component)
    mav.seq = seq
    return mav


def same(a, b):
    """Equal values, NaN equal to NaN."""
    return len(a) == len(b) and all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


@settings(max_examples=400, deadline=None)
@given(layout_and_values(), st.integers(0, 255), st.integers(0, 255), st.integers(0, 255))
def test_packets_are_byte_identical_to_pymavlinks(case, seq, system, component):
    layout, values = case
    reference = sender(seq, system, component)
    expected = message_of(layout, values).pack(reference)
    mav = sender(seq, system, component)
    assert codec.pack(mav, layout, *values) == expected
    assert mav.seq == (seq + 1) % 256  # as MAVLink.send counts


NUMERIC_LAYOUTS = {layout.name: layout for layout in map(codec._class_layout, mavlink.mavlink_map.values())
                   if layout is not None}


@st.composite
def numbers_only_message(draw):
    layout = NUMERIC_LAYOUTS[draw(st.sampled_from(sorted(NUMERIC_LAYOUTS)))]   # drawn by name: a short repr
    return layout, draw(wire_values(layout))


@settings(max_examples=600, deadline=None)
@given(numbers_only_message(), st.integers(0, 255))
def test_any_numbers_only_message_object_packs_to_pymavlinks_bytes(case, seq):
    """The ground link packs its telemetry, acks and mission replies through `pack_object`."""
    layout, values = case
    msg = message_of(layout, values)
    mav = sender(seq)
    assert codec.pack_object(mav, msg) == msg.pack(sender(seq)) and mav.seq == (seq + 1) % 256


def test_text_and_signed_messages_are_packed_by_pymavlink_and_count_up_too():
    text = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"hello", 0, 0)
    assert codec.pack_object(sender(7), text) == text.pack(sender(7))
    signer, reference = sender(9), sender(9)
    for mav in (signer, reference):
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = bytes(range(32)), True, 1
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3)
    assert codec.pack_object(signer, heartbeat) == heartbeat.pack(reference) and signer.seq == 10


def test_an_all_zero_payload_keeps_one_byte_as_pymavlink_does():
    layout = codec.HIL_ACTUATOR_CONTROLS
    values = (0,) * len(field_codes(layout))
    packet = codec.pack(sender(), layout, *values)
    assert packet == message_of(layout, values).pack(sender()) and packet[1] == 1


def test_a_senders_packets_count_up_however_they_were_packed():
    mav = sender(seq=254)
    heartbeat = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
    packets = [codec.pack(mav, codec.HIL_GPS, *(0,) * 15), codec.pack_object(mav, heartbeat),
               codec.pack(mav, codec.HIL_GPS, *(0,) * 15)]
    assert [packet[4] for packet in packets] == [254, 255, 0]


def test_a_signing_sender_is_refused():
    mav = sender()
    mav.signing.secret_key, mav.signing.sign_outgoing = bytes(32), True
    with pytest.raises(ValueError, match="unsigned"):
        codec.pack(mav, codec.HIL_GPS, *(0,) * 15)


def pymavlinks_reading(data):
    """What pymavlink's parser makes of a datagram, in the codec's terms."""
    out = []
    for msg in parse_datagram(new_mavlink(2, 2), data):
        layout = codec.LAYOUTS.get(msg.get_msgId())
        if layout is not None and msg.get_type() == layout.name:
            out.append((layout.name, layout.wire_values(msg)))
        else:
            out.append((msg.get_type(), bytes(msg.get_msgbuf())))
    return out


def codecs_reading(data, rx=None):
    out = []
    for name, body in codec.decode_datagram(rx or new_mavlink(2, 2), data):
        out.append((name, body if isinstance(body, tuple) else bytes(body.get_msgbuf())))
    return out


def assert_same_reading(data):
    fast, reference = codecs_reading(data), pymavlinks_reading(data)
    assert [name for name, _ in fast] == [name for name, _ in reference]
    for (name, got), (_, expected) in zip(fast, reference):
        assert same(got, expected) if isinstance(got, tuple) else got == expected, name


@st.composite
def piece(draw):
    """One piece of a byte soup: a valid packet of the codec's, another message, a MAVLink 1 or
    signed packet, a damaged packet, or noise."""
    kind = draw(st.sampled_from(["valid", "valid", "heartbeat", "mavlink1", "signed", "damaged", "cut", "noise"]))
    seq = draw(st.integers(0, 255))
    if kind == "noise":
        return draw(st.binary(max_size=40))
    if kind == "heartbeat":
        return sender(seq).heartbeat_encode(6, 12, 0, 0, 3).pack(sender(seq))
    layout, values = draw(layout_and_values(MAVLINK1_LAYOUTS if kind == "mavlink1" else LAYOUTS))
    mav = sender(seq)
    if kind == "signed":
        mav.signing.secret_key, mav.signing.sign_outgoing = bytes(range(32)), True
        mav.signing.link_id, mav.signing.timestamp = draw(st.integers(0, 255)), draw(st.integers(1, 2**40))
    packet = message_of(layout, values).pack(mav, force_mavlink1=kind == "mavlink1")
    if kind == "damaged":
        at = draw(st.integers(0, len(packet) - 1))
        packet = packet[:at] + bytes([packet[at] ^ draw(st.integers(1, 255))]) + packet[at + 1:]
    if kind == "cut":
        packet = packet[:draw(st.integers(0, len(packet) - 1))]
    return packet


@settings(max_examples=300, deadline=None)
@given(st.lists(piece(), max_size=8))
def test_the_codec_reads_byte_soups_as_pymavlink_does(pieces):
    assert_same_reading(b"".join(pieces))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_are_read_as_pymavlink_reads_them(data):
    assert_same_reading(data)


def test_a_bad_crc_is_bad_data_and_the_next_packet_still_reads():
    good = codec.pack(sender(), codec.HIL_ACTUATOR_CONTROLS, 5, 1, *[0.5] * 16, 128)
    bad = good[:-1] + bytes([good[-1] ^ 0xFF])
    names = [name for name, _ in codec.decode_datagram(new_mavlink(2, 2), bad + good)]
    assert names == ["BAD_DATA", "HIL_ACTUATOR_CONTROLS"]


def packet_with_payload(layout, payload):
    """A MAVLink 2 packet of `layout` carrying exactly `payload` (longer or shorter than the layout's)."""
    covered = struct.pack("<BBBBBBHB", len(payload), 0, 0, 0, 1, 1, layout.msg_id & 0xFFFF, layout.msg_id >> 16) + payload
    return bytes([codec.MAGIC_V2]) + covered + struct.pack("<H", codec.mcrf4xx(covered + layout.crc_extra))


def test_a_truncated_payload_is_zero_extended_and_a_longer_one_read_for_its_known_part():
    layout = codec.HIL_GPS
    values = (7, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 3, 12, 0, 0)
    full = layout.payload.pack(*values)
    short = packet_with_payload(layout, full[:-6])  # the last fields' bytes cut, as if they were zeros
    longer = packet_with_payload(layout, full + b"\x01\x02\x03")  # a newer dialect's extension
    ((_, cut),) = codec.decode_datagram(new_mavlink(2, 2), short)
    ((_, extended),) = codec.decode_datagram(new_mavlink(2, 2), longer)
    assert cut == values[:-4] + (0, 0, 0, 0) and extended == values
    assert_same_reading(short + longer)


def test_a_receiver_with_a_key_judges_signatures_as_pymavlink_does():
    rx = new_mavlink(2, 2)
    rx.signing.secret_key = bytes(32)
    unsigned = codec.pack(sender(), codec.HIL_GPS, *(1,) * 15)
    assert [name for name, _ in codec.decode_datagram(rx, unsigned)] == ["BAD_DATA"]  # pymavlink: "Invalid signature"
