"""The navigator: flight mode and mission -> the setpoint of this tick (PX4's navigator, in small).

Pure: `update(state, dt)` reads the state and its own memory and returns a `Guidance`
(the setpoint, or None to stay idle on the ground) plus what happened (items reached,
the current item, the mission finished, landed). No I/O and no clock: the flight core
turns them into events for the ground tools and the log.

Far targets are flown through a moving carrot (docs/architecture.md): a point that travels toward
the target at the commanded speed and never leads the vehicle by more than
`carrot_lead_m`, so the policy always sees an error inside the envelope it was trained on.

The setpoint's heading (its yaw: internal frame, 0 = east, counter-clockwise) turns at most
`yaw_rate_max_rads` toward a target (PX4's MPC_YAWRAUTO_MAX), starting from the vehicle's
heading at arming. The target comes from the mission (param4 of a waypoint, takeoff or land;
CONDITION_YAW), a command, or, where an item leaves it NaN, from the heading mode
(MPC_YAW_MODE, PX4's values). HOLD, POSCTL, TAKEOFF and LAND keep the target they find; a
return faces home on its way back (PX4's RTL). A waypoint with a heading of its own starts its
hold once the vehicle faces it within MIS_YAW_ERR (PX4's heading acceptance; MIS_YAW_TMT
bounds the wait). A takeoff climbs at MPC_TKO_SPEED.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from autopilot.control.carrot import carrot
from vectorpilot.config import param
from vectorpilot.frames import GeodeticOrigin, yaw_from_heading_deg
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.mission import (CONDITION_YAW, DO_CHANGE_SPEED, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF,
                                 NAV_WAYPOINT, POSITIONAL, MissionItem, item_heading_deg, local_position_m)
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import yaw_error_rad, yaw_of
from vectorpilot.small_vectors import distance, norm

# MPC_YAW_MODE: the heading of an item whose param4 is NaN (PX4's values)
YAW_TOWARD_WAYPOINT, YAW_TOWARD_HOME, YAW_AWAY_FROM_HOME, YAW_ALONG_TRAJECTORY, YAW_WAYPOINT_FIRST, YAW_FIXED = range(6)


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
    land_crawl_speed_mps: float = param(0.2, unit="m/s", lo=0.05, hi=3.0, ground="MPC_LAND_CRWL",
                                        doc="landing descent speed below MPC_LAND_ALT3 (PX4 crawls at 0.3 on a distance "
                                            "sensor; here the height above home, the simulated ground being flat, and 0.2, "
                                            "at which the learned tilt-rotor lands through a 30 ms link without a bounce)")
    land_crawl_height_m: float = param(1.0, unit="m", lo=0.0, hi=20.0, ground="MPC_LAND_ALT3",
                                       doc="height above home under which a landing crawls (0: never)")
    rtl_altitude_m: float = param(3.0, unit="m", lo=0.5, hi=100.0, doc="return altitude above home", ground="RTL_RETURN_ALT")
    carrot_lead_m: float = param(1.0, unit="m", lo=0.1, hi=1.5, doc="how far the setpoint may lead the vehicle",
                                 ground="NAV_CARROT_LEAD")
    yaw_mode: int = param(0, lo=0, hi=5, ground="MPC_YAW_MODE",
                          doc="heading where an item gives none: 0 toward the waypoint, 1 toward home, 2 away from home, "
                              "3 along the trajectory, 4 toward the waypoint turning first, 5 fixed")
    yaw_rate_max_rads: float = param(math.radians(45.0), unit="rad/s", lo=math.radians(5.0), hi=math.radians(360.0),
                                     ground="MPC_YAWRAUTO_MAX", scale=180.0 / math.pi,
                                     doc="how fast the setpoint's heading turns, deg/s")
    heading_lock_m: float = 1.0            # nearer than this (horizontally) to what it faces, the heading is kept
    heading_speed_mps: float = 0.5         # slower than this, "along the trajectory" keeps the heading
    yaw_acceptance_rad: float = param(math.radians(12.0), unit="rad", lo=math.radians(1.0), hi=math.radians(90.0),
                                 ground="MIS_YAW_ERR", scale=180.0 / math.pi,
                                 doc="heading acceptance, deg: a waypoint's hold starts once the vehicle faces its "
                                     "heading within this (MPC_YAW_MODE 4 moves on within it)")
    yaw_timeout_s: float = param(-1.0, unit="s", lo=-1.0, hi=3600.0, ground="MIS_YAW_TMT",
                                 doc="how long a waypoint waits for its heading before the mission fails to HOLD "
                                     "(-1: waits as long as it takes)")
    ground_height_m: float = 0.04          # the centre of mass above the ground when landed
    landed_height_m: float = 0.15          # below this, slow, descending and down (below) = landed
    landed_time_s: float = 0.5
    # A vehicle still sinking or creeping down the last centimetres is not down (the tilt-rotor
    # was disarmed 2 cm up sinking at 0.15 m/s, the quadcopter 6 cm up creeping at 0.05 m/s and
    # dropped at 0.9 m/s). On the ground it stands still (PX4's LNDMC_Z_VEL_MAX test) and rests
    # on it (PX4's low-thrust test): below this share of its weight for landed_time_s it could
    # not stay within the still speed in the air (it would gain 0.25 m/s). The flight-task
    # quadcopter holds 80-90% of its weight on its rotors on the ground, so the share is high.
    landed_vertical_speed_mps: float = 0.1
    landed_thrust_share: float = 0.95


@dataclasses.dataclass
class Guidance:
    """What the navigator decided this tick."""

    setpoint: Setpoint | None                  # None: on the ground, motors idle
    reached: list[int] = dataclasses.field(default_factory=list)
    current_changed: bool = False
    finished: bool = False
    landed_now: bool = False                   # touched down this tick (the loop disarms)
    mode_changed_to: FlightMode | None = None  # the navigator changed mode itself (takeoff done, mission done)
    failure: str | None = None                 # why the mission stopped in HOLD (a heading not reached in time)

    def given(self, setpoint: Setpoint | None) -> "Guidance":
        """This tick's guidance with its setpoint (the navigator hands each tick's object over once)."""
        self.setpoint = setpoint
        return self


class Navigator:
    """Flight mode, mission progress and the carrot."""

    def __init__(self, settings: NavigatorSettings | None = None, home: GeodeticOrigin | None = None,
                 weight_n: float | None = None):
        self.settings = settings or NavigatorSettings()
        self.home = home or GeodeticOrigin()
        self.weight_n = weight_n    # the vehicle's weight, for the land detector's thrust test (None: no thrust test)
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
        self._yaw: float | None = None           # the setpoint's heading, turning toward the target
        self._yaw_target: float | None = None    # None: the heading mode decides, tick by tick
        self._yaw_turn = 0                       # CONDITION_YAW's way round: 1 counter-clockwise, -1 clockwise, 0 shortest
        self._yaw_rate: float | None = None      # CONDITION_YAW's rate until it arrives (None: yaw_rate_max_rads)
        self._yaw_carry = False                  # a CONDITION_YAW item's heading holds through the next positional item
        self._heading_commanded = False          # the current item has a heading of its own (it waits to face it)
        self._reached_at = 0.0                   # when the current item's position was reached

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
        self.current, self.finished, self._yaw_carry = 0, False, False
        if self.mode is FlightMode.MISSION:
            self._start_item()

    def set_current(self, seq: int) -> str | None:
        if not 0 <= seq < max(1, len(self.items)):
            return f"item {seq} does not exist (the mission has {len(self.items)})"
        self.current, self.finished, self._yaw_carry = seq, False, False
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
        self._landing = self._yaw_carry = False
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
        if mode is FlightMode.RTL:
            self._aim(None)
        elif mode is FlightMode.MISSION:
            self._start_item()
        else:
            self._keep_heading()
        return None

    def goto(self, target_m: np.ndarray, heading_deg: float = math.nan) -> None:
        """Hold at `target_m` (DO_REPOSITION, or a scripted hover), flown through the carrot,
        facing `heading_deg` (MAVLink degrees; NaN: keep the heading)."""
        self.mode = FlightMode.HOLD
        self._landing = False
        self._goal = np.asarray(target_m, dtype=float).copy()
        if math.isfinite(heading_deg):
            self._aim(yaw_from_heading_deg(heading_deg))
        else:
            self._keep_heading()

    def condition_yaw(self, angle_deg: float, rate_degps: float = 0.0, direction: int = 0, relative: bool = False) -> None:
        """MAV_CMD_CONDITION_YAW (a mission item or a command; `vectorpilot.mission` checks the values): turn
        to `angle_deg` (MAVLink heading) the shortest way, or clockwise (`direction` 1) / counter-clockwise
        (-1) however far; or, `relative`, by `angle_deg` from the setpoint's heading now, clockwise unless
        `direction` is -1 (ArduPilot's reading: a relative 270 turns 270). At `rate_degps` (0:
        MPC_YAWRAUTO_MAX, which it never exceeds). The heading holds until something else sets one.
        As a mission item it is reached at once (PX4 waits for the heading): the turn goes on while
        the next item is flown, whose hold waits for it (MIS_YAW_ERR)."""
        rate = math.radians(rate_degps) if rate_degps > 0 else None
        if relative and self._yaw is not None:
            clockwise = direction != -1
            target = math.remainder(self._yaw - math.radians(angle_deg) * (1.0 if clockwise else -1.0), 2 * math.pi)
            self._aim(target, turn=-1 if clockwise else 1, rate=rate)
        else:  # MAVLink's clockwise is the internal frame's negative turn
            self._aim(yaw_from_heading_deg(angle_deg), turn=-int(direction), rate=rate)

    def arm(self, armed: bool, state: VehicleState) -> None:
        """Arming on the ground sets home to where the vehicle stands (PX4 does the same); the
        setpoint's heading starts from the vehicle's."""
        self._armed = armed
        if armed:
            self._yaw = self._yaw_target = yaw_of(state.quaternion_wxyz)
            self._yaw_turn, self._yaw_rate = 0, None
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
            return out.given(None)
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
        if self._yaw is None:
            self._yaw = yaw_of(state.quaternion_wxyz)
        aligned = self._turn(state, dt)
        if self._goal is None:
            return out.given(None if self.landed else Setpoint(position_m=here.copy(), yaw_rad=self._yaw))
        if self.landed and self._goal[2] <= here[2] + 0.05:
            return out.given(None)
        speed = self._landing_speed(here) if self._landing else self.settings.climb_speed_mps if self.taking_off \
            else self._speed if aligned else 0.0
        return out.given(Setpoint(position_m=self._advance_carrot(here, speed, dt), yaw_rad=self._yaw))

    # -- the heading ------------------------------------------------------------
    def _aim(self, target: float | None, turn: int = 0, rate: float | None = None) -> None:
        """A new heading target (None: the heading mode's, tick by tick); a direction and rate only for CONDITION_YAW."""
        self._yaw_target, self._yaw_turn, self._yaw_rate = target, turn, rate

    def _keep_heading(self) -> None:
        """Keep a fixed target; a heading the mode was choosing stops where the setpoint is."""
        if self._yaw_target is None:
            self._aim(self._yaw)

    def _turn(self, state: VehicleState, dt: float) -> bool:
        """Turn the setpoint's heading toward its target; False while MPC_YAW_MODE 4 waits for the
        vehicle to face the waypoint before it moves on."""
        target, aligned = self._yaw_target, True
        if target is None:
            target = self._auto_heading(state)
            if target is not None and self.settings.yaw_mode == YAW_WAYPOINT_FIRST and self.mode is FlightMode.MISSION:
                aligned = abs(yaw_error_rad(state.quaternion_wxyz, target)) < self.settings.yaw_acceptance_rad
        if target is None:
            return aligned
        rate = self.settings.yaw_rate_max_rads if self._yaw_rate is None else min(self._yaw_rate, self.settings.yaw_rate_max_rads)
        self._yaw, arrived = turn_toward(self._yaw, target, rate * dt, self._yaw_turn)
        if arrived:
            self._yaw_turn, self._yaw_rate = 0, None
        return aligned

    def _auto_heading(self, state: VehicleState) -> float | None:
        """Where the heading mode points now, or None to keep the heading (near what it faces, or slow)."""
        s, here = self.settings, state.position_m
        if self._landing or self._goal is None:
            return None
        returning = self.mode is FlightMode.RTL or (self.mode is FlightMode.MISSION and self.current < len(self.items)
                                                    and self.items[self.current].command == NAV_RETURN_TO_LAUNCH)
        if returning:  # PX4's RTL: climb and descend keeping the heading, face home on the way back
            over_home = np.allclose(self._goal[:2], self.home_m[:2])
            return _bearing(self.home_m[:2] - here[:2], s.heading_lock_m) if over_home else None
        if s.yaw_mode in (YAW_TOWARD_WAYPOINT, YAW_WAYPOINT_FIRST):
            return _bearing(self._goal[:2] - here[:2], s.heading_lock_m)
        if s.yaw_mode == YAW_TOWARD_HOME:
            return _bearing(self.home_m[:2] - here[:2], s.heading_lock_m)
        if s.yaw_mode == YAW_AWAY_FROM_HOME:
            return _bearing(here[:2] - self.home_m[:2], s.heading_lock_m)
        if s.yaw_mode == YAW_ALONG_TRAJECTORY:
            return _bearing(state.velocity_mps[:2], s.heading_speed_mps)
        return None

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

    def _landing_speed(self, here: np.ndarray) -> float:
        """MPC_LAND_SPEED, slowing to MPC_LAND_CRWL for the last MPC_LAND_ALT3 above the ground."""
        s = self.settings
        low = here[2] - self.home_m[2] < s.land_crawl_height_m
        return min(s.land_speed_mps, s.land_crawl_speed_mps) if low else s.land_speed_mps

    def _begin_landing(self, here: np.ndarray) -> None:
        self._landing = True
        self._goal = np.array([here[0], here[1], self.home_m[2] - 0.5])  # below the ground: descend until contact
        self._landed_for = 0.0

    def _update_landed(self, state: VehicleState, dt: float, descending: bool) -> bool:
        """Landed detection; True on the tick of touchdown."""
        s = self.settings
        height = float(state.position_m[2]) - float(self.home_m[2])   # floats: this runs every tick
        low = height < s.landed_height_m and norm(state.velocity_mps) < 0.3
        down = abs(float(state.velocity_mps[2])) < s.landed_vertical_speed_mps and (
            self.weight_n is None or sum(state.rotor_thrust_n.tolist()) < s.landed_thrust_share * self.weight_n)
        if not (low and descending and down):
            self._landed_for = 0.0
            if self.landed and self._armed and height > s.landed_height_m:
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
        self._item_heading(item)
        here = self._carrot if self._carrot is not None else (self._goal if self._goal is not None else self.home_m)
        if item.command == NAV_RETURN_TO_LAUNCH:
            self._goal = None  # set on the first tick from the current position
        elif item.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_TAKEOFF, NAV_LAND):
            target = local_position_m(item, self.home, here)
            target[2] += self.home_m[2]
            if item.command == NAV_LAND:
                target[2] = np.nan  # descend after reaching the point at the current height
            self._goal = target

    def _item_heading(self, item: MissionItem) -> None:
        """The heading target of an item as it starts: its param4, else a CONDITION_YAW just before
        it, else keep it (takeoff, MPC_YAW_MODE 5) or let the heading mode choose."""
        if item.command not in POSITIONAL and item.command != NAV_RETURN_TO_LAUNCH:
            return
        heading, carried, self._yaw_carry = item_heading_deg(item), self._yaw_carry, False
        self._heading_commanded = heading is not None or carried
        if heading is not None:
            self._aim(yaw_from_heading_deg(heading))
        elif carried:
            return
        elif item.command == NAV_TAKEOFF or (self.settings.yaw_mode == YAW_FIXED and item.command != NAV_RETURN_TO_LAUNCH):
            self._keep_heading()
        else:
            self._aim(None)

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
            if item.command == CONDITION_YAW:
                self.condition_yaw(item.param1, item.param2, int(item.param3), bool(item.param4))
                self._yaw_carry = True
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
                    if distance(here[:2], self._goal[:2]) < s.acceptance_radius_m:
                        self._begin_landing(np.array([self._goal[0], self._goal[1], here[2]]))
                return
            if not self._item_reached:
                radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0 else s.acceptance_radius_m
                if item.command == NAV_TAKEOFF:
                    reached = abs(here[2] - self._goal[2]) < s.altitude_acceptance_m
                else:
                    reached = distance(here, self._goal) < radius
                if not reached:
                    return
                self._item_reached = True
                self._reached_at = state.time_s
                out.reached.append(self.current)
            if self._hold_until is None:
                if not self._facing(state, out):
                    return
                self._hold_until = state.time_s + (item.param1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0)
            if state.time_s < self._hold_until:
                return
            if not self._item_done(out):
                return

    def _facing(self, state: VehicleState, out: Guidance) -> bool:
        """PX4's heading acceptance: an item with a heading of its own (param4, or a CONDITION_YAW
        before it) starts its hold once the vehicle faces it within MIS_YAW_ERR; past MIS_YAW_TMT
        (when set) the mission fails to HOLD. Takeoff and a heading the mode chooses never wait."""
        item = self.items[self.current]
        if self._yaw_target is None or item.command == NAV_TAKEOFF or not self._heading_commanded:
            return True
        if abs(yaw_error_rad(state.quaternion_wxyz, self._yaw_target)) < self.settings.yaw_acceptance_rad:
            return True
        timeout = self.settings.yaw_timeout_s
        if timeout >= 0.0 and state.time_s - self._reached_at >= timeout:
            out.failure = f"item {self.current}: unable to reach heading within {timeout:g} s (MIS_YAW_TMT)"
            self.mode = out.mode_changed_to = FlightMode.HOLD
            self._goal = state.position_m.copy()
            self._keep_heading()
        return False

    def _item_done(self, out: Guidance) -> bool:
        """Move to the next item; False when the mission waits (end, or autocontinue off)."""
        item = self.items[self.current]
        if item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) and self.current not in out.reached:
            out.reached.append(self.current)
        if self.current + 1 >= len(self.items):
            self.finished = out.finished = True
            if not self.landed:
                self.mode = out.mode_changed_to = FlightMode.HOLD
                self._keep_heading()
            return False
        if not item.autocontinue:
            return False
        self.current += 1
        out.current_changed = True
        self._start_item()
        return True


def turn_toward(yaw: float, target: float, max_step: float, direction: int = 0) -> tuple[float, bool]:
    """`yaw` turned toward `target` (rad) by at most `max_step`: the shortest way, or counter-clockwise
    (`direction` 1) / clockwise (-1) however far that is; and whether it arrived."""
    if direction == 0:
        error = math.remainder(target - yaw, 2 * math.pi)
    else:
        error = direction * ((direction * (target - yaw)) % (2 * math.pi))
        if abs(error) > 2 * math.pi - 1e-9:  # already there, up to rounding
            error = 0.0
    if abs(error) <= max_step:
        return math.remainder(target, 2 * math.pi), True
    return math.remainder(yaw + math.copysign(max_step, error), 2 * math.pi), False


def _bearing(vector_xy: np.ndarray, shortest: float) -> float | None:
    """The yaw of a horizontal vector, or None when it is shorter than `shortest` (no direction worth turning to)."""
    if math.hypot(vector_xy[0], vector_xy[1]) < shortest:
        return None
    return math.atan2(vector_xy[1], vector_xy[0])

