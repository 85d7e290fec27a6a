"""The flight core driven in-process on the simulator's physics (`sitl.world.SimWorld`): arming,
modes, missions, the battery, actuator failures and failsafes, with no sockets and no processes."""

import math
import socket

import numpy as np
import pytest

from autopilot.flight_core import NO_DATA, SETTLING, FlightCore
from autopilot.ground_port import GroundPort
from autopilot.ground_service import GroundService
from autopilot.mission_store import MissionStore
from autopilot.parameters import flight_parameters
from autopilot.statustext import STATUSTEXT_CHARS, StatusTextChunker
from sitl.faults import FaultConfig
from sitl.world import SimWorld
from vectorpilot.events import Event, EventKind, Severity
from vectorpilot.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import tilt_cosine
from vectorpilot.simlink import new_mavlink
from vectorpilot.simlink_codec import parse_datagram
from vectorpilot.vehicle import load_vehicle


class Flight:
    """A flight core flying a simulated vehicle, tick by tick; the clock is the simulated one."""

    def __init__(self, vehicle: str = "quadcopter", controller: str = "pid", faults: FaultConfig = FaultConfig(),
                 estimator: str = "truth"):
        params = load_vehicle(vehicle)
        self.world = SimWorld(params, faults=faults)
        self.core = FlightCore(params, controller=controller, estimator=estimator)
        self.events: list[Event] = []
        self.records = []
        self.gps = None
        self.ground_heard_s: float | None = None

    def run(self, seconds: float, until=None) -> None:
        for _ in range(int(round(seconds * 100))):
            frame = self.world.frame()
            self.gps = self.world.gps_fix(frame) or self.gps
            outcome = self.core.step(frame, frame.state.time_s, self.gps, self.ground_heard_s)
            self.world.apply(outcome.command)
            self.world.step()
            self.events += outcome.events
            self.records.append(outcome.record)
            if until is not None and until(self):
                return

    def kinds(self, kind: EventKind) -> list[Event]:
        return [e for e in self.events + self.core.take_events() if e.kind is kind]

    def take_off(self, seconds: float = 4.0) -> None:
        self.run(0.05)
        self.core.arm(True)
        assert self.core.set_mode(FlightMode.TAKEOFF) is None
        self.run(seconds)


def test_arming_needs_data_from_the_simulator_and_a_vehicle_at_rest():
    flight = Flight()
    assert flight.core.preflight_problem() == NO_DATA
    assert flight.core.set_mode(FlightMode.TAKEOFF) == NO_DATA
    flight.run(0.05)
    assert flight.core.preflight_problem() is None
    flight.core.arm(True)
    assert [e.fields for e in flight.kinds(EventKind.ARMING)] == [{"armed": True}]


def test_arming_on_the_sensor_estimator_waits_until_it_has_settled():
    flight = Flight(estimator="sensors")
    flight.run(1.0)
    assert flight.core.preflight_problem() == SETTLING     # 1 s after the first GPS fix
    flight.run(1.05)
    assert flight.core.preflight_problem() is None
    state = flight.core.state
    assert np.linalg.norm(state.position_m - flight.world.frame().state.position_m) < 0.05


def test_a_takeoff_climbs_to_the_takeoff_altitude_and_switches_itself_to_hold():
    flight = Flight()
    flight.core.navigator.settings.takeoff_altitude_m = 1.5
    flight.take_off(6.0)
    modes = [e.fields["mode"] for e in flight.kinds(EventKind.MODE)]
    assert modes == ["TAKEOFF", "HOLD"]
    assert abs(flight.world.frame().state.position_m[2] - 1.5) < 0.15
    last = flight.records[-1]
    assert last["mode"] == "HOLD" and last["armed"] and not last["landed"]


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_a_mission_is_flown_item_by_item_and_ends_landed_and_disarmed(vehicle):
    flight = Flight(vehicle, controller="policy")
    home = flight.core.origin
    lat, lon, _ = home.to_geodetic((1.0, 0.0, 0.0))
    flight.core.set_mission([MissionItem(NAV_TAKEOFF, altitude_m=1.5), MissionItem(NAV_WAYPOINT, latitude_deg=lat,
                             longitude_deg=lon, altitude_m=1.5), MissionItem(NAV_LAND, latitude_deg=lat, longitude_deg=lon)])
    flight.run(0.05)
    flight.core.arm(True)
    assert flight.core.set_mode(FlightMode.MISSION) is None
    flight.run(30.0, until=lambda f: not f.core.armed)
    assert [e.fields["seq"] for e in flight.kinds(EventKind.ITEM_REACHED)] == [0, 1, 2]
    assert not flight.core.armed and flight.core.navigator.finished
    assert flight.kinds(EventKind.LANDED)
    flown_by = {e.fields["controller"] for e in flight.kinds(EventKind.CONTROLLER)}
    # a ground-trained policy (the quadcopter's) flies it all; the paper's leaves lift-off and touchdown to the PID
    assert flown_by == ({"policy"} if flight.core.policy.ground else {"pid", "policy"})
    assert flight.records[-1]["mission"]["reached"] == 3


def test_the_battery_drains_with_thrust_and_a_critical_battery_lands_the_vehicle():
    flight = Flight()
    flight.core.battery.settings.capacity_ah = 0.02   # about six seconds of hover
    flight.core.failsafe.settings.battery_action = 2
    flight.take_off(3.0)
    assert flight.core.battery.current_a > 10.0
    flight.run(12.0, until=lambda f: not f.core.armed)
    failsafes = flight.kinds(EventKind.FAILSAFE)
    assert [e.text.split(":")[1].strip().split()[1] for e in failsafes] == ["low", "critical"]
    assert failsafes[-1].fields["mode"] == "LAND" and failsafes[-1].severity is Severity.CRITICAL
    assert not flight.core.armed and flight.core.battery.remaining <= flight.core.failsafe.settings.battery_critical


def test_a_motor_failing_in_flight_without_a_control_margin_hands_over_to_the_pid_and_lands_upright():
    flight = Flight(controller="policy", faults=FaultConfig(motor_thrust_scale=(1.0, 1.0, 0.3, 1.0), faults_from_s=4.0))
    flight.take_off(3.0)
    flight.run(12.0, until=lambda f: not f.core.armed)
    (failure,) = flight.kinds(EventKind.ACTUATOR)
    assert {k: failure.fields[k] for k in ("actuator", "can_fly_on", "action")} == \
        {"actuator": "motor back", "can_fly_on": False, "action": "LAND"}
    assert 0.2 < failure.fields["share"] < 0.4   # the motor gives about 30% of its thrust
    assert failure.severity is Severity.EMERGENCY
    assert flight.core.supervisor.actuator_fault == "motor back failed" and flight.core.controller == "idle"
    assert not flight.core.armed and flight.core.navigator.landed
    assert tilt_cosine(flight.world.frame().state.quaternion_wxyz) > 0.9


def test_a_ground_link_lost_in_flight_returns_the_vehicle_home_when_told_to():
    flight = Flight()
    flight.core.failsafe.settings.link_loss_action = 2
    flight.core.failsafe.settings.link_loss_timeout_s = 1.0
    flight.ground_heard_s = 0.0   # heard once, at the start, then never again
    flight.take_off(3.0)
    (lost,) = flight.kinds(EventKind.FAILSAFE)
    assert lost.fields["mode"] == "RTL" and flight.core.navigator.mode is FlightMode.RTL


def test_parameters_declared_beside_their_settings_change_the_running_core(tmp_path):
    core = FlightCore(load_vehicle("tiltrotor"), controller="pid")
    table = flight_parameters(core, tmp_path)
    assert len(table) == len(set(table.names()))
    table.set("MIS_TAKEOFF_ALT", 4.0)
    table.set("SUP_DEADLINE_MS", 2.0)
    table.set("PID_RATE_P_Y", 9.0)
    table.set("BAT_CAPACITY", 5000)
    table.set("COM_ACT_FAIL_ACT", 2.4)   # an integer parameter: rounded
    assert core.navigator.settings.takeoff_altitude_m == 4.0
    assert core.supervisor.settings.deadline_s == pytest.approx(0.002)
    assert core.pid.gains.rate_p[2] == 9.0
    assert core.battery.settings.capacity_ah == pytest.approx(5.0)
    assert core.failsafe.settings.actuator_failure_action == 2
    reloaded = FlightCore(load_vehicle("tiltrotor"), controller="pid")
    assert flight_parameters(reloaded, tmp_path).load() == []
    assert reloaded.navigator.settings.takeoff_altitude_m == 4.0 and reloaded.pid.gains.rate_p[2] == 9.0
    with pytest.raises(ValueError, match="outside"):
        table.set("GF_MAX_VER_DIST", 500)
    with pytest.raises(ValueError, match="no policy"):
        table.set("SYS_FAIL_POLICY", 1)


def test_a_long_status_text_goes_out_in_chunks_under_one_id():
    mav = new_mavlink(1, 1)
    chunker = StatusTextChunker()
    text = "x" * (2 * STATUSTEXT_CHARS)
    messages = chunker.encode(mav, 4, text)
    assert [len(m.text.rstrip(b"\0") if isinstance(m.text, bytes) else m.text) for m in messages] == [50, 50, 0]
    assert len({m.id for m in messages}) == 1 and messages[0].id != 0
    assert chunker.encode(mav, 4, "short")[0].id == 0


def test_the_ground_side_turns_events_into_the_messages_ground_tools_read(tmp_path):
    core = FlightCore(load_vehicle("quadcopter"), controller="pid")
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    port = GroundPort(1, 1, ("127.0.0.1", 0), [listener.getsockname()])
    ground = GroundService(core, port, flight_parameters(core), MissionStore(tmp_path))
    try:
        ground.publish([Event(EventKind.ITEM_REACHED, "reached item 3", fields={"seq": 3}),
                        Event(EventKind.MISSION, "current item 4", Severity.DEBUG, {"change": "current", "seq": 4}),
                        Event(EventKind.FAILSAFE, "failsafe: battery low", Severity.CRITICAL, {"mode": None})])
        ground.flush()
        rx = new_mavlink(255, 190)
        received = [m for _ in range(4) for m in parse_datagram(rx, listener.recvfrom(4096)[0])]
    finally:
        port.close()
        listener.close()
    assert [m.get_type() for m in received] == ["MISSION_ITEM_REACHED", "MISSION_CURRENT", "STATUSTEXT", "STATUSTEXT"]
    assert received[0].seq == 3 and received[1].seq == 0   # MISSION_CURRENT reports the core's own current item
    assert [(m.severity, m.text) for m in received[2:]] == [(Severity.INFO, "reached item 3"),
                                                            (Severity.CRITICAL, "failsafe: battery low")]
    assert [e.text for e in ground.said] == ["reached item 3", "failsafe: battery low"]   # DEBUG stays in the log


def test_a_non_finite_policy_output_is_caught_the_same_tick():
    flight = Flight(controller="policy")
    flight.take_off(3.0)
    flight.core.inject_policy_failure(True)
    flight.run(0.01)
    assert flight.core.controller == "pid" and flight.core.reason == "policy output not finite"
    assert math.isfinite(float(np.sum(flight.records[-1]["command"]["thrust_n"])))
