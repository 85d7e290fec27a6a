"""The navigator: flight mode and mission -> the setpoint of this tick (PX4's navigator, in small).

Pure: `update(state, dt)` reads the state and its own memory and returns a `Guidance`
(the setpoint, or None to stay idle on the ground) plus what happened (items reached,
the current item, the mission finished, landed). No I/O and no clock: the flight core
turns them into events for the ground tools and the log.

Far targets are flown through a moving carrot (docs/architecture.md): a point that travels toward
the target at the commanded speed and never leads the vehicle by more than
`carrot_lead_m`, so the policy always sees an error inside the envelope it was trained on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from autopilot.control.carrot import carrot
from vectorpilot.config import param
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.mission import (DO_CHANGE_SPEED, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT,
                                 MissionItem, local_position_m)
from vectorpilot.modes import FlightMode


@dataclasses.dataclass
class NavigatorSettings:
    """The navigator's tunables; each is a ground-settable parameter (see `autopilot.parameters`)."""

    takeoff_altitude_m: float = param(2.0, unit="m", lo=0.5, hi=50.0, doc="takeoff altitude above home", ground="MIS_TAKEOFF_ALT")
    acceptance_radius_m: float = param(0.3, unit="m", lo=0.05, hi=10.0, doc="waypoint acceptance radius (when its param2 is 0)",
                                       ground="NAV_ACC_RAD")
    altitude_acceptance_m: float = param(0.3, unit="m", lo=0.05, hi=10.0, doc="altitude acceptance", ground="NAV_MC_ALT_RAD")
    cruise_speed_mps: float = param(1.5, unit="m/s", lo=0.1, hi=10.0, doc="mission speed", ground="MPC_XY_CRUISE")
    climb_speed_mps: float = param(1.0, unit="m/s", lo=0.1, hi=5.0, doc="takeoff climb speed", ground="MPC_TKO_SPEED")
    land_speed_mps: float = param(0.5, unit="m/s", lo=0.1, hi=3.0, doc="landing descent speed", ground="MPC_LAND_SPEED")
    rtl_altitude_m: float = param(3.0, unit="m", lo=0.5, hi=100.0, doc="return altitude above home", ground="RTL_RETURN_ALT")
    carrot_lead_m: float = param(1.0, unit="m", lo=0.1, hi=1.5, doc="how far the setpoint may lead the vehicle",
                                 ground="NAV_CARROT_LEAD")
    ground_height_m: float = 0.04          # the centre of mass above the ground when landed
    landed_height_m: float = 0.15          # below this, slow and descending = landed
    landed_time_s: float = 0.5


@dataclasses.dataclass
class Guidance:
    """What the navigator decided this tick."""

    setpoint: Setpoint | None                  # None: on the ground, motors idle
    reached: list[int] = dataclasses.field(default_factory=list)
    current_changed: bool = False
    finished: bool = False
    landed_now: bool = False                   # touched down this tick (the loop disarms)
    mode_changed_to: FlightMode | None = None  # the navigator changed mode itself (takeoff done, mission done)


class Navigator:
    """Flight mode, mission progress and the carrot."""

    def __init__(self, settings: NavigatorSettings | None = None, home: GeodeticOrigin | None = None):
        self.settings = settings or NavigatorSettings()
        self.home = home or GeodeticOrigin()
        self.home_m = np.zeros(3)
        self.mode = FlightMode.HOLD
        self.items: list[MissionItem] = []
        self.current = 0
        self.finished = False
        self.landed = True
        self._armed = False
        self._goal: np.ndarray | None = None
        self._carrot: np.ndarray | None = None
        self._speed = self.settings.cruise_speed_mps
        self._hold_until: float | None = None
        self._item_reached = False
        self._landing = False
        self._landed_for = 0.0
        self._pending: Guidance | None = None

    @property
    def landing(self) -> bool:
        """Descending to land: LAND, the end of a return, a mission's land item (EXTENDED_SYS_STATE's LANDING)."""
        return self._landing

    @property
    def taking_off(self) -> bool:
        """Climbing to the takeoff altitude: TAKEOFF, or a mission's takeoff item (EXTENDED_SYS_STATE's TAKEOFF)."""
        if self.mode is FlightMode.TAKEOFF:
            return True
        return self.mode is FlightMode.MISSION and not self.finished and self.current < len(self.items) \
            and self.items[self.current].command == NAV_TAKEOFF and not self._item_reached

    # -- commands from the operator (the loop calls these; each returns an error string or None) --
    def set_mission(self, items: list[MissionItem]) -> None:
        """A new complete mission replaces the old one; progress restarts at item 0."""
        self.items = list(items)
        self.current, self.finished = 0, False
        if self.mode is FlightMode.MISSION:
            self._start_item()

    def set_current(self, seq: int) -> str | None:
        if not 0 <= seq < max(1, len(self.items)):
            return f"item {seq} does not exist (the mission has {len(self.items)})"
        self.current, self.finished = seq, False
        if self.mode is FlightMode.MISSION:
            self._start_item()
        self._events().current_changed = True
        return None

    def set_mode(self, mode: FlightMode, state: VehicleState) -> str | None:
        if mode is FlightMode.MISSION and not self.items:
            return "no mission uploaded"
        if mode is FlightMode.MISSION and self.finished:
            self.current, self.finished = 0, False
            self._events().current_changed = True
        self.mode = mode
        self._carrot = None
        self._landing = False
        here = state.position_m.copy()
        s = self.settings
        if mode in (FlightMode.HOLD, FlightMode.POSCTL):
            self._goal = None if self.landed else here
        elif mode is FlightMode.TAKEOFF:
            self._goal = np.array([here[0], here[1], self.home_m[2] + s.takeoff_altitude_m])
        elif mode is FlightMode.LAND:
            self._begin_landing(here)
        elif mode is FlightMode.RTL:
            self._goal = self._return_altitude(here)
        elif mode is FlightMode.MISSION:
            self._start_item()
        return None

    def goto(self, target_m: np.ndarray) -> None:
        """Hold at `target_m` (DO_REPOSITION, or a scripted hover), flown through the carrot."""
        self.mode = FlightMode.HOLD
        self._landing = False
        self._goal = np.asarray(target_m, dtype=float).copy()

    def arm(self, armed: bool, state: VehicleState) -> None:
        """Arming on the ground sets home to where the vehicle stands (PX4 does the same)."""
        self._armed = armed
        if armed and self.landed:
            self.home_m = np.array([state.position_m[0], state.position_m[1], state.position_m[2] - self.settings.ground_height_m])
        if not armed:
            self._goal = None
            self._carrot = None

    # -- every tick ------------------------------------------------------------
    def update(self, state: VehicleState, dt: float) -> Guidance:
        out = self._events()
        self._pending = None
        here = state.position_m
        if not self._armed:
            self._update_landed(state, dt, descending=True)
            return dataclasses.replace(out, setpoint=None)
        if self.mode is FlightMode.MISSION and not self.finished:
            self._run_mission(state, out)
        elif self.mode is FlightMode.TAKEOFF and self._goal is not None and abs(here[2] - self._goal[2]) < self.settings.altitude_acceptance_m:
            self.mode = out.mode_changed_to = FlightMode.HOLD
        elif self.mode is FlightMode.RTL and not self._landing:
            self._return_home(here)
        if self._update_landed(state, dt, descending=self._landing):
            out.landed_now = True
            self._goal = None
            if self.mode is FlightMode.MISSION and self.items and self.current < len(self.items) \
                    and self.items[self.current].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
                self._item_done(out)
        if self._goal is None:
            return dataclasses.replace(out, setpoint=None if self.landed else Setpoint(position_m=here.copy()))
        if self.landed and self._goal[2] <= here[2] + 0.05:
            return dataclasses.replace(out, setpoint=None)
        speed = self.settings.land_speed_mps if self._landing else self._speed
        return dataclasses.replace(out, setpoint=Setpoint(position_m=self._advance_carrot(here, speed, dt)))

    # -- internals ------------------------------------------------------------
    def _events(self) -> Guidance:
        if self._pending is None:
            self._pending = Guidance(setpoint=None)
        return self._pending

    def _advance_carrot(self, here: np.ndarray, speed: float, dt: float) -> np.ndarray:
        """Move the carrot toward the goal at `speed`, then keep it within the lead of the vehicle."""
        moving = carrot(here if self._carrot is None else self._carrot, self._goal, speed * dt)
        self._carrot = carrot(here, moving, self.settings.carrot_lead_m)
        return self._carrot.copy()

    def _return_altitude(self, here: np.ndarray) -> np.ndarray:
        """Return to launch starts by climbing (never descending) to the return altitude."""
        return np.array([here[0], here[1], max(here[2], self.home_m[2] + self.settings.rtl_altitude_m)])

    def _return_home(self, here: np.ndarray) -> None:
        """Climb, then fly over home at that altitude, then land."""
        s, goal = self.settings, self._goal
        at_altitude = abs(here[2] - goal[2]) < s.altitude_acceptance_m
        if at_altitude and np.linalg.norm(here[:2] - self.home_m[:2]) < s.acceptance_radius_m:
            self._begin_landing(here)
        elif at_altitude:
            self._goal = np.array([self.home_m[0], self.home_m[1], goal[2]])

    def _begin_landing(self, here: np.ndarray) -> None:
        self._landing = True
        self._goal = np.array([here[0], here[1], self.home_m[2] - 0.5])  # below the ground: descend until contact
        self._landed_for = 0.0

    def _update_landed(self, state: VehicleState, dt: float, descending: bool) -> bool:
        """Landed detection; True on the tick of touchdown."""
        s = self.settings
        low = state.position_m[2] - self.home_m[2] < s.landed_height_m and float(np.linalg.norm(state.velocity_mps)) < 0.3
        if not (low and descending):
            self._landed_for = 0.0
            if self.landed and self._armed and state.position_m[2] - self.home_m[2] > s.landed_height_m:
                self.landed = False
            return False
        self._landed_for += dt
        if not self.landed and self._landed_for >= s.landed_time_s:
            self.landed = True
            self._landing = False
            return True
        return False

    def _start_item(self) -> None:
        self._hold_until, self._item_reached, self._landing = None, False, False
        if self.current >= len(self.items):
            return
        item = self.items[self.current]
        here = self._carrot if self._carrot is not None else (self._goal if self._goal is not None else self.home_m)
        if item.command == NAV_RETURN_TO_LAUNCH:
            self._goal = None  # set on the first tick from the current position
        elif item.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_TAKEOFF, NAV_LAND):
            target = local_position_m(item, self.home, here)
            target[2] += self.home_m[2]
            if item.command == NAV_LAND:
                target[2] = np.nan  # descend after reaching the point at the current height
            self._goal = target

    def _run_mission(self, state: VehicleState, out: Guidance) -> None:
        s = self.settings
        here = state.position_m
        for _ in range(len(self.items)):  # non-positional items run in the same tick
            item = self.items[self.current]
            if item.command == DO_CHANGE_SPEED:
                if item.param2 > 0:
                    self._speed = float(item.param2)
                out.reached.append(self.current)
                if not self._item_done(out):
                    return
                continue
            if item.command == NAV_RETURN_TO_LAUNCH:
                if self._goal is None:
                    self._goal = self._return_altitude(here)
                if not self._landing:
                    self._return_home(here)
                return
            if item.command == NAV_LAND:
                if not self._landing:
                    if math.isnan(self._goal[2]):
                        self._goal[2] = here[2]
                    if np.linalg.norm(here[:2] - self._goal[:2]) < s.acceptance_radius_m:
                        self._begin_landing(np.array([self._goal[0], self._goal[1], here[2]]))
                return
            if not self._item_reached:
                radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0 else s.acceptance_radius_m
                if item.command == NAV_TAKEOFF:
                    reached = abs(here[2] - self._goal[2]) < s.altitude_acceptance_m
                else:
                    reached = float(np.linalg.norm(here - self._goal)) < radius
                if not reached:
                    return
                self._item_reached = True
                self._hold_until = state.time_s + (item.param1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0)
                out.reached.append(self.current)
            if state.time_s < self._hold_until:
                return
            if not self._item_done(out):
                return

    def _item_done(self, out: Guidance) -> bool:
        """Move to the next item; False when the mission waits (end, or autocontinue off)."""
        item = self.items[self.current]
        if item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) and self.current not in out.reached:
            out.reached.append(self.current)
        if self.current + 1 >= len(self.items):
            self.finished = out.finished = True
            if not self.landed:
                self.mode = out.mode_changed_to = FlightMode.HOLD
            return False
        if not item.autocontinue:
            return False
        self.current += 1
        out.current_changed = True
        self._start_item()
        return True
