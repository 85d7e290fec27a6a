"""Ground-tool commands and parameters: COMMAND_LONG / COMMAND_INT -> COMMAND_ACK, PARAM_* -> PARAM_VALUE.

Every command gets an answer: ACCEPTED, DENIED or TEMPORARILY_REJECTED with a STATUSTEXT
saying why, or UNSUPPORTED for a command this autopilot does not implement - never
silence. Repeated commands (MAVSDK retries after 0.5 s) are idempotent. A parameter list
is queued and sent a few values at a time within the ground link's time budget (as PX4
streams it), so a request for all of them never holds up a control tick.
"""

from __future__ import annotations

import math
import time
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from autopilot.parameters import ParameterError
from autopilot.telemetry import ON_REQUEST, STREAMS, autopilot_version
from vectorpilot.modes import FlightMode

FORCE_ARM_MAGIC = 21196
PARAMETER_LISTS_QUEUED = 16   # whole parameter lists waiting to be sent, at most
ACCEPTED, TEMPORARILY_REJECTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED
UNSUPPORTED, FAILED = mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_FAILED


class CommandHandler:
    def __init__(self, autopilot):
        self.ap = autopilot
        self.parameters_to_send: deque[tuple[str, tuple]] = deque()   # (name, address) of PARAM_REQUEST_LISTs
        self.handlers = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mavlink.MAV_CMD_NAV_LAND: lambda p: self._mode(FlightMode.LAND),
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._mode(FlightMode.RTL),
            mavlink.MAV_CMD_NAV_LOITER_UNLIM: lambda p: self._mode(FlightMode.HOLD),
            mavlink.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            mavlink.MAV_CMD_MISSION_START: self._mission_start,
            mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self._send(autopilot_version),
        }

    def handle(self, msg, peer) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, peer)
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._parameter(msg, peer)
        elif kind == "SET_MODE":
            mode = FlightMode.from_custom_mode(msg.custom_mode)
            if mode is None:
                self.ap.say(f"SET_MODE: custom mode {msg.custom_mode:#x} is not a mode this autopilot flies")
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
        elif self.ap.frame is None and msg.command not in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                           mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            self.ap.say("not ready: no data from the simulator yet", mavlink.MAV_SEVERITY_WARNING)
            result = TEMPORARILY_REJECTED
        else:
            try:
                result = handler(params)
            except (ValueError, OverflowError) as exc:  # a parameter no handler foresaw: refuse, keep flying
                self.ap.say(f"{msg.get_type()} {msg.command}: {exc}", mavlink.MAV_SEVERITY_WARNING)
                result = FAILED
        self.ap._flush_statustext()  # the reason first, so a tool that shows it with the ACK has it
        self.ap.gcs.send(self.ap.mav.command_ack_encode(msg.command, result, 0, 0, peer[1], peer[2]), peer[0])

    def _send(self, encoder) -> int:
        if self.ap.frame is None and encoder is not autopilot_version:
            return TEMPORARILY_REJECTED
        self.ap.gcs.send(encoder(self.ap.mav, self.ap.status() if self.ap.frame is not None else None))
        return ACCEPTED

    def _arm_disarm(self, p) -> int:
        ap = self.ap
        force = _whole(p[1]) == FORCE_ARM_MAGIC
        if _whole(p[0], -1) == 1:
            if ap.armed:
                return ACCEPTED
            problem = ap.preflight_problem()
            if problem and not force:
                ap.say(f"arming denied: {problem}", mavlink.MAV_SEVERITY_CRITICAL)
                return DENIED
            ap.arm(True)
            return ACCEPTED
        if _whole(p[0], -1) == 0:
            if not ap.armed:
                return ACCEPTED
            if not ap.navigator.landed and not force:
                ap.say("disarming denied: in the air (land first, or force)", mavlink.MAV_SEVERITY_CRITICAL)
                return DENIED
            ap.arm(False)
            return ACCEPTED
        return DENIED

    def _takeoff(self, p) -> int:
        ap = self.ap
        if not ap.armed:
            ap.say("takeoff denied: not armed", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        if math.isfinite(p[6]) and p[6] != 0:  # PX4: param7 is the altitude above mean sea level
            height = p[6] - ap.origin.altitude_m
            try:
                ap.parameters.set("MIS_TAKEOFF_ALT", height)
            except ParameterError as exc:
                ap.say(f"takeoff denied: {exc}", mavlink.MAV_SEVERITY_WARNING)
                return DENIED
        return self._mode(FlightMode.TAKEOFF)

    def _mode(self, mode: FlightMode) -> int:
        if self.ap.navigator.mode is mode and mode is not FlightMode.MISSION:
            return ACCEPTED
        problem = self.ap.set_mode(mode)
        if problem:
            self.ap.say(f"mode {mode.name} denied: {problem}", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        return ACCEPTED

    def _do_set_mode(self, p) -> int:
        if not _whole(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ap.say("DO_SET_MODE needs custom modes (PX4 main/sub mode in param2/3)", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        mode = FlightMode.from_px4(_whole(p[1]), _whole(p[2]))
        if mode is None:
            self.ap.say(f"mode {_whole(p[1])}/{_whole(p[2])} is not one this autopilot flies "
                        f"({', '.join(m.name for m in FlightMode)})", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        if mode is FlightMode.MISSION and self.ap.navigator.mode is FlightMode.MISSION:
            return ACCEPTED
        return self._mode(mode)

    def _mission_start(self, p) -> int:
        first = _whole(p[0])
        if first and self.ap.navigator.set_current(first) is not None:
            return DENIED
        if self.ap.navigator.mode is FlightMode.MISSION and not self.ap.navigator.finished:
            return ACCEPTED
        return self._mode(FlightMode.MISSION)

    def _set_current(self, p) -> int:
        problem = self.ap.navigator.set_current(_whole(p[0], -1))
        if problem:
            self.ap.say(f"set current denied: {problem}", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        self.ap.gcs.send(self.ap._mission_current())
        return ACCEPTED

    def _set_interval(self, p) -> int:
        msg_id, interval_us = _whole(p[0], -1), p[1]
        if not math.isfinite(interval_us):
            return DENIED
        if msg_id not in STREAMS:
            return UNSUPPORTED
        if interval_us == 0:
            self.ap.intervals[msg_id] = STREAMS[msg_id][1]
        elif interval_us < 0:
            self.ap.intervals[msg_id] = 0.0  # off
        else:
            self.ap.intervals[msg_id] = max(interval_us * 1e-6, 0.01)
        self.ap._next_due[msg_id] = 0.0
        return ACCEPTED

    def _request_message(self, p) -> int:
        encoder = ON_REQUEST.get(_whole(p[0], -1))
        if encoder is None:
            return UNSUPPORTED
        return self._send(encoder)

    # -- parameters ------------------------------------------------------------------
    def send_queued_parameters(self, until: float) -> None:
        """Queued PARAM_VALUEs, until time.monotonic() reaches `until`."""
        while self.parameters_to_send and time.monotonic() < until:
            name, address = self.parameters_to_send.popleft()
            self.ap.gcs.send(self._param_value(name), address)

    def _param_value(self, name: str):
        table = self.ap.parameters
        return self.ap.mav.param_value_encode(name.encode(), table.get(name).get(), mavlink.MAV_PARAM_TYPE_REAL32,
                                              len(table), table.index(name))

    def _parameter(self, msg, peer) -> None:
        table, ap = self.ap.parameters, self.ap
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            address = peer[0]
            waiting = [entry for entry in self.parameters_to_send if entry[1] != address]  # a repeated request restarts
            queue = waiting + [(name, address) for name in table.names()]
            limit = PARAMETER_LISTS_QUEUED * len(table)
            ap.gcs.shed += max(len(queue) - limit, 0)   # many peers asking at once: the oldest requests go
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
                ap.gcs.send(self._param_value(name), peer[0])
            return
        if name not in table.names():
            ap.say(f"PARAM_SET: no parameter {name!r}", mavlink.MAV_SEVERITY_WARNING)
            return
        try:
            table.set(name, float(msg.param_value))
            ap.say(f"{name} = {table.get(name).get():g}")
        except ParameterError as exc:
            ap.say(f"PARAM_SET refused: {exc}", mavlink.MAV_SEVERITY_WARNING)
        except OSError as exc:
            ap.say(f"{name} set but not saved: {exc}", mavlink.MAV_SEVERITY_WARNING)
        ap.gcs.send(self._param_value(name))  # the current value, to every ground tool


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]


def _whole(value: float, default: int = 0) -> int:
    """A command parameter as an integer; NaN (MAVLink's "unused") and non-integers give `default`."""
    if not math.isfinite(value) or value != int(value):
        return default
    return int(value)
