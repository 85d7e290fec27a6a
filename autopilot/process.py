"""The autopilot process: the shell around the flight core that does its I/O and keeps its time.

Each sensor frame is one control tick (100 Hz, the policy's training rate; in lockstep the
simulator's clock drives it, so a run is deterministic). The data flows one way:

    frame in -> core.control() -> its command out to the simulator at once
             -> core.conclude(control) -> the /tick record to the log; the events to the log and
                the ground link; the telemetry that is due

    task          period        what
    estimator     every tick    state estimate: the simulator's state (the paper's assumption) or
                                the complementary filter on IMU, magnetometer, barometer and GPS
    navigator     every tick    flight mode and mission -> setpoint (the carrot)
    supervisor    every tick    RL actor or PID -> actuator command, with the reason
    log           every tick    MCAP record
    telemetry     per message   HEARTBEAT 1 Hz, ATTITUDE 10 Hz, ... (SET_MESSAGE_INTERVAL changes them)

Between frames the shell lets the ground side serve (`autopilot.ground_service`, within its
time budget), says hello to a simulator that is not there yet, notices a lost, late or
restarted simulator, and keeps the tick deadlines: a tick is missed when the next frame
arrived (by the kernel's stamp) before its command went out (`vectorpilot.timing.TickDeadlines`).
"""

from __future__ import annotations

import dataclasses
import select
import time

import numpy as np

from autopilot.battery import BatterySettings
from autopilot.flight_core import ControlStep, FlightCore
from autopilot.link_delay import REQUEST_EVERY_S
from autopilot.ground_port import GCS_BIND_PORT, GroundPort
from autopilot.ground_service import MISSION_TIMEOUT_POLL_S, GroundService
from autopilot.live_view import LiveView
from autopilot.log_writer import FlightLog
from autopilot.mission_store import MissionStore, StoreError
from autopilot.parameters import flight_parameters
from autopilot.simclient import AUTOPILOT_COMPONENT_ID, AUTOPILOT_SYSTEM_ID, SimClient
from autopilot.summary import AutopilotSummary
from autopilot.supervisor import COMPUTE_CLOCK
from vectorpilot.events import Event, EventKind, Severity
from vectorpilot.modes import FlightMode
from vectorpilot.simlink import LOCKSTEP_SPIN_S, SIM_HOST, SIM_PORT
from vectorpilot.timing import TickDeadlines
from vectorpilot.vehicle import VehicleParams

HELLO_S = 0.5          # how often to tell a missing simulator where we are
WAIT_S = 0.05          # the longest sleep between looks at the sockets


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
    foxglove_port: int | None = None         # serve the log's channels live on ws://127.0.0.1:PORT (0: any free port)
    realtime: bool = False                   # enforce the policy's compute deadline
    estimator: str = "truth"                 # "truth" (the simulator's state) or "sensors" (autopilot.estimator)
    log_metadata: dict = dataclasses.field(default_factory=dict)  # written into the log (e.g. the sitl's faults)
    signing_key: bytes | None = None         # MAVLink 2 signing on the ground link
    frame_timeout_s: float = 5.0             # wall seconds without a frame that end the flight
    first_frame_timeout_s: float = 30.0
    battery: BatterySettings = dataclasses.field(default_factory=BatterySettings)
    spin_s: float = LOCKSTEP_SPIN_S          # after a command, poll this long for the next frame before sleeping
    parameters: dict = dataclasses.field(default_factory=dict)  # ground parameters set for this run over the
    # stored ones (`autopilot --param NAME=VALUE`), not saved: the stored file stays as the ground tools left it
    hold_on_ground: bool = False             # lockstep: while the vehicle waits on the ground for a ground tool (ready
    # to arm, its estimator settled; or landed and disarmed after a flight) leave the next frame unanswered
    # (simulated time stands still) until it is armed in a mode other than HOLD, so a flight a ground tool sets up
    # is the same flight in simulated time, and ends on the same tick, however long the tool took


class AutopilotProcess:
    """The flight core, its ground side, the sim link and the log; `run()` is the process's life."""

    def __init__(self, params: VehicleParams, options: AutopilotOptions | None = None):
        self.params = params
        self.options = opts = options or AutopilotOptions()
        self.core = core = FlightCore(params, controller=opts.controller, policy_path=opts.policy_path,
                                      estimator=opts.estimator, deadline_clock=COMPUTE_CLOCK if opts.realtime else None,
                                      battery=opts.battery)
        metadata = {"vehicle": params.kind, "controller": opts.controller, "policy": str(opts.policy_path or "shipped"),
                    "estimator": opts.estimator, "realtime": str(opts.realtime), **opts.log_metadata}
        # the log's channels: to the file, and to the live view's clients (built when either is asked for)
        self.log = FlightLog(opts.log_path, metadata) if opts.log_path or opts.foxglove_port is not None else None
        self.live = LiveView(self.log.context, opts.foxglove_port) if opts.foxglove_port is not None else None
        self.port = GroundPort(AUTOPILOT_SYSTEM_ID, AUTOPILOT_COMPONENT_ID, opts.gcs_bind, opts.gcs_targets,
                               on_traffic=self.log.mavlink if self.log else None, signing_key=opts.signing_key)
        store = MissionStore(opts.state_dir)
        self.ground = GroundService(core, self.port, flight_parameters(core, opts.state_dir), store, self.log)
        for warning in self.ground.parameters.load():
            self.ground.say(warning, Severity.WARNING, EventKind.PARAMETER)
        for name, value in opts.parameters.items():
            value = self.ground.parameters.set(name, value, save=False)
            self.ground.say(f"{name} = {value:g} for this run (not saved)", Severity.INFO, EventKind.PARAMETER,
                            name=name, value=value)
        if self.log:
            table = self.ground.parameters
            self.log.parameters({name: table.get(name).get() for name in table.names()})
        try:
            core.navigator.items = store.load()
        except StoreError as exc:
            self.ground.say(f"{exc}; starting with no mission", Severity.WARNING, EventKind.MISSION, change="cleared")
        if self.log:
            self.log.mission(core.navigator.items, core.origin)
        self.ground.publish(core.take_events())   # what start-up had to say (a policy that did not load)
        self.sim = SimClient(params, opts.sim_host, opts.sim_port)
        self.deadlines = TickDeadlines()  # real time: ticks whose command went out after the next frame came
        self.sim_link_lost = False
        self.first_frame_wall: float | None = None
        self.last_frame_wall: float | None = None
        self._speed = 1.0   # observed simulated seconds per wall second
        self._last_hello_wall = 0.0
        self._last_timesync_wall = 0.0
        self._awaiting_frames_since = time.monotonic()

    def say(self, text: str, severity: Severity, **fields) -> None:
        """An event of the shell: the simulator link."""
        self.ground.publish([Event(EventKind.LINK, text, severity, {"link": "simulator", **fields})])

    def task_table(self) -> list[tuple[str, str]]:
        """(task, rate) as this autopilot runs them, for the start-up banner."""
        from pymavlink.dialects.v20 import common as mavlink

        rate = f"{1.0 / self.params.timestep_s:g} Hz (each simulator frame)"
        tasks = [(f"estimator ({self.core.estimator_kind})", rate), ("navigator", rate),
                 ("supervisor: " + ("policy + PID" if self.core.policy else "PID"), rate)]
        if self.log and self.log.path:
            tasks.append(("flight log", rate))
        if self.live:
            tasks.append((f"live view {self.live.url}", f"{rate}, to subscribed clients"))
        for msg_id, interval in self.ground.telemetry.intervals.items():
            if interval > 0:
                tasks.append((f"telemetry {mavlink.mavlink_map[msg_id].msgname}", f"{1.0 / interval:g} Hz"))
        tasks.append(("ground link and mission timeouts", f"between frames, at least {1 / MISSION_TIMEOUT_POLL_S:g} Hz"))
        return tasks

    # -- the loop ------------------------------------------------------------------------
    def run(self, stop_after_s: float | None = None) -> int:
        """Fly until the simulator stops sending frames (or `stop_after_s` of simulated time)."""
        core, ground, sim = self.core, self.ground, self.sim
        last_frame_wall, just_answered = time.monotonic(), False
        self._awaiting_frames_since = last_frame_wall
        held, held_since, resends_seen = None, 0.0, 0   # the frame left unanswered while the vehicle waits on the ground
        flown = False   # armed and released from a hold at least once: a later landed disarm holds time again
        while True:
            now = time.monotonic()
            if held is not None and sim.duplicates != resends_seen:
                resends_seen, last_frame_wall = sim.duplicates, now  # the simulator resends the held frame: it is there
            if core.frame is None:
                if now - self._awaiting_frames_since > self.options.first_frame_timeout_s:
                    self.say("no frames from the simulator", Severity.ERROR, state="never heard")
                    return 1
            elif now - last_frame_wall > self.options.frame_timeout_s:
                return 0
            elif not self.sim_link_lost and now - last_frame_wall > self._link_loss_wall_s():
                self.sim_link_lost = True
                self.say(f"simulator link lost: no frame for {now - last_frame_wall:.2f} s", Severity.CRITICAL, state="lost")
                ground.serve(now)
            if (core.frame is None or self.sim_link_lost) and now - self._last_hello_wall > HELLO_S:
                sim.hello()  # where we are, for a simulator that starts (or restarts) after us
                self._last_hello_wall = now
            # just answered: poll briefly for the next frame (lockstep's comes in a few hundred µs) before sleeping
            # in select(); in real time it is a period away
            spin_s = self.options.spin_s if just_answered and not self.options.realtime else 0.0
            frame = sim.poll_frame(spin_s, drain=self.options.realtime) if core.frame is not None else None
            just_answered = False
            readable = [] if frame is not None else self._wait_for_input(now)
            if frame is None and sim.sock in readable:
                frame = sim.poll_frame()
            ground_waiting = self.port.sock in readable or ground.work_queued()
            if frame is None and (ground_waiting or ground.timers_due(now)):
                ground.serve(time.monotonic())  # the ground link waits while a frame is due: control first
            if held is not None:
                ground.send_telemetry(time.monotonic() - held_since)  # on the wall clock while simulated time stands still
                ground.flush()
                if not core.armed or core.navigator.mode is FlightMode.HOLD:
                    continue
                frame, held, flown = held, None, True   # the flight is set up: answer the held frame, and time runs
                sim.arrival_s = sim.first_arrival_s = time.monotonic()  # its answer is not late: it was held
                ground.telemetry.reset()
            elif frame is not None and self.options.hold_on_ground and core.frame is not None \
                    and self._waits_on_ground(flown):
                # Decided on the frames before this one (simulated time, so the same frame every time).
                held, held_since = frame, time.monotonic()
                last_frame_wall = held_since
                ground.telemetry.reset()  # the streams run on the wall clock from 0 while time stands still
                waiting = "landed and disarmed" if flown else "ready to arm"
                self.say(f"{waiting}: holding simulated time at {frame.state.time_s:.2f} s until the vehicle is armed "
                         f"and flying", Severity.INFO, state="holding")
                continue
            if frame is None:
                continue
            if sim.resets and core.frame is not None and frame.time_usec <= core.frame.time_usec:
                self._simulator_reset()
            last_frame_wall = time.monotonic()
            if self.sim_link_lost:
                self.sim_link_lost = False
                self.say("simulator link regained", Severity.WARNING, state="regained")
            self._track_speed(frame, last_frame_wall)
            self.deadlines.frame_arrived(sim.first_arrival_s, sim.passed_over)
            control = core.control(frame, sim.gps)
            sent = time.monotonic()  # before the send: a stall after it must not make the command look late
            sim.send(frame.time_usec, control.command, core.armed)
            self.deadlines.command_sent(sim.arrival_s, sent)
            just_answered = True
            self._measure_link_delay(sent)
            self._after_tick(control, frame.state.time_s)
            if ground.backlog_due(time.monotonic()):
                ground.serve(time.monotonic())  # between frames, within the ground link's time budget
            if stop_after_s is not None and frame.state.time_s >= stop_after_s:
                return 0

    def _measure_link_delay(self, now: float) -> None:
        """Real time: a TIMESYNC request every REQUEST_EVERY_S, and the round trips answered so far
        to the flight core's link delay (in lockstep the simulator waits for every answer: no delay)."""
        sim = self.sim
        if not self.options.realtime:
            return
        if now - self._last_timesync_wall >= REQUEST_EVERY_S:
            sim.request_timesync()
            self._last_timesync_wall = now
        if sim.round_trips_s:
            for seconds in sim.round_trips_s:
                self.core.link_delay.add_round_trip(seconds)
            sim.round_trips_s.clear()

    def _waits_on_ground(self, flown: bool) -> bool:
        """Before the first flight: ready to arm. After one: landed and disarmed (a disarm in the air
        is not waiting: the vehicle falls, in simulated time)."""
        core = self.core
        if not flown:
            return core.preflight_problem() is None
        return not core.armed and core.navigator.landed

    def _after_tick(self, control: ControlStep, time_s: float) -> None:
        """The tick's second half, while the simulator steps: record, events, telemetry."""
        log = self.log
        record = self.core.conclude(control, time.monotonic(), self.ground.heard_s, record=log is not None and log.wants_ticks())
        if record is not None:
            log.tick(record)
        elif log is not None:
            log.clock(time_s)  # the events that follow are stamped with this tick's time
        self.ground.publish(self.core.take_events())
        self.ground.send_telemetry(time_s)
        self.ground.flush()

    def _track_speed(self, frame, arrived_wall: float) -> None:
        if self.first_frame_wall is not None and self.core.frame is not None:
            sim_s = frame.state.time_s - self.core.frame.state.time_s
            wall_s = max(arrived_wall - self.last_frame_wall, 1e-6)
            self._speed = 0.99 * self._speed + 0.01 * min(sim_s / wall_s, 1000.0)
        if self.first_frame_wall is None:
            self.first_frame_wall = arrived_wall
        self.last_frame_wall = arrived_wall

    def _wait_for_input(self, now: float) -> list:
        """Sleep until a frame comes, or ground messages can be served (they wait on the socket
        or in the port's queues, and the ground link has time left); the sockets readable."""
        wait = self.ground.budget.wait_s(now)
        if wait > 0:
            return select.select([self.sim.sock], [], [], min(wait, WAIT_S))[0]
        if self.ground.work_queued():
            return select.select([self.sim.sock], [], [], 0)[0]
        return select.select([self.sim.sock, self.port.sock], [], [], WAIT_S)[0]

    def _link_loss_wall_s(self) -> float:
        """0.5 s of simulated time at the observed speed-up, in wall seconds (never under 0.25 s: a busy machine stalls that long)."""
        return max(0.5 / max(self._speed, 1e-3), 0.25)

    def _simulator_reset(self) -> None:
        self.say("simulator time went backwards: treating it as a restart", Severity.WARNING, state="restarted")
        self.core.reset()
        self.deadlines.reset()
        self._awaiting_frames_since = time.monotonic()
        self.ground.telemetry.reset()

    def summary(self, hover_m: np.ndarray | None = None) -> AutopilotSummary:
        return AutopilotSummary.of(self, hover_m)

    def close(self) -> None:
        self.ground.flush()
        self.sim.close()
        self.port.close()
        if self.live:
            self.live.close()
        if self.log:
            self.log.close()
