"""The autopilot: a fixed-rate loop driven by simulator frames, with the ground link beside it.

Each sensor frame is one control tick (100 Hz, the policy's training rate; in lockstep the
simulator's clock drives it, so a run is deterministic). The tick runs the task table:

    task          period        what
    estimator     every tick    state estimate: the simulator's state (the paper's assumption) or
                                the complementary filter on IMU, magnetometer, barometer and GPS
    navigator     every tick    flight mode and mission -> setpoint (the carrot)
    supervisor    every tick    RL actor or PID -> actuator command, with the reason
    log           every tick    MCAP record
    telemetry     per message   HEARTBEAT 1 Hz, ATTITUDE 10 Hz, ... (SET_MESSAGE_INTERVAL changes them)

Between frames the loop serves the ground link: commands, parameters, the mission
protocol's messages and its timeouts, and a wall-clock heartbeat so ground tools stay
connected while the simulator is slow or stopped. The ground link gets a quarter of the
loop's wall time (`GROUND_SHARE`, as a token bucket), one datagram per sender in turn, so
a flooding ground station is shed instead of starving control or the other ground tools
(ArduPilot's `GCS_MAVLINK::update_receive(max_time_us)` bounds its receive the same way).

Every frame's kernel arrival time is kept: a tick is missed when the next frame arrived
before its command went out (`vectorpilot.timing.TickDeadlines`), and the summary says how
many were.
"""

from __future__ import annotations

import dataclasses
import select
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.command_handlers import CommandHandler
from autopilot.control.pid import CascadedPID
from autopilot.estimator import SensorEstimator
from autopilot.failsafe import Failsafe
from autopilot.health import ActuatorHealth
from autopilot.control.policy import PolicyController, PolicyError, NumpyActor, shipped_policy
from autopilot.log_writer import FlightLog
from vectorpilot.flight_log import ERROR, INFO, WARNING
from autopilot.ground_port import GCS_BIND_PORT, GroundPort
from autopilot.mission_protocol import MissionProtocol
from autopilot.mission_store import MissionStore, StoreError
from autopilot.navigator import Navigator, NavigatorSettings
from autopilot.parameters import ParameterError, ParameterTable
from autopilot.simclient import AUTOPILOT_COMPONENT_ID, AUTOPILOT_SYSTEM_ID, SimClient
from autopilot.supervisor import POLICY, Envelope, Supervisor
from autopilot.telemetry import STREAMS, VehicleStatus, encode_mission_current
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import ActuatorCommand, Setpoint
from vectorpilot.mission import check_item
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import tilt_cosine
from vectorpilot.simlink import SIM_HOST, SIM_PORT, SensorFrame
from vectorpilot.timing import TickDeadlines, TimeBudget
from vectorpilot.vehicle import VehicleParams

STATUSTEXT_CHARS = 50
MISSION_TIMEOUT_POLL_S = 0.05
SPIN_S = 0.0003  # in lockstep the next frame is a few hundred microseconds away: poll, then sleep
GROUND_SHARE = 0.25    # the ground link may use a quarter of the loop's wall time, averaged ...
GROUND_BURST_S = 0.005  # ... and at most 5 ms at once: a flooding ground station cannot starve control
GROUND_SLICE_S = 0.001  # once it has used its time, it waits for this much again before serving (in either path)


@dataclasses.dataclass
class AutopilotOptions:
    controller: str = "policy"               # "policy" (RL actor with PID fallback) or "pid"
    policy_path: str | None = None           # default: the shipped policy of the vehicle
    sim_host: str = SIM_HOST
    sim_port: int = SIM_PORT
    gcs_bind: tuple[str, int] = ("127.0.0.1", GCS_BIND_PORT)
    gcs_targets: list[tuple[str, int]] | None = None
    state_dir: str = "out/autopilot"         # the stored mission and parameters
    log_path: str | None = None              # MCAP flight log (None: no log)
    realtime: bool = False                   # enforce the policy's compute deadline
    estimator: str = "truth"                 # "truth" (the simulator's state) or "sensors" (autopilot.estimator)
    log_metadata: dict = dataclasses.field(default_factory=dict)  # written into the log (e.g. the sitl's faults)
    signing_key: bytes | None = None         # MAVLink 2 signing on the ground link
    frame_timeout_s: float = 5.0             # wall seconds without a frame that end the flight
    first_frame_timeout_s: float = 30.0
    battery_capacity_ah: float = 2.2
    hover_current_a: float = 12.0


class Autopilot:
    """Owns the controllers, navigator, ground link and log; `run()` is the process's life."""

    def __init__(self, params: VehicleParams, options: AutopilotOptions | None = None):
        self.params = params
        self.options = opts = options or AutopilotOptions()
        self.origin = GeodeticOrigin()
        self.messages: list[tuple[int, str]] = []    # statustexts waiting to be sent
        self.pid = CascadedPID(params)
        self.policy = self._load_policy(opts)
        self.supervisor = Supervisor(self.policy, self.pid, Envelope(), clock=time.perf_counter if opts.realtime else None)
        self.navigator = Navigator(NavigatorSettings(), self.origin)
        self.failsafe = Failsafe()
        self.health = ActuatorHealth(params)
        self.actuator_failure_action = 0   # COM_ACT_FAIL_ACT: 0 warn, 1 hold, 2 land, 3 return
        metadata = {"vehicle": params.kind, "controller": opts.controller, "policy": str(opts.policy_path or "shipped"),
                    "estimator": opts.estimator, "realtime": str(opts.realtime), **opts.log_metadata}
        self.log = FlightLog(opts.log_path, metadata) if opts.log_path else None
        self.gcs = GroundPort(AUTOPILOT_SYSTEM_ID, AUTOPILOT_COMPONENT_ID, opts.gcs_bind, opts.gcs_targets,
                           on_traffic=self.log.mavlink if self.log else None, signing_key=opts.signing_key)
        self.mav = self.gcs.mav
        self.store = MissionStore(opts.state_dir)
        self.parameters = ParameterTable(opts.state_dir)
        self._register_parameters()
        for warning in self.parameters.load():
            self.say(warning, mavlink.MAV_SEVERITY_WARNING)
        try:
            self.navigator.items = self.store.load()
        except StoreError as exc:
            self.say(f"{exc}; starting with no mission", mavlink.MAV_SEVERITY_WARNING)
        if self.log:
            self.log.mission(self.navigator.items, self.origin)
        self.mission = MissionProtocol(self.mav, lambda: self.navigator.items, lambda: self.navigator.current,
                                       lambda item: check_item(item, self.origin, self.failsafe.settings.fence),
                                       self._accept_mission)
        self.commands = CommandHandler(self)
        self.sim = SimClient(params, opts.sim_host, opts.sim_port)
        self.intervals = {msg_id: interval for msg_id, (_, interval) in STREAMS.items()}
        self._next_due = {msg_id: 0.0 for msg_id in STREAMS}
        self.armed = False
        self.scripted_hover: np.ndarray | None = None  # arm at the first frame and hold this point
        self.frame: SensorFrame | None = None
        self.state = None                             # this tick's estimate
        self.estimator = SensorEstimator(self.origin) if opts.estimator == "sensors" else None
        self.setpoint: Setpoint | None = None
        self.controller, self.reason = "idle", ""
        self.ticks = 0
        self.deadlines = TickDeadlines()  # real time: ticks whose command went out after the next frame came
        self.ground_budget = TimeBudget(GROUND_SHARE, GROUND_BURST_S, time.monotonic(), slice_s=GROUND_SLICE_S)
        self.ticks_by_controller = {"policy": 0, "pid": 0, "idle": 0}
        self.used_ah = 0.0
        self.current_a = 0.0
        self.reached: list[int] = []
        self._last_heartbeat_wall = 0.0
        self._last_hello_wall = 0.0
        self._awaiting_frames_since = time.monotonic()
        self._last_mission_poll = 0.0
        self._statustext_id = 0
        self._last_command: ActuatorCommand | None = None
        self._guidance = None
        self._switched = False
        self._dt = params.timestep_s
        self.first_frame_wall: float | None = None
        self.sim_link_lost = False
        self._rejected_reported, self._rejected_said_wall = 0, 0.0
        self._speed = 1.0   # observed simulated seconds per wall second
        self.last_frame_wall: float | None = None

    # -- set-up ----------------------------------------------------------------------
    def _load_policy(self, opts: AutopilotOptions) -> PolicyController | None:
        if opts.controller == "pid":
            return None
        try:
            return PolicyController(self.params, NumpyActor.load(opts.policy_path or shipped_policy(self.params.kind)))
        except PolicyError as exc:
            self.say(f"policy not loaded, PID flies: {exc}", mavlink.MAV_SEVERITY_ERROR)
            return None

    def _register_parameters(self) -> None:
        table, nav, env = self.parameters, lambda: self.navigator.settings, lambda: self.supervisor.envelope
        table.add_field("MIS_TAKEOFF_ALT", nav, "takeoff_altitude_m", 0.5, 50.0, "takeoff altitude above home, m")
        table.add_field("NAV_ACC_RAD", nav, "acceptance_radius_m", 0.05, 10.0, "waypoint acceptance radius, m")
        table.add_field("NAV_MC_ALT_RAD", nav, "altitude_acceptance_m", 0.05, 10.0, "altitude acceptance, m")
        table.add_field("MPC_XY_CRUISE", nav, "cruise_speed_mps", 0.1, 10.0, "mission speed, m/s")
        table.add_field("MPC_TKO_SPEED", nav, "climb_speed_mps", 0.1, 5.0, "takeoff climb speed, m/s")
        table.add_field("MPC_LAND_SPEED", nav, "land_speed_mps", 0.1, 3.0, "landing descent speed, m/s")
        table.add_field("RTL_RETURN_ALT", nav, "rtl_altitude_m", 0.5, 100.0, "return altitude above home, m")
        table.add_field("NAV_CARROT_LEAD", nav, "carrot_lead_m", 0.1, 1.5, "how far the setpoint may lead the vehicle, m")
        table.add_field("SUP_ENV_POS", env, "position_error_m", 0.1, 10.0, "policy envelope: position error, m")
        table.add_field("SUP_ENV_SPEED", env, "speed_mps", 0.1, 20.0, "policy envelope: speed, m/s")
        table.add_field("SUP_ENV_TILT", env, "tilt_deg", 5.0, 180.0, "policy envelope: tilt from vertical, deg")
        table.add_field("SUP_ENV_RATE", env, "rate_rads", 0.1, 50.0, "policy envelope: body rate, rad/s")
        table.add_field("SUP_MIN_HGT", env, "min_height_m", 0.0, 5.0, "policy envelope: height above home, m")
        table.add_field("SUP_HANDBACK_S", env, "handback_s", 0.0, 30.0, "time inside the tight envelope before the policy flies again, s")
        table.add("SUP_DEADLINE_MS", lambda: self.supervisor.deadline_s * 1e3,
                  lambda v: setattr(self.supervisor, "deadline_s", v / 1e3), 0.1, 10.0, "policy compute deadline (real time), ms")
        table.add("SUP_FORCE_PID", lambda: float(self.supervisor.operator_pid),
                  lambda v: setattr(self.supervisor, "operator_pid", bool(v)), 0, 1, "operator request: 1 = PID flies", integer=True)
        table.add("SYS_FAIL_POLICY", lambda: float(bool(self.policy and self.policy.inject_non_finite)),
                  self._inject_policy_failure, 0, 1, "failure injection: 1 = the policy outputs NaN", integer=True)
        gains = lambda: self.pid.gains  # noqa: E731
        replace = lambda new: setattr(self.pid, "gains", new)  # noqa: E731
        for name, field, axes in (("PID_POS_P", "position_p", "XYZ"), ("PID_VEL_P", "velocity_p", "XYZ"),
                                  ("PID_VEL_I", "velocity_i", "XYZ"), ("PID_ATT_P", "attitude_p", "RPY"),
                                  ("PID_RATE_P", "rate_p", "RPY"), ("PID_RATE_I", "rate_i", "RPY"),
                                  ("PID_RATE_D", "rate_d", "RPY"), ("PID_RATE_MAX", "max_rate_rads", "RPY")):
            spec = dataclasses.fields(self.pid.gains)
            meta = next(f for f in spec if f.name == field).metadata
            for index, axis in enumerate(axes):
                table.add_field(f"{name}_{axis}", gains, field, meta.get("lo", 0.0), meta.get("hi", 1e3),
                                f"PID {field} ({axis})", index=index, replace=replace)
        for name, field in (("PID_VXY_MAX", "max_speed_xy_mps"), ("PID_VZ_MAX", "max_speed_z_mps"),
                            ("PID_TILT_MAX", "max_tilt_rad"), ("PID_SERVO_P", "tilt_p")):
            meta = next(f for f in dataclasses.fields(self.pid.gains) if f.name == field).metadata
            table.add_field(name, gains, field, meta.get("lo", 0.0), meta.get("hi", 1e3), f"PID {field}", replace=replace)
        safe = lambda: self.failsafe.settings  # noqa: E731
        table.add_field("COM_DL_LOSS_T", safe, "link_loss_timeout_s", 1.0, 300.0, "ground link lost after this silence, s")
        table.add("NAV_DLL_ACT", lambda: float(self.failsafe.settings.link_loss_action),
                  lambda v: setattr(self.failsafe.settings, "link_loss_action", int(v)), 0, 3,
                  "ground link loss: 0 none, 1 hold, 2 return, 3 land", integer=True)
        table.add_field("BAT_LOW_THR", safe, "battery_low", 0.0, 0.5, "low battery, fraction remaining")
        table.add_field("BAT_CRIT_THR", safe, "battery_critical", 0.0, 0.5, "critical battery, fraction remaining")
        table.add("COM_LOW_BAT_ACT", lambda: float(self.failsafe.settings.battery_action),
                  lambda v: setattr(self.failsafe.settings, "battery_action", int(v)), 0, 3,
                  "battery: 0 warn, 2 land at critical, 3 return at low and land at critical", integer=True)
        table.add("COM_ACT_FAIL_ACT", lambda: float(self.actuator_failure_action),
                  lambda v: setattr(self, "actuator_failure_action", int(v)), 0, 3,
                  "an actuator that does not deliver but leaves a control margin: 0 warn, 1 hold, 2 land, 3 return", integer=True)
        fence = lambda: self.failsafe.settings.fence  # noqa: E731
        table.add_field("GF_MAX_HOR_DIST", fence, "max_horizontal_m", 0.0, 2000.0, "geofence radius around home, m (0 off)")
        table.add_field("GF_MAX_VER_DIST", fence, "max_altitude_m", 0.0, 120.0, "geofence ceiling above home, m (0 off)")
        table.add("GF_ACTION", lambda: float(self.failsafe.settings.fence_action),
                  lambda v: setattr(self.failsafe.settings, "fence_action", int(v)), 0, 5,
                  "geofence breach: 0 none, 1 warn, 2 hold, 3 return, 5 land", integer=True)
        table.add("BAT_CAPACITY", lambda: self.options.battery_capacity_ah * 1000,
                  lambda v: setattr(self.options, "battery_capacity_ah", v / 1000), 100, 100000, "battery capacity, mAh")

    def _inject_policy_failure(self, value: float) -> None:
        if self.policy is None:
            raise ParameterError("no policy is loaded")
        self.policy.inject_non_finite = bool(value)

    # -- messages to the operator ------------------------------------------------------
    def say(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT for the ground tools, and an event in the log."""
        self.messages.append((severity, text))
        if getattr(self, "log", None):
            level = ERROR if severity <= mavlink.MAV_SEVERITY_ERROR else WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else INFO
            self.log.event(text, level)

    def _flush_statustext(self) -> None:
        for severity, text in self.messages:
            chunks = [text[i:i + STATUSTEXT_CHARS] for i in range(0, len(text), STATUSTEXT_CHARS)] or [""]
            if len(chunks) > 1 and len(chunks[-1]) == STATUSTEXT_CHARS:
                chunks.append("")  # MAVLink 2: a short (here empty) chunk ends a long text
            self._statustext_id = self._statustext_id % 0xFFFF + 1
            ident = self._statustext_id if len(chunks) > 1 else 0
            for index, chunk in enumerate(chunks):
                self.gcs.send(self.mav.statustext_encode(severity, chunk.encode(), ident, index))
        self.messages.clear()

    # -- operator actions (commands and the mission protocol call these) -----------------
    def _accept_mission(self, items) -> str | None:
        try:
            self.store.save(items)
        except OSError as exc:
            return f"could not store the mission ({exc})"
        self.navigator.set_mission(items)
        self.reached.clear()
        if self.log:
            self.log.mission(items, self.origin)
        self.say(f"mission accepted: {len(items)} items" if items else "mission cleared")
        return None

    def preflight_problem(self) -> str | None:
        """Why arming would be refused now, or None."""
        if self.frame is None:
            return "no data from the simulator"
        s = self.state
        if not self.navigator.landed:
            return "not landed"
        if float(np.linalg.norm(s.velocity_mps)) > 0.5:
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
        self.say("armed" if armed else "disarmed")

    def set_mode(self, mode: FlightMode) -> str | None:
        problem = self.navigator.set_mode(mode, self.state) if self.frame else "no data from the simulator"
        if problem is None:
            self.say(f"mode {mode.name}")
        return problem

    # -- the tick ------------------------------------------------------------------------
    def tick(self, frame: SensorFrame) -> ActuatorCommand:
        dt = self.params.timestep_s if self.frame is None else max(1e-4, frame.state.time_s - self.frame.state.time_s)
        self.frame = frame
        state = self.state = frame.state if self.estimator is None else self.estimator.update(frame, self.sim.gps, dt)
        if self.scripted_hover is not None and not self.armed and self.ticks == 0:
            self.arm(True)
            self.navigator.goto(self.scripted_hover)
        guidance = self.navigator.update(state, dt)
        self.setpoint = guidance.setpoint
        if self.armed and guidance.setpoint is not None:
            decision = self.supervisor.update(state, guidance.setpoint, dt, self.navigator.home_m[2])
            command, self.controller, self.reason = decision.command, decision.controller, decision.reason
            self._switched = decision.switched or self.ticks_by_controller[decision.controller] == 0
        else:
            command = ActuatorCommand(thrust_n=np.zeros(4), tilt_rate_rads=np.zeros(self.params.n_actuators - 4))
            self.controller, self.reason = "idle", "disarmed" if not self.armed else "on the ground"
        if guidance.landed_now and self.armed:
            self.arm(False)
        self.ticks += 1
        self._last_command, self._guidance, self._dt = command, guidance, dt
        return command

    def after_tick(self) -> None:
        """The tick's bookkeeping, run after its command went out, while the simulator steps."""
        guidance, command = self._guidance, self._last_command
        if self.controller != "idle" and self._switched:
            self._switched = False
            self.say(f"{self.controller.upper()} flies" + (f": {self.reason}" if self.reason else ""),
                     mavlink.MAV_SEVERITY_WARNING if self.controller != POLICY and self.policy else mavlink.MAV_SEVERITY_INFO)
        self.ticks_by_controller[self.controller] += 1
        self._battery(command, self._dt)
        self._mission_events(guidance)
        if guidance.landed_now:
            self.say("landed")
        airborne = self.armed and not self.navigator.landed
        for finding in self.health.update(command, self.frame.state, self._dt, armed=self.armed, airborne=airborne):
            action = {1: FlightMode.HOLD, 2: FlightMode.LAND, 3: FlightMode.RTL}.get(self.actuator_failure_action)
            if finding.motor is not None:
                self.pid.degrade_motor(finding.motor, finding.share)
            if not finding.can_fly_on:
                self.supervisor.actuator_fault = f"{finding.actuator} failed"
            if not finding.can_fly_on and not airborne:
                self.say(f"actuator failure: {finding.message}; no control margin: disarming", mavlink.MAV_SEVERITY_EMERGENCY)
                self.arm(False)
            elif not finding.can_fly_on:
                self.say(f"actuator failure: {finding.message}; no control margin left: LAND", mavlink.MAV_SEVERITY_EMERGENCY)
                self.set_mode(FlightMode.LAND)
            elif action is not None:
                self.say(f"actuator failure: {finding.message}: {action.name}", mavlink.MAV_SEVERITY_CRITICAL)
                self.set_mode(action)
            else:
                self.say(f"actuator failure: {finding.message}; flying on", mavlink.MAV_SEVERITY_CRITICAL)
        self._check_failsafes(time.monotonic())
        if self.log:
            self._log_tick(self.frame, self._last_command)
        self._telemetry(self.frame.state.time_s)
        self._flush_statustext()

    def _mission_events(self, guidance) -> None:
        for seq in guidance.reached:
            self.reached.append(seq)
            self.gcs.send(self.mav.mission_item_reached_encode(seq))
            self.say(f"reached item {seq}")
        if guidance.current_changed or guidance.reached:
            self.gcs.send(self._mission_current())
        if guidance.finished:
            self.say("mission finished")
        if guidance.mode_changed_to is not None:
            self.say(f"mode {guidance.mode_changed_to.name}")

    def _battery(self, command: ActuatorCommand, dt: float) -> None:
        """A simple energy model: current grows as thrust^1.5 (momentum theory) from the hover current."""
        if self.armed:
            share = float(np.sum(command.thrust_n)) / self.params.hover_thrust_n / 4
            self.current_a = 0.5 + self.options.hover_current_a * max(share, 0.0) ** 1.5
        else:
            self.current_a = 0.0
        self.used_ah += self.current_a * dt / 3600.0

    def task_table(self) -> list[tuple[str, str]]:
        """(task, rate) as this autopilot runs them, for the start-up banner."""
        rate = f"{1.0 / self.params.timestep_s:g} Hz (each simulator frame)"
        tasks = [("estimator (" + ("sensors" if self.estimator else "truth") + ")", rate), ("navigator", rate),
                 ("supervisor: " + ("policy + PID" if self.policy else "PID"), rate)]
        if self.log:
            tasks.append(("flight log", rate))
        for msg_id, interval in self.intervals.items():
            if interval > 0:
                tasks.append((f"telemetry {mavlink.mavlink_map[msg_id].msgname}", f"{1.0 / interval:g} Hz"))
        tasks.append(("ground link and mission timeouts", f"between frames, at least {1 / MISSION_TIMEOUT_POLL_S:g} Hz"))
        return tasks

    def battery_remaining(self) -> float:
        return max(0.0, 1.0 - self.used_ah / self.options.battery_capacity_ah)

    def _mission_state(self) -> int:
        nav = self.navigator
        if not nav.items:
            return mavlink.MISSION_STATE_NO_MISSION
        if nav.finished:
            return mavlink.MISSION_STATE_COMPLETE
        if nav.mode is FlightMode.MISSION:
            return mavlink.MISSION_STATE_ACTIVE
        return mavlink.MISSION_STATE_PAUSED if nav.current > 0 else mavlink.MISSION_STATE_NOT_STARTED

    def _mission_current(self):
        return encode_mission_current(self.mav, self.navigator.current, len(self.navigator.items), self._mission_state())

    def status(self) -> VehicleStatus:
        state = self.state  # what the autopilot believes, as PX4 reports its estimate
        remaining = self.battery_remaining()
        throttle = float(np.mean(state.rotor_thrust_n)) / self.params.thrust_max_n
        return VehicleStatus(state=state, armed=self.armed, mode=self.navigator.mode, landed=self.navigator.landed,
                             home_m=self.navigator.home_m, origin=self.origin, mission_seq=self.navigator.current,
                             mission_total=len(self.navigator.items), mission_state=self._mission_state(),
                             armable=not self.armed and self.preflight_problem() is None, throttle=throttle,
                             battery_v=14.0 + 2.8 * remaining, battery_a=self.current_a, battery_remaining=remaining,
                             gps=self.sim.gps.geodetic if self.sim.gps else None)

    def _telemetry(self, time_s: float) -> None:
        due = [m for m, t in self._next_due.items() if time_s >= t and self.intervals[m] > 0]
        if not due:
            return
        status = self.status()
        for msg_id in due:
            if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                self._last_heartbeat_wall = time.monotonic()
            self.gcs.send(STREAMS[msg_id][0](self.mav, status))
            self._next_due[msg_id] = time_s + self.intervals[msg_id]

    def _log_tick(self, frame: SensorFrame, command: ActuatorCommand) -> None:
        """One /tick record. Measured values go out as float32, the precision the sim link carries
        them in (shorter JSON, faster to write and read); commands keep float64, so that a
        re-simulation encodes exactly what was sent."""
        s, sp, nav, f32 = frame.state, self.setpoint, self.navigator, _float32
        flying_policy = self.policy is not None and self.controller == POLICY
        estimate = "state" if self.estimator is None else {
            "position_m": f32(self.state.position_m), "velocity_mps": f32(self.state.velocity_mps),
            "quaternion_wxyz": f32(self.state.quaternion_wxyz), "angular_velocity_rads": f32(self.state.angular_velocity_rads)}
        record = {
            "time_s": s.time_s, "time_usec": frame.time_usec,
            "state": {"position_m": f32(s.position_m), "velocity_mps": f32(s.velocity_mps),
                      "quaternion_wxyz": f32(s.quaternion_wxyz), "angular_velocity_rads": f32(s.angular_velocity_rads),
                      "tilt_rad": f32(s.tilt_rad), "rotor_thrust_n": f32(s.rotor_thrust_n)},
            "sensors": {"specific_force_mps2": f32(frame.specific_force_mps2), "angular_rate_rads": f32(frame.angular_rate_rads),
                        "magnetic_field_gauss": f32(frame.magnetic_field_gauss), "pressure_hpa": frame.pressure_hpa,
                        "gps": None if self.sim.gps is None else list(self.sim.gps.geodetic)},
            "estimate": estimate,
            "setpoint": None if sp is None else {"position_m": sp.position_m, "yaw_rad": sp.yaw_rad},
            "observation": f32(self.policy.last_observation) if flying_policy else None,
            "action": f32(self.policy.last_action) if flying_policy else None,
            "command": {"thrust_n": command.thrust_n, "tilt_rate_rads": command.tilt_rate_rads},
            "controller": self.controller, "reason": self.reason, "armed": self.armed, "mode": nav.mode.name,
            "landed": nav.landed,
            "mission": {"current": nav.current, "total": len(nav.items), "finished": nav.finished, "reached": len(self.reached)},
        }
        self.log.tick(s.time_s, record, s.position_m, s.quaternion_wxyz)

    # -- the ground link ---------------------------------------------------------------
    def serve_ground(self, now: float) -> None:
        """Ground messages for as long as the ground link's time budget allows, then its timers."""
        if self.ground_budget.wait_s(now) == 0:
            until = now + self.ground_budget.credit_s
            self.commands.send_queued_parameters(until=until)
            for msg, sender in self.gcs.receive(now, until=until):
                try:
                    self._handle_ground_message(msg, sender, now)
                except Exception as exc:  # noqa: BLE001 - one bad message must never stop the flight
                    self.gcs.malformed += 1
                    self.say(f"ignored a {msg.get_type()}: {type(exc).__name__}: {exc}", mavlink.MAV_SEVERITY_WARNING)
            self.ground_budget.spend(time.monotonic() - now, time.monotonic())
        if now - self._last_mission_poll > MISSION_TIMEOUT_POLL_S:
            self._last_mission_poll = now
            for reply, address in self.mission.poll(now):
                self.gcs.send(reply, address)
        for note in self.mission.notes:
            self.say(note, mavlink.MAV_SEVERITY_WARNING)
        self.mission.notes.clear()
        if self.frame is not None:
            self._check_failsafes(now)
        if self.gcs.rejected_unsigned > self._rejected_reported and now - self._rejected_said_wall > 5.0:
            self.say(f"rejected {self.gcs.rejected_unsigned - self._rejected_reported} messages without a valid signature",
                     mavlink.MAV_SEVERITY_WARNING)
            self._rejected_reported, self._rejected_said_wall = self.gcs.rejected_unsigned, now
        if self.frame is not None and now - self._last_heartbeat_wall > 1.0:
            self._last_heartbeat_wall = now
            self.gcs.send(STREAMS[mavlink.MAVLINK_MSG_ID_HEARTBEAT][0](self.mav, self.status()))
        self._flush_statustext()

    def _check_failsafes(self, now: float) -> None:
        heard = max(self.gcs.peers.values()) if self.gcs.peers else None
        from_home = None if self.state is None else self.state.position_m - self.navigator.home_m
        for event in self.failsafe.check(now, heard, self.armed and not self.navigator.landed, self.battery_remaining(),
                                         from_home):
            self.say(f"failsafe: {event.message}", mavlink.MAV_SEVERITY_CRITICAL if event.mode else mavlink.MAV_SEVERITY_WARNING)
            if event.mode is not None and self.navigator.mode is not event.mode:
                self.set_mode(event.mode)

    def _handle_ground_message(self, msg, sender, now: float) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, AUTOPILOT_SYSTEM_ID):
            return
        peer = (sender, msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind.startswith("MISSION_") and kind != "MISSION_CURRENT":
            replies = self.mission.handle(msg, peer, now)
            for note in self.mission.notes:  # the reason before the MISSION_ACK that carries its code
                self.say(note, mavlink.MAV_SEVERITY_WARNING)
            self.mission.notes.clear()
            self._flush_statustext()
            for reply, address in replies:
                self.gcs.send(reply, address)
            if kind == "MISSION_SET_CURRENT" and self.navigator.set_current(msg.seq) is None:
                self.gcs.send(self._mission_current())
        else:
            self.commands.handle(msg, peer)

    # -- the process ---------------------------------------------------------------------
    def run(self, stop_after_s: float | None = None) -> int:
        """Fly until the simulator stops sending frames (or `stop_after_s` of simulated time)."""
        start = time.monotonic()
        last_frame_wall, just_answered = start, False
        self._awaiting_frames_since = start
        while True:
            now = time.monotonic()
            if self.frame is None:
                if now - self._awaiting_frames_since > self.options.first_frame_timeout_s:
                    self.say("no frames from the simulator", mavlink.MAV_SEVERITY_ERROR)
                    return 1
            elif now - last_frame_wall > self.options.frame_timeout_s:
                return 0
            elif not self.sim_link_lost and now - last_frame_wall > self._link_loss_wall_s():
                self.sim_link_lost = True
                self.say(f"simulator link lost: no frame for {now - last_frame_wall:.2f} s", mavlink.MAV_SEVERITY_CRITICAL)
                self.serve_ground(now)
            if (self.frame is None or self.sim_link_lost) and now - self._last_hello_wall > 0.5:
                self.sim.hello()  # where we are, for a simulator that starts (or restarts) after us
                self._last_hello_wall = now
            # just answered: poll briefly for the next frame (lockstep's comes in a few hundred µs) before sleeping in select()
            frame = self.sim.poll_frame(SPIN_S if just_answered else 0.0) if self.frame is not None else None
            just_answered = False
            readable = [] if frame is not None else self._wait_for_input(now)
            if frame is None and self.sim.sock in readable:
                frame = self.sim.poll_frame()
            ground_waiting = self.gcs.sock in readable or self._ground_work_queued()
            if frame is None and (ground_waiting or now - self._last_mission_poll > MISSION_TIMEOUT_POLL_S):
                self.serve_ground(time.monotonic())  # the ground link waits while a frame is due: control first
            if frame is not None:
                if self.sim.resets and self.frame is not None and frame.time_usec <= self.frame.time_usec:
                    self._simulator_reset()
                last_frame_wall = time.monotonic()
                if self.sim_link_lost:
                    self.sim_link_lost = False
                    self.say("simulator link regained", mavlink.MAV_SEVERITY_WARNING)
                if self.first_frame_wall is not None and self.frame is not None:
                    sim_s = frame.state.time_s - self.frame.state.time_s
                    wall_s = max(last_frame_wall - self.last_frame_wall, 1e-6)
                    self._speed = 0.99 * self._speed + 0.01 * min(sim_s / wall_s, 1000.0)
                if self.first_frame_wall is None:
                    self.first_frame_wall = last_frame_wall
                self.last_frame_wall = last_frame_wall
                self.deadlines.frame_arrived(self.sim.first_arrival_s, self.sim.passed_over)
                command = self.tick(frame)
                sent = time.monotonic()  # before the send: a stall after it must not make the command look late
                self.sim.send(frame.time_usec, command, self.armed)
                self.deadlines.command_sent(self.sim.arrival_s, sent)
                just_answered = True
                self.after_tick()
                if self.gcs_backlog_due(time.monotonic()):
                    self.serve_ground(time.monotonic())  # between frames, within the ground link's time budget
                if stop_after_s is not None and frame.state.time_s >= stop_after_s:
                    return 0

    def _wait_for_input(self, now: float) -> list:
        """Sleep until a frame comes, or ground messages can be served (they wait on the socket
        or in the link's queues, and the ground link has time left); the sockets readable."""
        wait = self.ground_budget.wait_s(now)
        if wait > 0:
            return select.select([self.sim.sock], [], [], min(wait, 0.05))[0]
        if self._ground_work_queued():
            return select.select([self.sim.sock], [], [], 0)[0]
        return select.select([self.sim.sock, self.gcs.sock], [], [], 0.05)[0]

    def gcs_backlog_due(self, now: float) -> bool:
        """Serve the ground link after a tick when its timers are due, or messages wait and it has
        time left (non-blocking check)."""
        if now - self._last_mission_poll > MISSION_TIMEOUT_POLL_S:
            return True
        if self.ground_budget.wait_s(now) > 0:
            return False
        return bool(self._ground_work_queued() or select.select([self.gcs.sock], [], [], 0)[0])

    def _ground_work_queued(self) -> bool:
        """Ground work already taken in: datagrams in the link's queues, parameter values to send."""
        return bool(self.gcs.queued or self.commands.parameters_to_send)

    def _link_loss_wall_s(self) -> float:
        """0.5 s of simulated time at the observed speed-up, in wall seconds (never under 0.25 s: a busy machine stalls that long)."""
        return max(0.5 / max(self._speed, 1e-3), 0.25)

    def _simulator_reset(self) -> None:
        self.say("simulator time went backwards: treating it as a restart", mavlink.MAV_SEVERITY_WARNING)
        self.arm(False)
        self.frame = None
        self.deadlines.reset()
        self._awaiting_frames_since = time.monotonic()
        if self.estimator is not None:
            self.estimator = SensorEstimator(self.origin)
        self.navigator.landed = True
        self._next_due = {msg_id: 0.0 for msg_id in STREAMS}

    def close(self) -> None:
        self._flush_statustext()
        self.sim.close()
        self.gcs.close()
        if self.log:
            self.log.close()


def _float32(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float32)
