"""Ground-tool commands and parameters: COMMAND_LONG / COMMAND_INT -> COMMAND_ACK, PARAM_* -> PARAM_VALUE.

Every command gets an answer: ACCEPTED, DENIED or TEMPORARILY_REJECTED with a STATUSTEXT
saying why, or UNSUPPORTED for a command this autopilot does not implement - never
silence. MAV_CMD_REQUEST_MESSAGE answers what QGroundControl asks for at connect (the
message, then the ACK, as PX4 does): AUTOPILOT_VERSION, PROTOCOL_VERSION, AVAILABLE_MODES
(param2 0 for all, else the mode's index), CURRENT_MODE, HOME_POSITION and every stream;
COMPONENT_METADATA and COMPONENT_INFORMATION get UNSUPPORTED (no metadata files to serve),
so QGroundControl moves on at once. MAVLink FTP gets its NAK (`autopilot.ftp`). Repeated commands (MAVSDK retries after 0.5 s) are idempotent. A parameter list
is queued and sent a few values at a time within the ground link's time budget (as PX4
streams it), so a request for all of them never holds up a control tick.
"""

from __future__ import annotations

import math
import time
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from autopilot import ftp
from autopilot.connect_messages import MSG_ID_AVAILABLE_MODES
from autopilot.parameters import ParameterError
from autopilot.telemetry import (MODES, ON_REQUEST, STREAMS, WITHOUT_STATUS, autopilot_version, available_modes,
                                 home_position, protocol_version)
from vectorpilot.events import EventKind, Severity
from vectorpilot.mission import CONDITION_YAW, FRAME_MISSION, MissionItem, check_item
from vectorpilot.modes import FlightMode, from_standard_mode

FORCE_ARM_MAGIC = 21196
PARAMETER_LISTS_QUEUED = 16   # whole parameter lists waiting to be sent, at most
ACCEPTED, TEMPORARILY_REJECTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED
UNSUPPORTED, FAILED = mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_FAILED
BEFORE_FIRST_FRAME = (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,   # answered before
                      mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION)  # sim data


class CommandHandler:
    """Answers commands and parameters through the flight core's public API; replies go out
    through the ground service."""

    def __init__(self, core, ground):
        self.core, self.ground = core, ground
        self.parameters_to_send: deque[tuple[str, tuple]] = deque()   # (name, address) of PARAM_REQUEST_LISTs
        self.handlers = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mavlink.MAV_CMD_NAV_LAND: lambda p: self._facing(p[3], self._mode(FlightMode.LAND)),
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._mode(FlightMode.RTL),
            mavlink.MAV_CMD_NAV_LOITER_UNLIM: lambda p: self._facing(p[3], self._mode(FlightMode.HOLD)),
            mavlink.MAV_CMD_CONDITION_YAW: self._condition_yaw,
            mavlink.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            mavlink.MAV_CMD_MISSION_START: self._mission_start,
            mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self._send(autopilot_version),
            mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: lambda p: self._send(protocol_version),
            mavlink.MAV_CMD_GET_HOME_POSITION: lambda p: self._send(home_position),
            mavlink.MAV_CMD_DO_SET_STANDARD_MODE: self._set_standard_mode,
        }

    def handle(self, msg, peer) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, peer)
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._parameter(msg, peer)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ground.port.send(ftp.nak(self.ground.mav, msg), peer[0])
        elif kind == "SET_MODE":
            mode = FlightMode.from_custom_mode(msg.custom_mode)
            if mode is None:
                self.ground.say(f"SET_MODE: custom mode {msg.custom_mode:#x} is not a mode this autopilot flies",
                                kind=EventKind.COMMAND, command="SET_MODE")
            else:
                self._mode(mode)

    def _command(self, msg, peer) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            params += [msg.x * 1e-7, msg.y * 1e-7, msg.z]
        else:
            params += [msg.param5, msg.param6, msg.param7]
        handler = self.handlers.get(msg.command)
        if handler is None:
            result = UNSUPPORTED
        elif self.core.frame is None and msg.command not in BEFORE_FIRST_FRAME:
            self.ground.say("not ready: no data from the simulator yet", Severity.WARNING, EventKind.COMMAND, command=msg.command)
            result = TEMPORARILY_REJECTED
        else:
            try:
                result = handler(params)
            except (ValueError, OverflowError) as exc:  # a parameter no handler foresaw: refuse, keep flying
                self.ground.say(f"{msg.get_type()} {msg.command}: {exc}", Severity.WARNING, EventKind.COMMAND, command=msg.command)
                result = FAILED
        self.ground.flush()  # the reason first, so a tool that shows it with the ACK has it
        self.ground.port.send(self.ground.mav.command_ack_encode(msg.command, result, 0, 0, peer[1], peer[2]), peer[0])

    def _send(self, encoder) -> int:
        if self.core.frame is None and encoder not in WITHOUT_STATUS:
            return TEMPORARILY_REJECTED
        self.ground.port.send(encoder(self.ground.mav, self.ground.status() if self.core.frame is not None else None))
        return ACCEPTED

    def _arm_disarm(self, p) -> int:
        core = self.core
        force = _whole(p[1]) == FORCE_ARM_MAGIC
        if _whole(p[0], -1) == 1:
            if core.armed:
                return ACCEPTED
            problem = core.preflight_problem()
            if problem and not force:
                self._refused(f"arming denied: {problem}", Severity.CRITICAL)
                return DENIED
            core.arm(True)
            return ACCEPTED
        if _whole(p[0], -1) == 0:
            if not core.armed:
                return ACCEPTED
            if not core.navigator.landed and not force:
                self._refused("disarming denied: in the air (land first, or force)", Severity.CRITICAL)
                return DENIED
            core.arm(False)
            return ACCEPTED
        return DENIED

    def _takeoff(self, p) -> int:
        if not self.core.armed:
            self._refused("takeoff denied: not armed")
            return DENIED
        if math.isfinite(p[6]) and p[6] != 0:  # PX4: param7 is the altitude above mean sea level
            height = p[6] - self.core.origin.altitude_m
            try:
                self.ground.parameters.set("MIS_TAKEOFF_ALT", height)
            except ParameterError as exc:
                self._refused(f"takeoff denied: {exc}")
                return DENIED
        return self._facing(p[3], self._mode(FlightMode.TAKEOFF))

    def _facing(self, heading_deg: float, result: int) -> int:
        """After an accepted TAKEOFF, LAND or LOITER_UNLIM: face its param4 (a heading in degrees; NaN keeps the heading)."""
        if result == ACCEPTED and self.core.armed and math.isfinite(heading_deg):
            self.core.navigator.condition_yaw(heading_deg)
        return result

    def _condition_yaw(self, p) -> int:
        problem = check_item(MissionItem(CONDITION_YAW, FRAME_MISSION, *p[:4]), self.core.origin)
        if problem is not None:
            self._refused(problem[1])
            return DENIED
        if not self.core.armed:
            self._refused("CONDITION_YAW denied: not armed")
            return DENIED
        self.core.navigator.condition_yaw(p[0], p[1], int(p[2]), bool(p[3]))
        return ACCEPTED

    def _mode(self, mode: FlightMode) -> int:
        """Enter `mode`; being in it already is enough, except for a mission (it restarts when
        finished) and a takeoff (a vehicle disarmed mid-climb, as by a simulator restart, climbs again)."""
        if self.core.navigator.mode is mode and mode not in (FlightMode.MISSION, FlightMode.TAKEOFF):
            return ACCEPTED
        problem = self.core.set_mode(mode)
        if problem:
            self._refused(f"mode {mode.name} denied: {problem}")
            return DENIED
        return ACCEPTED

    def _do_set_mode(self, p) -> int:
        if not _whole(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._refused("DO_SET_MODE needs custom modes (PX4 main/sub mode in param2/3)")
            return DENIED
        mode = FlightMode.from_px4(_whole(p[1]), _whole(p[2]))
        if mode is None:
            self._refused(f"mode {_whole(p[1])}/{_whole(p[2])} is not one this autopilot flies "
                          f"({', '.join(m.name for m in FlightMode)})")
            return DENIED
        if mode is FlightMode.MISSION and self.core.navigator.mode is FlightMode.MISSION:
            return ACCEPTED
        return self._mode(mode)

    def _mission_start(self, p) -> int:
        first = _whole(p[0])
        if first and self.core.set_current(first) is not None:
            return DENIED
        if self.core.navigator.mode is FlightMode.MISSION and not self.core.navigator.finished:
            return ACCEPTED
        return self._mode(FlightMode.MISSION)

    def _set_current(self, p) -> int:
        problem = self.core.set_current(_whole(p[0], -1))
        if problem:
            self._refused(f"set current denied: {problem}")
            return DENIED
        return ACCEPTED

    def _set_interval(self, p) -> int:
        msg_id, interval_us = _whole(p[0], -1), p[1]
        if not math.isfinite(interval_us):
            return DENIED
        if msg_id not in STREAMS:
            return UNSUPPORTED
        self.ground.telemetry.set_interval(msg_id, interval_us)
        return ACCEPTED

    def _request_message(self, p) -> int:
        if _whole(p[0], -1) == MSG_ID_AVAILABLE_MODES:
            return self._available_modes(_whole(p[1]))
        encoder = ON_REQUEST.get(_whole(p[0], -1))
        if encoder is None:
            return UNSUPPORTED
        return self._send(encoder)

    def _available_modes(self, index: int) -> int:
        """AVAILABLE_MODES: index 0 all of them, 1 to the number of modes that one (QGroundControl asks one by one)."""
        if not 0 <= index <= len(MODES):
            self._refused(f"AVAILABLE_MODES: no mode {index} (modes 1 to {len(MODES)}, or 0 for all)")
            return DENIED
        for i in [index] if index else range(1, len(MODES) + 1):
            self.ground.port.send(available_modes(self.ground.mav, i))
        return ACCEPTED

    def _set_standard_mode(self, p) -> int:
        mode = from_standard_mode(_whole(p[0], -1))
        if mode is None:
            self._refused(f"standard mode {_whole(p[0], -1)} is not one this autopilot flies (AVAILABLE_MODES lists them)")
            return FAILED
        return self._mode(mode)

    def _refused(self, text: str, severity: Severity = Severity.WARNING) -> None:
        self.ground.say(text, severity, EventKind.COMMAND)

    # -- parameters ------------------------------------------------------------------
    def send_queued_parameters(self, until: float) -> None:
        """Queued PARAM_VALUEs, until time.monotonic() reaches `until`."""
        while self.parameters_to_send and time.monotonic() < until:
            name, address = self.parameters_to_send.popleft()
            self.ground.port.send(self._param_value(name), address)

    def _param_value(self, name: str):
        table = self.ground.parameters
        return self.ground.mav.param_value_encode(name.encode(), table.get(name).get(), mavlink.MAV_PARAM_TYPE_REAL32,
                                              len(table), table.index(name))

    def _parameter(self, msg, peer) -> None:
        table, ground = self.ground.parameters, self.ground
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            address = peer[0]
            waiting = [entry for entry in self.parameters_to_send if entry[1] != address]  # a repeated request restarts
            queue = waiting + [(name, address) for name in table.names()]
            limit = PARAMETER_LISTS_QUEUED * len(table)
            ground.port.count_shed(len(queue) - limit)   # many peers asking at once: the oldest requests go
            self.parameters_to_send = deque(queue[-limit:])
            return
        name = _param_name(msg.param_id)
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                names = table.names()
                if msg.param_index >= len(names):
                    return  # the spec: no such parameter, no answer
                name = names[msg.param_index]
            if name in table.names():
                ground.port.send(self._param_value(name), peer[0])
            return
        if name not in table.names():
            ground.say(f"PARAM_SET: no parameter {name!r}", Severity.WARNING, EventKind.PARAMETER, name=name, value=None)
            return
        try:
            table.set(name, float(msg.param_value))
            value = table.get(name).get()
            ground.say(f"{name} = {value:g}", Severity.INFO, EventKind.PARAMETER, name=name, value=value)
        except ParameterError as exc:
            ground.say(f"PARAM_SET refused: {exc}", Severity.WARNING, EventKind.PARAMETER, name=name, value=None)
        except OSError as exc:
            ground.say(f"{name} set but not saved: {exc}", Severity.WARNING, EventKind.PARAMETER, name=name,
                       value=table.get(name).get())
        ground.port.send(self._param_value(name))  # the current value, to every ground tool


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]


def _whole(value: float, default: int = 0) -> int:
    """A command parameter as an integer; NaN (MAVLink's "unused") and non-integers give `default`."""
    if not math.isfinite(value) or value != int(value):
        return default
    return int(value)
