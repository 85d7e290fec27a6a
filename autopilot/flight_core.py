"""The flight core: a sensor frame in, the actuator command out, then the tick's record and events.

One object holds everything that decides how the vehicle flies: the estimator, the
navigator (modes and mission), the supervisor with the RL actor and the PID, the actuator
health monitor and its reactions, the failsafes and the battery. It has no sockets and no
clock of its own: the process shell (`autopilot.process`) hands it frames and the time,
and sends what it returns; tests drive it in-process on the simulator's physics.

A tick has two halves, so that the command leaves before the bookkeeping is done (in
lockstep the simulator steps meanwhile):

    control = core.control(frame, gps)                       estimator -> navigator -> supervisor
    record = core.conclude(control, now_s, ground_heard_s)   battery, mission events, actuator
                                                             health, failsafes; the /tick record

`control.command` is what goes to the simulator; `step()` does both halves. Whatever happens (a switch of controller, an item reached, a failsafe,
an operator's command) is queued as a typed `vectorpilot.events.Event`; `take_events()`
hands them to the consumers (the log and the ground link).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.battery import Battery, BatterySettings
from autopilot.control import make_controller
from autopilot.control.pid import CascadedPID
from autopilot.control.policy import PolicyController, PolicyError
from autopilot.control.trim import TrimSettings
from autopilot.link_delay import LinkDelay
from autopilot.estimator import SensorEstimator
from autopilot.failsafe import Failsafe
from autopilot.health import ActuatorHealth
from autopilot.navigator import Guidance, Navigator, NavigatorSettings
from autopilot.supervisor import POLICY, Envelope, Supervisor
from autopilot.telemetry import VehicleStatus
from vectorpilot.events import Event, EventKind, Severity
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.mission import MissionItem
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import tilt_cosine
from vectorpilot.small_vectors import norm
from vectorpilot.simlink import GpsFix, SensorFrame, periods_text
from vectorpilot.tick_record import (CommandRecord, EstimateRecord, MissionProgress, SensorRecord, SetpointRecord,
                                     StateRecord, TickRecord)
from vectorpilot.vehicle import VehicleParams

# COM_ACT_FAIL_ACT: what an actuator that does not deliver, but leaves a control margin, makes the vehicle do
ACTUATOR_FAILURE_ACTIONS = {1: FlightMode.HOLD, 2: FlightMode.LAND, 3: FlightMode.RTL}
NO_DATA = "no data from the simulator"
SETTLING = "the estimator is settling"


@dataclasses.dataclass(slots=True)
class ControlStep:
    """The first half of a tick, handed to the second: what was decided and how long the tick was."""

    command: ActuatorCommand
    guidance: Guidance
    dt: float
    switched: bool        # the controller that flies changed (or flies for the first time) this tick


@dataclasses.dataclass(frozen=True)
class TickOutcome:
    command: ActuatorCommand
    record: TickRecord | None
    events: list[Event]


class FlightCore:
    """The autopilot's decisions, with no I/O."""

    def __init__(self, params: VehicleParams, *, controller: str = "policy", policy_path: str | None = None,
                 estimator: str = "truth", deadline_clock: Callable[[], float] | None = None,
                 origin: GeodeticOrigin | None = None, battery: BatterySettings | None = None):
        """`deadline_clock`: the clock the policy's compute deadline is measured with (real time only,
        `supervisor.COMPUTE_CLOCK`; in lockstep the simulator waits for every answer and no deadline
        can be missed)."""
        self.params = params
        self.origin = origin or GeodeticOrigin()
        self.events: list[Event] = []
        self.pid = CascadedPID(params)
        self.trim = TrimSettings()  # a flight-task policy's setpoint trim (ground parameters whether or not one flies)
        self.link_delay = LinkDelay()  # the delay a delay-input policy is told (ground parameter POL_DELAY_MS)
        self.policy = self._load_policy(controller, policy_path)
        self._link_periods = 0  # the link's delay in periods, last told to the policy (it starts told 0)
        self.supervisor = Supervisor(self.policy, self.pid, Envelope(), clock=deadline_clock)
        self.navigator = Navigator(NavigatorSettings(), self.origin, weight_n=4 * params.hover_thrust_n)
        self.failsafe = Failsafe()
        self.health = ActuatorHealth(params)
        self.battery = Battery(params.hover_thrust_n, battery)
        self.estimator_kind = estimator
        self.estimator = SensorEstimator(self.origin) if estimator == "sensors" else None
        self.armed = False
        self.scripted_hover: np.ndarray | None = None  # arm at the first frame and hold this point (no ground tool)
        self.frame: SensorFrame | None = None   # the last frame (the simulator's truth)
        self.gps: GpsFix | None = None          # the last GPS fix
        self.state: VehicleState | None = None  # this tick's estimate
        self.setpoint: Setpoint | None = None
        self.controller, self.reason = "idle", ""
        self.ticks = 0
        self.ticks_by_controller = {"policy": 0, "pid": 0, "idle": 0}
        self.reached: list[int] = []

    def _load_policy(self, controller: str, path: str | None) -> PolicyController | None:
        if controller == "pid":
            return None
        try:
            return make_controller(self.params, "policy", path, self.trim)
        except PolicyError as exc:
            self._emit(EventKind.NOTE, f"policy not loaded, PID flies: {exc}", Severity.ERROR)
            return None

    def _emit(self, kind: EventKind, text: str, severity: Severity = Severity.INFO, **fields) -> None:
        self.events.append(Event(kind, text, severity, fields))

    def take_events(self) -> list[Event]:
        """The events since the last call, oldest first."""
        events, self.events = self.events, []
        return events

    # -- the operator's actions (the ground link's commands and the mission protocol call these) --
    def preflight_problem(self) -> str | None:
        """Why arming would be refused now, or None."""
        if self.frame is None:
            return NO_DATA
        if self.estimator is not None and not self.estimator.settled:
            return SETTLING
        s = self.state
        if not self.navigator.landed:
            return "not landed"
        if norm(s.velocity_mps) > 0.5:
            return "vehicle is moving"
        if tilt_cosine(s.quaternion_wxyz) < 0.866:
            return "vehicle is tilted more than 30 deg"
        return None

    def arm(self, armed: bool) -> None:
        if armed == self.armed:
            return
        self.armed = armed
        self.navigator.arm(armed, self.state)
        self.pid.reset()
        self._emit(EventKind.ARMING, "armed" if armed else "disarmed", armed=armed)

    def set_mode(self, mode: FlightMode) -> str | None:
        """Change the flight mode; why not, or None."""
        problem = self.navigator.set_mode(mode, self.state) if self.frame else NO_DATA
        if problem is None:
            self._emit(EventKind.MODE, f"mode {mode.name}", mode=mode.name)
        return problem

    def set_mission(self, items: list[MissionItem]) -> None:
        """A mission the ground link accepted (and stored)."""
        self.navigator.set_mission(items)
        self.reached.clear()
        self._emit(EventKind.MISSION, f"mission accepted: {len(items)} items" if items else "mission cleared",
                   change="accepted" if items else "cleared", items=len(items))

    def set_current(self, seq: int) -> str | None:
        """Make mission item `seq` the current one; why not, or None."""
        problem = self.navigator.set_current(seq)
        if problem is None:
            self._emit_current()
        return problem

    def inject_policy_failure(self, on: bool) -> None:
        """Failure injection: the policy outputs NaN (the supervisor must hand over to the PID)."""
        if self.policy is None:
            if on:
                raise ValueError("no policy is loaded")
            return
        self.policy.inject_non_finite = on

    def reset(self) -> None:
        """The simulator restarted: disarm and start afresh on its next frame."""
        self.arm(False)
        self.frame = None
        if self.estimator is not None:
            self.estimator = SensorEstimator(self.origin)
        self.navigator.landed = True

    # -- what the ground link reports ----------------------------------------------------
    def mission_state(self) -> int:
        nav = self.navigator
        if not nav.items:
            return mavlink.MISSION_STATE_NO_MISSION
        if nav.finished:
            return mavlink.MISSION_STATE_COMPLETE
        if nav.mode is FlightMode.MISSION:
            return mavlink.MISSION_STATE_ACTIVE
        return mavlink.MISSION_STATE_PAUSED if nav.current > 0 else mavlink.MISSION_STATE_NOT_STARTED

    def status(self) -> VehicleStatus:
        """The snapshot telemetry reports: what the autopilot believes, as PX4 reports its estimate."""
        state, nav, battery = self.state, self.navigator, self.battery
        thrusts = state.rotor_thrust_n.tolist()   # np.mean's sum and division, in floats
        throttle = sum(thrusts) / len(thrusts) / self.params.thrust_max_n
        return VehicleStatus(state=state, armed=self.armed, mode=nav.mode, landed=nav.landed, home_m=nav.home_m,
                             origin=self.origin, mission_seq=nav.current, mission_total=len(nav.items),
                             mission_state=self.mission_state(), armable=not self.armed and self.preflight_problem() is None,
                             throttle=throttle, battery_v=battery.voltage_v, battery_a=battery.current_a,
                             battery_remaining=battery.remaining, gps=self.gps.geodetic if self.gps else None)

    # -- the tick ------------------------------------------------------------------------
    def step(self, frame: SensorFrame, now_s: float, gps: GpsFix | None = None,
             ground_heard_s: float | None = None) -> TickOutcome:
        """One whole tick: the command, the record and the events."""
        control = self.control(frame, gps)
        record = self.conclude(control, now_s, ground_heard_s)
        return TickOutcome(control.command, record, self.take_events())

    def sense(self, frame: SensorFrame, gps: GpsFix | None = None) -> tuple[VehicleState, float]:
        """Take in a frame: the estimate and the time since the last frame. Alone, it gives the
        preflight checks their data while simulated time is held (`AutopilotOptions.hold_on_ground`)."""
        dt = self.params.timestep_s if self.frame is None else max(1e-4, frame.state.time_s - self.frame.state.time_s)
        self.frame, self.gps = frame, gps
        self.state = frame.state if self.estimator is None else self.estimator.update(frame, gps, dt)
        return self.state, dt

    def control(self, frame: SensorFrame, gps: GpsFix | None = None) -> ControlStep:
        """The first half of a tick: the actuator command for this frame."""
        state, dt = self.sense(frame, gps)
        if self.scripted_hover is not None and not self.armed and self.ticks == 0:
            self.arm(True)
            self.navigator.goto(self.scripted_hover)
        guidance = self.navigator.update(state, dt)
        self.setpoint = guidance.setpoint
        if self.policy is not None and self.policy.layout.delay_input:
            self._tell_delay()
        switched = False
        if self.armed and guidance.setpoint is not None:
            decision = self.supervisor.update(state, guidance.setpoint, dt, self.navigator.home_m[2])
            command, self.controller, self.reason = decision.command, decision.controller, decision.reason
            switched = decision.switched or self.ticks_by_controller[decision.controller] == 0
        else:
            command = ActuatorCommand(thrust_n=np.zeros(4), tilt_rate_rads=np.zeros(self.params.n_actuators - 4))
            self.controller, self.reason = "idle", "disarmed" if not self.armed else "on the ground"
        if guidance.landed_now and self.armed:
            self.arm(False)
        self.ticks += 1
        return ControlStep(command, guidance, dt, switched)

    def _tell_delay(self) -> None:
        periods = self.link_delay.periods(self.params.timestep_s)
        if periods == self._link_periods:
            return
        self._link_periods = periods
        told = self.policy.tell_delay(periods)
        link = f"{periods_text(periods)} ({self.link_delay.delay_s() * 1e3:.0f} ms)"
        if told == periods:
            self._emit(EventKind.NOTE, f"policy told a control delay of {link}", delay_periods=told)
        else:
            self._emit(EventKind.NOTE, f"policy told a control delay of {periods_text(told)}, the most it trained on: "
                       f"the link's is {link}", delay_periods=told)

    def conclude(self, control: ControlStep, now_s: float, ground_heard_s: float | None = None,
                 record: bool = True) -> TickRecord | None:
        """The second half, once the command is out: the tick's consequences and its record.
        `now_s` and `ground_heard_s` (when a ground tool was last heard) are the shell's clock."""
        guidance, command = control.guidance, control.command
        if control.switched:
            severity = Severity.WARNING if self.controller != POLICY and self.policy else Severity.INFO
            self._emit(EventKind.CONTROLLER, f"{self.controller.upper()} flies" + (f": {self.reason}" if self.reason else ""),
                       severity, controller=self.controller, reason=self.reason,
                       deadline_missed=self.reason.startswith("policy missed its deadline"))
        self.ticks_by_controller[self.controller] += 1
        self.battery.update(command, self.armed, control.dt)
        self._mission_events(guidance)
        if guidance.landed_now:
            self._emit(EventKind.LANDED, "landed")
        self._actuator_health(command, control.dt)
        self.check_failsafes(now_s, ground_heard_s)
        return self._record(command) if record else None

    def check_failsafes(self, now_s: float, ground_heard_s: float | None) -> None:
        """Ground link loss, battery and geofence (also between ticks, on the shell's clock)."""
        if self.frame is None:
            return
        from_home = None if self.state is None else self.state.position_m - self.navigator.home_m
        flying = self.armed and not self.navigator.landed
        for found in self.failsafe.check(now_s, ground_heard_s, flying, self.battery.remaining, from_home):
            self._emit(EventKind.FAILSAFE, f"failsafe: {found.message}", Severity.CRITICAL if found.mode else Severity.WARNING,
                       mode=found.mode.name if found.mode else None)
            if found.mode is not None and self.navigator.mode is not found.mode:
                self.set_mode(found.mode)

    def _emit_current(self) -> None:
        self._emit(EventKind.MISSION, f"current item {self.navigator.current}", Severity.DEBUG, change="current",
                   seq=self.navigator.current)

    def _mission_events(self, guidance: Guidance) -> None:
        for seq in guidance.reached:
            self.reached.append(seq)
            self._emit(EventKind.ITEM_REACHED, f"reached item {seq}", seq=seq)
        if guidance.current_changed or guidance.reached:
            self._emit_current()
        if guidance.finished:
            self._emit(EventKind.MISSION, "mission finished", change="finished")
        if guidance.failure is not None:
            self._emit(EventKind.MISSION, guidance.failure, Severity.CRITICAL, change="failed")
        if guidance.mode_changed_to is not None:
            self._emit(EventKind.MODE, f"mode {guidance.mode_changed_to.name}", mode=guidance.mode_changed_to.name)

    def _actuator_health(self, command: ActuatorCommand, dt: float) -> None:
        airborne = self.armed and not self.navigator.landed
        for finding in self.health.update(command, self.frame.state, dt, armed=self.armed, airborne=airborne):
            action = ACTUATOR_FAILURE_ACTIONS.get(self.failsafe.settings.actuator_failure_action)
            if finding.motor is not None:
                # The policy trained on motors within a tenth of their thrust: the PID, told this
                # motor's share, flies on (the flight-task policies sat short of the waypoints and timed out).
                self.pid.degrade_motor(finding.motor, finding.share)
                self.supervisor.actuator_fault = f"{finding.actuator} weak"
            if not finding.can_fly_on:
                self.supervisor.actuator_fault = f"{finding.actuator} failed"

            def report(text: str, severity: Severity, taken: str) -> None:
                self._emit(EventKind.ACTUATOR, f"actuator failure: {finding.message}{text}", severity,
                           actuator=finding.actuator, can_fly_on=finding.can_fly_on, action=taken,
                           share=round(finding.share, 3))
            if not finding.can_fly_on and not airborne:
                report("; no control margin: disarming", Severity.EMERGENCY, "disarm")
                self.arm(False)
            elif not finding.can_fly_on:
                report("; no control margin left: LAND", Severity.EMERGENCY, FlightMode.LAND.name)
                self.set_mode(FlightMode.LAND)
            elif action is not None:
                report(f": {action.name}", Severity.CRITICAL, action.name)
                self.set_mode(action)
            else:
                report("; flying on" + (" on the PID" if finding.motor is not None else ""), Severity.CRITICAL, "none")

    def _record(self, command: ActuatorCommand) -> TickRecord:
        frame, estimate, sp, nav = self.frame, self.state, self.setpoint, self.navigator
        s = frame.state
        flying_policy = self.policy is not None and self.controller == POLICY
        flown = (self.policy.last_observation, self.policy.last_action) if flying_policy else ()
        measured = _float32_parts(s.position_m, s.velocity_mps, s.quaternion_wxyz, s.angular_velocity_rads, s.tilt_rad,
                                  s.rotor_thrust_n, frame.specific_force_mps2, frame.angular_rate_rads,
                                  frame.magnetic_field_gauss, *flown)
        believed = None if self.estimator is None else _float32_parts(
            estimate.position_m, estimate.velocity_mps, estimate.quaternion_wxyz, estimate.angular_velocity_rads)
        return TickRecord(
            time_s=s.time_s, time_usec=frame.time_usec,
            state=StateRecord(position_m=measured[0], velocity_mps=measured[1], quaternion_wxyz=measured[2],
                              angular_velocity_rads=measured[3], tilt_rad=measured[4], rotor_thrust_n=measured[5]),
            sensors=SensorRecord(specific_force_mps2=measured[6], angular_rate_rads=measured[7],
                                 magnetic_field_gauss=measured[8], pressure_hpa=frame.pressure_hpa,
                                 gps=None if self.gps is None else list(self.gps.geodetic)),
            estimate="state" if believed is None else EstimateRecord(position_m=believed[0], velocity_mps=believed[1],
                                                                     quaternion_wxyz=believed[2],
                                                                     angular_velocity_rads=believed[3]),
            setpoint=None if sp is None else SetpointRecord(position_m=sp.position_m, yaw_rad=sp.yaw_rad),
            observation=measured[9] if flying_policy else None,
            action=measured[10] if flying_policy else None,
            command=CommandRecord(thrust_n=command.thrust_n, tilt_rate_rads=command.tilt_rate_rads),
            controller=self.controller, reason=self.reason, armed=self.armed, mode=nav.mode.name, landed=nav.landed,
            mission=MissionProgress(current=nav.current, total=len(nav.items), finished=nav.finished, reached=len(self.reached)))


def _float32_parts(*vectors: np.ndarray) -> list[np.ndarray]:
    """The vectors as float32, cast together and handed back as views of one array (the record
    takes a dozen every tick; one cast and its views cost about a third less than a cast each)."""
    values, parts, at = np.concatenate(vectors).astype(np.float32), [], 0
    for vector in vectors:
        parts.append(values[at:at + len(vector)])
        at += len(vector)
    return parts
