"""The vehicle side of the MAVLink mission protocol, message by message (no sockets)."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mission_protocol import MissionProtocol
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem, check_item, item_message
from vectorpilot.simlink import new_mavlink

HOME = GeodeticOrigin()
GCS = (("127.0.0.1", 14550), 255, 190)
OTHER = (("127.0.0.1", 14540), 245, 190)


def item(command=NAV_WAYPOINT, east=0.0, up=2.0):
    lat, lon, _ = HOME.to_geodetic((east, 0.0, 0.0))
    return MissionItem(command, 6, 0.0, 0.3, 0.0, math.nan, lat, lon, up)


class Vehicle:
    def __init__(self, mission=()):
        self.mission = list(mission)
        self.accepted = []
        self.mav = new_mavlink(1, 1)
        self.gcs = new_mavlink(255, 190)
        self.protocol = MissionProtocol(self.mav, lambda: self.mission, lambda: 0,
                                        lambda i: check_item(i, HOME), self.accept, timeout_s=0.5, retries=3)

    def accept(self, items):
        self.mission = list(items)
        self.accepted.append(list(items))

    def send(self, msg, peer=GCS, now=0.0):
        return [m for m, _ in self.protocol.handle(msg, peer, now)]


def upload(vehicle, items, peer=GCS):
    replies = vehicle.send(vehicle.gcs.mission_count_encode(1, 1, len(items), 0), peer)
    while replies and replies[-1].get_type() == "MISSION_REQUEST_INT":
        seq = replies[-1].seq
        replies = vehicle.send(item_message(vehicle.gcs, items[seq], seq, 0, (1, 1)), peer)
    return replies[-1]


def test_a_complete_upload_is_acknowledged_and_replaces_the_mission():
    old = [item(east=9.0)]
    vehicle = Vehicle(old)
    new = [item(NAV_TAKEOFF), item(east=3.0), item(NAV_LAND, east=3.0, up=0.0)]
    ack = upload(vehicle, new)
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert len(vehicle.mission) == 3 and vehicle.mission[1].latitude_deg == pytest.approx(new[1].latitude_deg, abs=1e-7)


def test_a_bad_item_ends_the_upload_with_its_code_and_keeps_the_old_mission():
    old = [item(east=9.0)]
    vehicle = Vehicle(old)
    bad = [item(NAV_TAKEOFF), MissionItem(mavlink.MAV_CMD_DO_SET_SERVO, 2)]
    ack = upload(vehicle, bad)
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED
    assert vehicle.mission == old and not vehicle.accepted
    assert "DO_SET_SERVO" in vehicle.protocol.notes[-1] or "command 183" in vehicle.protocol.notes[-1]
    too_high = [item(up=500.0)]
    assert upload(vehicle, too_high).type == mavlink.MAV_MISSION_INVALID_PARAM7
    assert vehicle.mission == old


def test_out_of_order_items_are_dropped_and_the_expected_one_requested_again():
    vehicle = Vehicle()
    items = [item(NAV_TAKEOFF), item(east=1.0), item(east=2.0)]
    vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 3, 0))
    replies = vehicle.send(item_message(vehicle.gcs, items[1], 1, 0, (1, 1)))  # seq 1 before seq 0
    assert replies[-1].get_type() == "MISSION_REQUEST_INT" and replies[-1].seq == 0
    replies = vehicle.send(item_message(vehicle.gcs, items[0], 0, 0, (1, 1)))
    replies = vehicle.send(item_message(vehicle.gcs, items[0], 0, 0, (1, 1)))  # a duplicate
    assert replies[-1].seq == 1
    assert not vehicle.accepted


def test_a_silent_ground_tool_gets_re_requests_then_a_cancel_and_the_old_mission_stays():
    old = [item(east=9.0)]
    vehicle = Vehicle(old)
    vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 2, 0), now=0.0)
    sent = []
    for step in range(1, 30):
        sent += [m for m, _ in vehicle.protocol.poll(step * 0.3)]
    requests = [m for m in sent if m.get_type() == "MISSION_REQUEST_INT"]
    acks = [m for m in sent if m.get_type() == "MISSION_ACK"]
    assert len(requests) == 3 and all(m.seq == 0 for m in requests)
    assert len(acks) == 1 and acks[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert vehicle.mission == old and vehicle.protocol.upload is None


def test_the_uploading_ground_tool_may_cancel_and_the_old_mission_stays():
    old = [item(east=9.0)]
    vehicle = Vehicle(old)
    new = [item(NAV_TAKEOFF), item(east=3.0)]
    vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 2, 0))
    vehicle.send(item_message(vehicle.gcs, new[0], 0, 0, (1, 1)))
    vehicle.send(vehicle.gcs.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0), OTHER)
    assert vehicle.protocol.upload is not None, "only the uploading tool may cancel"
    vehicle.send(vehicle.gcs.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
    assert vehicle.protocol.upload is None and "cancelled" in vehicle.protocol.notes[-1]
    assert vehicle.send(item_message(vehicle.gcs, new[1], 1, 0, (1, 1))) == []
    assert vehicle.mission == old and not vehicle.accepted


def test_count_zero_and_clear_all_clear_the_mission():
    vehicle = Vehicle([item()])
    ack = vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 0, 0))[-1]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and vehicle.mission == []
    vehicle.mission = [item()]
    ack = vehicle.send(vehicle.gcs.mission_clear_all_encode(1, 1, 0))[-1]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and vehicle.mission == []


def test_download_returns_the_stored_items():
    stored = [item(NAV_TAKEOFF), item(east=2.0)]
    vehicle = Vehicle(stored)
    count = vehicle.send(vehicle.gcs.mission_request_list_encode(1, 1, 0))[-1]
    assert count.get_type() == "MISSION_COUNT" and count.count == 2
    second = vehicle.send(vehicle.gcs.mission_request_int_encode(1, 1, 1, 0))[-1]
    assert second.get_type() == "MISSION_ITEM_INT" and second.seq == 1
    assert second.x == round(stored[1].latitude_deg * 1e7)
    bad = vehicle.send(vehicle.gcs.mission_request_int_encode(1, 1, 7, 0))[-1]
    assert bad.get_type() == "MISSION_ACK" and bad.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    vehicle.send(vehicle.gcs.mission_ack_encode(1, 1, 0, 0))
    assert vehicle.protocol.download is None


def test_fences_are_unsupported_and_a_second_uploader_is_denied():
    vehicle = Vehicle()
    fence = vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 3, mavlink.MAV_MISSION_TYPE_FENCE))[-1]
    assert fence.type == mavlink.MAV_MISSION_UNSUPPORTED and fence.mission_type == mavlink.MAV_MISSION_TYPE_FENCE
    empty_fence = vehicle.send(vehicle.gcs.mission_request_list_encode(1, 1, mavlink.MAV_MISSION_TYPE_FENCE))[-1]
    assert empty_fence.count == 0
    vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 2, 0), GCS)
    other = vehicle.send(vehicle.gcs.mission_count_encode(1, 1, 2, 0), OTHER)[-1]
    assert other.type == mavlink.MAV_MISSION_DENIED
    other_clear = vehicle.send(vehicle.gcs.mission_clear_all_encode(1, 1, 0), OTHER)[-1]
    assert other_clear.type == mavlink.MAV_MISSION_DENIED and vehicle.protocol.upload is not None
    too_many = Vehicle().send(vehicle.gcs.mission_count_encode(1, 1, 5000, 0))[-1]
    assert too_many.type == mavlink.MAV_MISSION_NO_SPACE
