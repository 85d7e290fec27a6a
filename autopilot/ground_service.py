"""The ground side: the MAVLink conversation with ground tools, served within a time budget.

It turns the flight core's events into what ground tools read (STATUSTEXT, chunked;
MISSION_ITEM_REACHED; MISSION_CURRENT; CURRENT_MODE on every change of mode and with every
HEARTBEAT) and writes every event to the flight log; it sends the telemetry streams when
they are due, from the flight core's snapshot with the landed state's phase, the geofence's
state and the mode last asked for (`status()`); it answers commands and parameters
(`autopilot.command_handlers`) and runs the mission protocol, storing an accepted mission
before the flight core flies it. It reaches the flight core only through its public API.

The ground link gets a quarter of the loop's wall time (`GROUND_SHARE`, as a token bucket),
one datagram per sender in turn, so a flooding ground station is shed instead of starving
control or the other ground tools (ArduPilot's `GCS_MAVLINK::update_receive(max_time_us)`
bounds its receive the same way).
"""

from __future__ import annotations

import select
import time

from pymavlink.dialects.v20 import common as mavlink

from autopilot.command_handlers import CommandHandler
from autopilot.flight_core import FlightCore
from autopilot.ground_port import GroundPort
from autopilot.log_writer import FlightLog
from autopilot.mission_protocol import MissionProtocol
from autopilot.mission_store import MissionStore
from autopilot.parameters import ParameterTable
from autopilot.statustext import StatusTextChunker
from autopilot.telemetry import STREAMS, VehicleStatus, current_mode, encode_mission_current
from autopilot.telemetry_schedule import TelemetrySchedule
from vectorpilot.events import Event, EventKind, Severity
from vectorpilot.mission import check_item
from vectorpilot.modes import FlightMode
from vectorpilot.timing import TimeBudget

GROUND_SHARE = 0.25      # the ground link may use a quarter of the loop's wall time, averaged ...
GROUND_BURST_S = 0.005   # ... and at most 5 ms at once: a flooding ground station cannot starve control
GROUND_SLICE_S = 0.001   # once it has used its time, it waits for this much again before serving
MISSION_TIMEOUT_POLL_S = 0.05
HEARTBEAT_WALL_S = 1.0   # a heartbeat on the wall clock too, so tools stay connected while the simulator is slow
SIGNATURE_NOTE_S = 5.0   # rejected unsigned messages are reported at most this often
HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT


class GroundService:
    def __init__(self, core: FlightCore, port: GroundPort, parameters: ParameterTable, store: MissionStore,
                 log: FlightLog | None = None):
        self.core, self.port, self.mav = core, port, port.mav
        self.parameters, self.store, self.log = parameters, store, log
        self.telemetry = TelemetrySchedule()
        self.mission_protocol = MissionProtocol(self.mav, lambda: core.navigator.items, lambda: core.navigator.current,
                                                lambda item: check_item(item, core.origin, core.failsafe.settings.fence),
                                                self._accept_mission)
        self.commands = CommandHandler(core, self)
        self.budget = TimeBudget(GROUND_SHARE, GROUND_BURST_S, time.monotonic(), slice_s=GROUND_SLICE_S)
        self.statustext = StatusTextChunker()
        self.said: list[Event] = []          # every operator text so far (the process prints them at start)
        self._texts: list[Event] = []        # operator texts waiting to go out
        self._last_heartbeat_wall = 0.0
        self._last_mission_poll = 0.0
        self._rejected_reported, self._rejected_said_wall = 0, 0.0
        self.intended_mode = None            # the mode last asked for, kept when a failsafe leaves it (CURRENT_MODE)

    # -- events out --------------------------------------------------------------------
    def publish(self, events: list[Event]) -> None:
        """Each event into the log, and to the ground tools as the messages they read for it
        (texts wait for `flush()`, so a tick's go out together after its telemetry)."""
        reaction = None   # the mode a failsafe or actuator reaction is switching to
        for event in events:
            if self.log:
                self.log.event(event)
            if event.kind in (EventKind.FAILSAFE, EventKind.ACTUATOR):
                reaction = event.fields.get("mode") or event.fields.get("action")
            elif event.kind is EventKind.MODE:
                if event.fields.get("mode") != reaction:
                    self.intended_mode = FlightMode[event.fields["mode"]]
                self.port.send(current_mode(self.mav, self.status()))
            if event.kind is EventKind.ITEM_REACHED:
                self.port.send(self.mav.mission_item_reached_encode(event.fields["seq"]))
            elif event.kind is EventKind.MISSION and event.fields.get("change") == "current":
                self.port.send(self.mission_current())
            if event.for_operator:
                self._texts.append(event)
                self.said.append(event)

    def say(self, text: str, severity: Severity = Severity.INFO, kind: EventKind = EventKind.NOTE, **fields) -> None:
        """An event of the ground side itself (a refused command, a bad parameter)."""
        self.publish([Event(kind, text, severity, fields)])

    def flush(self) -> None:
        """The flight core's new events, then every waiting text, out now."""
        self.publish(self.core.take_events())
        for event in self._texts:
            for message in self.statustext.encode(self.mav, int(event.severity), event.text):
                self.port.send(message)
        self._texts.clear()

    def status(self) -> VehicleStatus:
        """The flight core's snapshot, with what the ground side reports beside it: the landed
        state's phase, the geofence's state and the mode last asked for."""
        core = self.core
        status = core.status()
        fence = core.failsafe.settings.fence
        status.taking_off, status.landing = core.navigator.taking_off, core.navigator.landing
        status.fence_enabled = fence.max_horizontal_m > 0 or fence.max_altitude_m > 0
        status.fence_breached = core.failsafe.outside_fence
        status.intended_mode = self.intended_mode
        return status

    def mission_current(self):
        core = self.core
        return encode_mission_current(self.mav, core.navigator.current, len(core.navigator.items), core.mission_state())

    def send_telemetry(self, time_s: float) -> None:
        """The streams due at `time_s` (simulated), from one status snapshot."""
        due = self.telemetry.due(time_s)
        if not due:
            return
        status = self.status()
        for msg_id in due:
            if msg_id == HEARTBEAT:
                self._heartbeat(status)
            else:
                self.port.send(STREAMS[msg_id][0](self.mav, status))

    def _heartbeat(self, status) -> None:
        """HEARTBEAT and CURRENT_MODE beside it, from the stream or the wall clock."""
        self._last_heartbeat_wall = time.monotonic()
        self.port.send(STREAMS[HEARTBEAT][0](self.mav, status))
        self.port.send(current_mode(self.mav, status))

    @property
    def heard_s(self) -> float | None:
        """When a ground tool was last heard (monotonic), or None if none ever was."""
        return max(self.port.peers.values()) if self.port.peers else None

    # -- serving -----------------------------------------------------------------------
    def serve(self, now: float) -> None:
        """Ground messages for as long as the time budget allows, then the ground side's timers."""
        if self.budget.wait_s(now) == 0:
            until = now + self.budget.credit_s
            self.commands.send_queued_parameters(until=until)
            for msg, sender in self.port.receive(now, until=until):
                try:
                    self._handle(msg, sender, now)
                except Exception as exc:  # noqa: BLE001 - one bad message must never stop the flight
                    self.port.malformed += 1
                    self.say(f"ignored a {msg.get_type()}: {type(exc).__name__}: {exc}", Severity.WARNING)
            self.budget.spend(time.monotonic() - now, time.monotonic())
        if self.timers_due(now):
            self._last_mission_poll = now
            for reply, address in self.mission_protocol.poll(now):
                self.port.send(reply, address)
        self._mission_notes()
        self.core.check_failsafes(now, self.heard_s)
        rejected = self.port.rejected_unsigned
        if rejected > self._rejected_reported and now - self._rejected_said_wall > SIGNATURE_NOTE_S:
            self.say(f"rejected {rejected - self._rejected_reported} messages without a valid signature", Severity.WARNING,
                     EventKind.LINK, link="ground", state="unsigned rejected", count=rejected - self._rejected_reported)
            self._rejected_reported, self._rejected_said_wall = rejected, now
        if self.core.frame is not None and now - self._last_heartbeat_wall > HEARTBEAT_WALL_S:
            self._heartbeat(self.status())
        self.flush()

    def work_queued(self) -> bool:
        """Ground work already taken in: datagrams in the port's queues, parameter values to send."""
        return bool(self.port.queued or self.commands.parameters_to_send)

    def timers_due(self, now: float) -> bool:
        return now - self._last_mission_poll > MISSION_TIMEOUT_POLL_S

    def backlog_due(self, now: float) -> bool:
        """Serve after a tick when the timers are due, or messages wait and there is time left
        (a non-blocking look at the socket)."""
        if self.timers_due(now):
            return True
        if self.budget.wait_s(now) > 0:
            return False
        return bool(self.work_queued() or select.select([self.port.sock], [], [], 0)[0])

    def _mission_notes(self) -> None:
        for note in self.mission_protocol.notes:
            self.say(note, Severity.WARNING, EventKind.MISSION, change="refused")
        self.mission_protocol.notes.clear()

    def _handle(self, msg, sender, now: float) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.port.system_id):
            return
        peer = (sender, msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind.startswith("MISSION_") and kind != "MISSION_CURRENT":
            replies = self.mission_protocol.handle(msg, peer, now)
            self._mission_notes()
            self.flush()  # the reason before the MISSION_ACK that carries its code
            for reply, address in replies:
                self.port.send(reply, address)
            if kind == "MISSION_SET_CURRENT":
                self.core.set_current(msg.seq)
                self.flush()
        else:
            self.commands.handle(msg, peer)

    def _accept_mission(self, items) -> str | None:
        """A complete upload: stored first (an acknowledged mission survives a restart), then flown."""
        try:
            self.store.save(items)
        except OSError as exc:
            return f"could not store the mission ({exc})"
        self.core.set_mission(items)
        if self.log:
            self.log.mission(items, self.core.origin)
        return None
