"""The MAVLink mission protocol, vehicle side (mavlink-devguide: services/mission.md).

Upload: MISSION_COUNT -> we request each item in order (MISSION_REQUEST_INT), re-requesting
after `timeout_s` up to `retries` times, then give up with OPERATION_CANCELLED. Items out of
order are dropped and the expected one requested again. Each item is checked as it arrives
and the first bad one ends the upload with its MAV_MISSION_RESULT code; the old mission
stays until a complete new one is accepted (and stored) - then MISSION_ACK(ACCEPTED). The
uploading ground tool may cancel with MISSION_ACK(OPERATION_CANCELLED) (as PX4 takes MAVSDK's
cancel_mission_upload); another tool's count or clear meanwhile is DENIED (PX4: busy).
Download: MISSION_REQUEST_LIST -> MISSION_COUNT, then the items the ground tool requests.
MISSION_CLEAR_ALL and a count of 0 clear the mission. Only the plain mission type is
supported: the geofence is a radius and a ceiling around home in parameters (GF_MAX_HOR_DIST,
GF_MAX_VER_DIST, as PX4's parameter fence), with no fence or rally items, so their downloads
are an empty list at once (a count of 0), uploads of items UNSUPPORTED, and AUTOPILOT_VERSION
does not advertise MISSION_FENCE / MISSION_RALLY (QGroundControl then skips both).

Pure apart from the clock value passed in: messages in, (message, address) pairs out.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.mission import MAX_ITEMS, MissionItem, item_from_message, item_message

MISSION = mavlink.MAV_MISSION_TYPE_MISSION


@dataclasses.dataclass
class _Transfer:
    peer: tuple            # (address, system, component)
    count: int
    next_seq: int = 0
    items: list = dataclasses.field(default_factory=list)
    last_sent: float = 0.0
    tries: int = 0
    use_int: bool = True


class MissionProtocol:
    """One upload or download at a time, with timeouts and retries."""

    def __init__(self, mav, mission: Callable[[], list[MissionItem]], current: Callable[[], int],
                 check: Callable[[MissionItem], tuple[int, str] | None],
                 accept: Callable[[list[MissionItem]], str | None],
                 timeout_s: float = 0.5, retries: int = 5):
        self.mav = mav
        self.mission, self.current, self.check, self.accept = mission, current, check, accept
        self.timeout_s, self.retries = timeout_s, retries
        self.upload: _Transfer | None = None
        self.download: _Transfer | None = None
        self.notes: list[str] = []   # what the operator should read (STATUSTEXT), drained by the caller

    def uploading_from(self, peer) -> bool:
        """Whether an upload from this ground tool (its address) is open."""
        return self.upload is not None and self.upload.peer[0] == peer[0]

    def _another_tool_uploading(self, peer) -> bool:
        return self.upload is not None and not self.uploading_from(peer)

    def _ack(self, peer, result: int, mission_type: int = MISSION):
        return self.mav.mission_ack_encode(peer[1], peer[2], result, mission_type), peer[0]

    def handle(self, msg, peer, now: float) -> list:
        """`peer` = (address, system id, component id) of the sender."""
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", MISSION)
        if kind == "MISSION_COUNT":
            return self._count(msg, peer, now, mission_type)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(msg, peer, now)
        if kind == "MISSION_REQUEST_LIST":
            if mission_type != MISSION:
                return [(self.mav.mission_count_encode(peer[1], peer[2], 0, mission_type), peer[0])]
            if self.mission():
                self.download = _Transfer(peer, len(self.mission()), last_sent=now)   # an empty list needs no ACK
            return [(self.mav.mission_count_encode(peer[1], peer[2], len(self.mission()), MISSION), peer[0])]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mission_type != MISSION:
                return [self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
            items = self.mission()
            if not 0 <= msg.seq < len(items):
                return [self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
            if self.download is not None:
                self.download.last_sent, self.download.tries = now, 0
                self.download.next_seq = max(self.download.next_seq, msg.seq + 1)
            return [(item_message(self.mav, items[msg.seq], msg.seq, self.current(), peer[1:],
                                  as_int=kind == "MISSION_REQUEST_INT"), peer[0])]
        if kind == "MISSION_ACK":
            if mission_type != MISSION:
                return []
            if self.download is not None and self.download.peer[0] == peer[0]:
                self.download = None
            if self.uploading_from(peer) and msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                self.upload = None
                self.notes.append("mission upload cancelled by the ground tool; old mission kept")
            return []
        if kind == "MISSION_CLEAR_ALL":
            if mission_type != MISSION:
                return [self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
            if self._another_tool_uploading(peer):
                return [self._ack(peer, mavlink.MAV_MISSION_DENIED)]
            self.upload = None
            problem = self.accept([])
            return [self._ack(peer, mavlink.MAV_MISSION_ERROR if problem else mavlink.MAV_MISSION_ACCEPTED)]
        return []

    def _count(self, msg, peer, now: float, mission_type: int) -> list:
        if mission_type != MISSION:
            if msg.count == 0:
                return [self._ack(peer, mavlink.MAV_MISSION_ACCEPTED, mission_type)]
            self.notes.append(f"mission type {mission_type} (fence/rally) is not supported")
            return [self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
        if self._another_tool_uploading(peer):
            return [self._ack(peer, mavlink.MAV_MISSION_DENIED)]
        if msg.count > MAX_ITEMS:
            self.notes.append(f"mission of {msg.count} items refused: at most {MAX_ITEMS}")
            return [self._ack(peer, mavlink.MAV_MISSION_NO_SPACE)]
        if msg.count == 0:
            self.upload = None
            problem = self.accept([])
            return [self._ack(peer, mavlink.MAV_MISSION_ERROR if problem else mavlink.MAV_MISSION_ACCEPTED)]
        self.upload = _Transfer(peer, msg.count)
        return [self._request(now)]

    def _request(self, now: float):
        up = self.upload
        up.last_sent = now
        return self.mav.mission_request_int_encode(up.peer[1], up.peer[2], up.next_seq, MISSION), up.peer[0]

    def _item(self, msg, peer, now: float) -> list:
        up = self.upload
        if not self.uploading_from(peer) or getattr(msg, "mission_type", MISSION) != MISSION:
            return []  # a late duplicate of an upload that already ended
        if msg.seq != up.next_seq:
            return [self._request(now)]
        item = item_from_message(msg)
        problem = self.check(item)
        if problem is not None:
            self.upload = None
            self.notes.append(f"mission rejected: item {msg.seq}: {problem[1]}")
            return [self._ack(peer, problem[0])]
        up.items.append(item)
        up.next_seq += 1
        up.tries = 0
        if up.next_seq < up.count:
            return [self._request(now)]
        self.upload = None
        problem = self.accept(up.items)
        if problem is not None:
            self.notes.append(f"mission rejected: {problem}")
            return [self._ack(peer, mavlink.MAV_MISSION_ERROR)]
        return [self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)]

    def poll(self, now: float) -> list:
        """Re-request a missing item or re-send the count after a timeout; give up after the retries."""
        out = []
        up = self.upload
        if up is not None and now - up.last_sent > self.timeout_s:
            if up.tries >= self.retries:
                self.upload = None
                self.notes.append(f"mission upload timed out waiting for item {up.next_seq}; old mission kept")
                out.append(self._ack(up.peer, mavlink.MAV_MISSION_OPERATION_CANCELLED))
            else:
                up.tries += 1
                out.append(self._request(now))
        down = self.download
        if down is not None and now - down.last_sent > self.timeout_s:
            if down.tries >= self.retries or down.next_seq > 0:
                self.download = None  # the ground tool stopped asking: it retries by itself
            else:
                down.tries += 1
                down.last_sent = now
                out.append((self.mav.mission_count_encode(down.peer[1], down.peer[2], down.count, MISSION), down.peer[0]))
        return out
