"""A ground tool's side of MAVLink on pymavlink: connect, missions, arming, modes, progress.

`vectorpilot gcs` and `vectorpilot fly` use it; it speaks to any MAVLink vehicle that follows
the common protocols (PX4-style modes). Every operation has a wall-clock timeout and
retries like MAVSDK's (commands 3 retries after 0.5 s; mission items 5 retries), and a
refusal or timeout is a `GroundError` that says what the vehicle answered.
"""

from __future__ import annotations

import os
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot import signing
from vectorpilot.mission import MissionItem, item_from_message, item_message
from vectorpilot.modes import FlightMode, base_mode

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
COMMAND_RESULTS = {value: entry.name for value, entry in mavlink.enums["MAV_RESULT"].items()}


class GroundError(RuntimeError):
    """The vehicle refused, or did not answer in time; the message says which."""


def mission_result_name(code: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry else f"result {code}"


class GroundStation:
    def __init__(self, url: str = "udpin:127.0.0.1:14550", timeout_s: float = 30.0, signing_key: bytes | None = None):
        os.environ["MAVLINK20"] = "1"  # pymavlink picks MAVLink 1 unless told; signing needs 2, as every current tool speaks
        self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID,
                                               dialect="common", autoreconnect=True)
        if signing_key is not None:
            signing.enable(self.conn.mav, signing_key)
        self.target = (1, 1)
        self.statustext: list[str] = []
        self.alerts: list[str] = []          # the texts of severity CRITICAL or worse
        self._chunks: dict[int, dict[int, str]] = {}
        heartbeat = self.conn.wait_heartbeat(timeout=timeout_s)
        if heartbeat is None:
            raise GroundError(f"no heartbeat on {url} within {timeout_s:g} s")
        self.target = (heartbeat.get_srcSystem(), heartbeat.get_srcComponent())
        self.conn.target_system, self.conn.target_component = self.target

    @property
    def mav(self):
        return self.conn.mav

    def recv(self, types: list[str] | None, timeout_s: float):
        """The next message of one of `types`, keeping STATUSTEXTs; None on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self.conn.recv_match(blocking=True, timeout=min(remaining, 0.1))
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                self._statustext(msg)
            if msg.get_srcSystem() != self.target[0]:
                continue
            if types is None or msg.get_type() in types:
                return msg

    def _statustext(self, msg) -> None:
        """Keep each text whole: MAVLink 2 splits long ones into 50-character chunks sharing an id."""
        if not msg.id:
            text = msg.text
        else:
            parts = self._chunks.setdefault(msg.id, {})
            parts[msg.chunk_seq] = msg.text
            if len(msg.text) == 50:
                return
            text = "".join(parts[i] for i in sorted(self._chunks.pop(msg.id)))
        self.statustext.append(text)
        if msg.severity <= mavutil.mavlink.MAV_SEVERITY_CRITICAL:
            self.alerts.append(text)

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    # -- commands ------------------------------------------------------------------
    def command(self, command: int, *params: float, retries: int = 3, timeout_s: float = 0.5) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        heard = len(self.statustext)
        for attempt in range(retries + 1):
            self.mav.command_long_send(*self.target, command, attempt, *values)
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                ack = self.recv(["COMMAND_ACK"], deadline - time.monotonic())
                if ack is not None and ack.command == command:
                    if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                        return
                    reason = f" ({self.statustext[-1]})" if len(self.statustext) > heard else ""
                    raise GroundError(f"{_command_name(command)}: {COMMAND_RESULTS.get(ack.result, ack.result)}{reason}")
        raise GroundError(f"{_command_name(command)}: no COMMAND_ACK after {retries + 1} tries")

    def arm(self, armed: bool = True, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if armed else 0.0, 21196.0 if force else 0.0)

    def set_mode(self, mode: FlightMode | str) -> None:
        if isinstance(mode, str):
            try:
                mode = FlightMode[mode.upper()]
            except KeyError:
                raise GroundError(f"unknown mode {mode!r} (known: {', '.join(m.name for m in FlightMode)})") from None
        main, sub = mode.value
        self.command(mavlink.MAV_CMD_DO_SET_MODE, float(base_mode(False)), float(main), float(sub))

    def start_mission(self) -> None:
        self.command(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0)

    def wait_armable(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            status = self.recv(["SYS_STATUS"], deadline - time.monotonic())
            if status is not None and status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK:
                return
        raise GroundError(f"the vehicle did not become armable within {timeout_s:g} s")

    # -- missions ------------------------------------------------------------------
    def upload(self, items: list[MissionItem], timeout_s: float = 1.5, retries: int = 5) -> None:
        """The mission protocol's upload; raises with the vehicle's MISSION_ACK result unless ACCEPTED.
        Giving up (no answer, a bad request, Ctrl-C) cancels it on the vehicle with
        MISSION_ACK(OPERATION_CANCELLED), as MAVSDK's cancel_mission_upload, so the vehicle does
        not wait out its retries before another tool may upload."""
        self.mav.mission_count_send(*self.target, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
        tries, heard, ended = 0, len(self.statustext), False
        try:
            while True:
                msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout_s)
                if msg is None:
                    tries += 1
                    if tries > retries:
                        raise GroundError(f"mission upload: no answer after {retries} retries")
                    self.mav.mission_count_send(*self.target, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
                    continue
                if msg.get_type() == "MISSION_ACK":
                    ended = True
                    if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                        return
                    reason = f" ({self.statustext[-1]})" if len(self.statustext) > heard else ""
                    raise GroundError(f"mission upload refused: {mission_result_name(msg.type)}{reason}")
                if not 0 <= msg.seq < len(items):
                    raise GroundError(f"mission upload: the vehicle asked for item {msg.seq} of {len(items)}")
                self.mav.send(item_message(self.mav, items[msg.seq], msg.seq, 0, self.target,
                                           as_int=msg.get_type() == "MISSION_REQUEST_INT"))
        finally:
            if not ended:
                self.mav.mission_ack_send(*self.target, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                          mavlink.MAV_MISSION_TYPE_MISSION)

    def download(self, timeout_s: float = 1.5, retries: int = 5) -> list[MissionItem]:
        count = None
        for _ in range(retries + 1):
            self.mav.mission_request_list_send(*self.target, mavlink.MAV_MISSION_TYPE_MISSION)
            count = self.recv(["MISSION_COUNT"], timeout_s)
            if count is not None:
                break
        if count is None:
            raise GroundError("mission download: no MISSION_COUNT")
        items: list[MissionItem] = []
        while len(items) < count.count:
            for _ in range(retries + 1):
                self.mav.mission_request_int_send(*self.target, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
                msg = self.recv(["MISSION_ITEM_INT"], timeout_s)
                if msg is not None and msg.seq == len(items):
                    items.append(item_from_message(msg))
                    break
            else:
                raise GroundError(f"mission download: item {len(items)} did not come")
        self.mav.mission_ack_send(*self.target, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)
        return items

    def clear(self, timeout_s: float = 1.5) -> None:
        self.mav.mission_clear_all_send(*self.target, mavlink.MAV_MISSION_TYPE_MISSION)
        ack = self.recv(["MISSION_ACK"], timeout_s)
        if ack is None or ack.type != mavlink.MAV_MISSION_ACCEPTED:
            raise GroundError(f"mission clear: {mission_result_name(ack.type) if ack else 'no answer'}")

    def set_parameter(self, name: str, value: float, timeout_s: float = 1.0) -> float:
        for _ in range(3):
            self.mav.param_set_send(*self.target, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
            msg = self.recv(["PARAM_VALUE"], timeout_s)
            if msg is not None and msg.param_id == name:
                return float(msg.param_value)
        raise GroundError(f"parameter {name}: no PARAM_VALUE")


def _command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry else f"command {command}"
