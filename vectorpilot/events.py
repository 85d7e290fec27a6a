"""What happened in a flight, as typed events: one definition for the log, the ground link and replay.

An event has a kind from a closed set, a severity (MAVLink's MAV_SEVERITY numbering), the
operator's sentence and the fields a program reads. The autopilot's flight core, ground
side and process shell emit them; the ground link turns them into STATUSTEXT,
MISSION_ITEM_REACHED and MISSION_CURRENT; the log keeps them on /events; replay counts them
by kind and reads their fields, never their text (rewording a sentence changes no figure).
"""

from __future__ import annotations

import dataclasses
import enum


class EventKind(str, enum.Enum):
    ARMING = "arming"                # fields: armed
    MODE = "mode"                    # fields: mode
    CONTROLLER = "controller"        # a controller switch; fields: controller, reason, deadline_missed
    ITEM_REACHED = "item_reached"    # fields: seq
    MISSION = "mission"              # fields: change ("accepted", "cleared", "current", "finished"), and seq or items
    LANDED = "landed"
    FAILSAFE = "failsafe"            # fields: mode (the action, or None to warn)
    ACTUATOR = "actuator"            # an actuator that does not deliver; fields: actuator, can_fly_on, action
    LINK = "link"                    # fields: link ("simulator" or "ground"), state
    PARAMETER = "parameter"          # fields: name, value (None when refused)
    COMMAND = "command"              # a command or request refused; fields: command
    NOTE = "note"                    # anything else the operator should read


class Severity(enum.IntEnum):
    """MAVLink's MAV_SEVERITY: lower is worse."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


# foxglove.Log's levels (its Log panel filters by them)
LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4


@dataclasses.dataclass(frozen=True, slots=True)
class Event:
    kind: EventKind
    text: str
    severity: Severity = Severity.INFO
    fields: dict = dataclasses.field(default_factory=dict)

    @property
    def for_operator(self) -> bool:
        """Sent to ground tools as STATUSTEXT (DEBUG events are for the log only, as PX4 keeps them)."""
        return self.severity < Severity.DEBUG

    @property
    def log_level(self) -> int:
        if self.severity <= Severity.ERROR:
            return LOG_ERROR
        return LOG_WARNING if self.severity <= Severity.WARNING else LOG_INFO
