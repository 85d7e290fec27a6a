"""Property: whatever the ground tools do and the link loses, duplicates or delays, the vehicle
holds either the old mission or a complete new one, never a mix (hypothesis).

A tool may re-announce, cancel, clear, download and send stray items at any time, but it moves
on to a different mission only once its open upload has ended (the vehicle's final MISSION_ACK,
or its own timeout), as QGroundControl and MAVSDK do: items carry no mission identity, so if the
new count is lost, no vehicle can tell the new mission's first items from the old count's."""

import math

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mission_protocol import MissionProtocol
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import NAV_WAYPOINT, MissionItem, check_item, item_message
from vectorpilot.simlink import new_mavlink

HOME = GeodeticOrigin()
TOOLS = [(("127.0.0.1", 14550), 255, 190), (("127.0.0.1", 14540), 245, 190)]


def mission(tag: int, length: int) -> list[MissionItem]:
    """Items whose altitude names the mission they belong to (tag) and their place in it."""
    return [MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, math.nan, HOME.latitude_deg, HOME.longitude_deg, tag + seq / 100)
            for seq in range(length)]


actions = st.lists(st.tuples(
    st.sampled_from(["count", "item", "stale_item", "request_list", "request", "clear", "wait", "ack", "cancel"]),
    st.integers(0, 1),                 # which ground tool
    st.integers(0, 3),                 # which candidate mission
    st.integers(0, 6),                 # an item index
    st.sampled_from(["deliver", "lose", "duplicate"])), min_size=1, max_size=80)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actions)
@example([("count", 0, 0, 0, "deliver"), ("count", 0, 2, 0, "deliver"), ("count", 0, 0, 0, "lose"),
          ("item", 0, 0, 0, "deliver")])
def test_the_vehicle_holds_the_old_or_a_complete_new_mission_never_a_mix(script):
    candidates = [mission(10 * (k + 1), n) for k, n in enumerate((3, 5, 1, 6))]
    stored = {"items": mission(0, 4)}
    accepted = [list(stored["items"])]
    gcs = new_mavlink(255, 190)

    def accept(items):
        stored["items"] = list(items)
        accepted.append(list(items))

    protocol = MissionProtocol(new_mavlink(1, 1), lambda: stored["items"], lambda: 0, lambda i: check_item(i, HOME), accept,
                               timeout_s=0.5, retries=3)
    now = 0.0
    announced = {0: candidates[0], 1: candidates[1]}  # each tool sends items of the mission it last announced
    for kind, tool, which, index, fate in script:
        peer = TOOLS[tool]
        if kind == "count" and not protocol.uploading_from(peer):
            announced[tool] = candidates[which]
        items = announced[tool]
        if kind == "wait":
            now += 0.6
            protocol.poll(now)
            continue
        if kind == "count":
            msg = gcs.mission_count_encode(1, 1, len(items), 0)
        elif kind in ("item", "stale_item"):
            seq = min(index, len(items) - 1) if kind == "item" else max(0, index - 2) % len(items)
            msg = item_message(gcs, items[seq], seq, 0, (1, 1))
        elif kind == "request_list":
            msg = gcs.mission_request_list_encode(1, 1, 0)
        elif kind == "request":
            msg = gcs.mission_request_int_encode(1, 1, index, 0)
        elif kind == "ack":
            msg = gcs.mission_ack_encode(1, 1, mavlink.MAV_MISSION_ACCEPTED, 0)
        elif kind == "cancel":
            msg = gcs.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
        else:
            msg = gcs.mission_clear_all_encode(1, 1, 0)
        copies = {"deliver": 1, "lose": 0, "duplicate": 2}[fate]
        for _ in range(copies):
            protocol.handle(msg, peer, now)
        now += 0.01
        protocol.poll(now)
        held = stored["items"]
        tags = {int(i.altitude_m) for i in held}
        assert len(tags) <= 1, f"a mix of missions: {sorted(tags)}"
        if held:
            tag = int(held[0].altitude_m)
            source = next(c for c in [mission(0, 4), *candidates] if int(c[0].altitude_m) == tag)
            assert held == source, "a mission held only in part"
