"""Mission headings: NAV_WAYPOINT's param4, MPC_YAW_MODE, CONDITION_YAW (mission item and command) and the
yaw setpoint's slew rate (MPC_YAWRAUTO_MAX): the navigator alone, the flight core on the simulated physics
flown by the PID, and one loopback flight of the two processes."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.navigator import Navigator, NavigatorSettings, turn_toward
from autopilot.parameters import flight_parameters
from replay.flight_metrics import commanded_headings
from test_flight import wait_for
from test_flight_core import Flight
from vectorpilot.flight_log import read_messages
from vectorpilot.frames import GeodeticOrigin, euler_ned_frd, heading_deg_from_yaw, yaw_from_heading_deg
from vectorpilot.ground_station import GroundError, GroundStation
from vectorpilot.messages import VehicleState
from vectorpilot.mission import (CONDITION_YAW, FRAME_MISSION, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF,
                                 NAV_WAYPOINT, MissionItem, check_item, check_mission)
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import euler_to_quat
from vectorpilot_cli.harness import launch

HOME = GeodeticOrigin()
DT = 0.01
NAN = math.nan


def at(command, east, north, up, hold=0.0, yaw=NAN):
    lat, lon, _ = HOME.to_geodetic((east, north, 0.0))
    return MissionItem(command, 6, hold, 0.0, 0.0, yaw, lat, lon, up)


def takeoff(up=2.0, yaw=NAN):
    return MissionItem(NAV_TAKEOFF, 6, 0.0, 0.0, 0.0, yaw, 0.0, 0.0, up)


def condition_yaw(angle, rate=0.0, direction=0, relative=0):
    return MissionItem(CONDITION_YAW, FRAME_MISSION, angle, rate, direction, relative)


def heading_of(quaternion_wxyz) -> float:
    """MAVLink heading, degrees in [0, 360)."""
    return math.degrees(euler_ned_frd(np.asarray(quaternion_wxyz, dtype=float))[2]) % 360.0


def off(heading_deg: float, wanted_deg: float) -> float:
    return abs(math.remainder(heading_deg - wanted_deg, 360.0))


class Kinematic:
    """A vehicle that moves toward its setpoint (velocity 4/s times the error, at most 3 m/s) and turns
    toward its yaw at most 90 deg/s, with a starting heading."""

    def __init__(self, nav, heading_deg=90.0, turn_degps=90.0):
        self.nav, self.yaw, self.turn_rads = nav, yaw_from_heading_deg(heading_deg), math.radians(turn_degps)
        self.position, self.velocity, self.t = np.array([0.0, 0.0, 0.04]), np.zeros(3), 0.0
        self.log = []   # (t, position, heading deg, guidance)

    def state(self):
        return VehicleState(self.t, self.position.copy(), self.velocity.copy(), euler_to_quat(np.array([0, 0, self.yaw])),
                            np.zeros(3))

    def run(self, seconds):
        for _ in range(int(round(seconds / DT))):
            guidance = self.nav.update(self.state(), DT)
            self.log.append((self.t, self.position.copy(), heading_deg_from_yaw(self.yaw), guidance))
            if guidance.setpoint is not None:
                step = guidance.setpoint.position_m - self.position
                self.velocity = 4.0 * step / max(1.0, 4.0 * np.linalg.norm(step) / 3.0)
                self.position = self.position + self.velocity * DT
                self.yaw = turn_toward(self.yaw, guidance.setpoint.yaw_rad, self.turn_rads * DT)[0]
            self.t += DT
        return self

    def setpoint_headings(self):
        return [heading_deg_from_yaw(g.setpoint.yaw_rad) for *_, g in self.log if g.setpoint is not None]

    def reached_at(self):
        return {seq: t for t, _, _, g in self.log for seq in g.reached}


def fly(items, settings=None, heading_deg=90.0, turn_degps=90.0):
    nav = Navigator(settings or NavigatorSettings(), HOME)
    nav.set_mission(items)
    vehicle = Kinematic(nav, heading_deg, turn_degps)
    nav.arm(True, vehicle.state())
    assert nav.set_mode(FlightMode.MISSION, vehicle.state()) is None
    return nav, vehicle


# -- the navigator alone (pure) ------------------------------------------------------------------
def test_the_heading_turns_the_shortest_way_unless_a_direction_is_given_and_stops_on_the_target():
    yaw, arrived = turn_toward(math.radians(170), math.radians(-170), math.radians(5))
    assert yaw == pytest.approx(math.radians(175)) and not arrived          # across +-180, not the long way round
    yaw, _ = turn_toward(math.radians(170), math.radians(-170), math.radians(5), direction=-1)
    assert yaw == pytest.approx(math.radians(165))                          # clockwise: the long way
    assert turn_toward(0.0, 0.01, 0.05) == (pytest.approx(0.01), True)
    assert turn_toward(1.0, 1.0, 0.05, direction=1) == (pytest.approx(1.0), True)   # there: no whole turn


def test_mavlink_headings_and_internal_yaw_are_one_conversion_both_ways():
    assert yaw_from_heading_deg(0.0) == pytest.approx(math.pi / 2)           # north
    assert yaw_from_heading_deg(90.0) == pytest.approx(0.0, abs=1e-12)       # east
    assert yaw_from_heading_deg(200.0) == pytest.approx(math.radians(-110))
    for heading in (0.0, 45.0, 90.0, 200.0, 359.0):
        assert heading_deg_from_yaw(yaw_from_heading_deg(heading)) == pytest.approx(heading)


def test_the_setpoint_starts_at_the_armed_heading_and_turns_to_each_waypoints_yaw_no_faster_than_the_limit():
    settings = NavigatorSettings(yaw_rate_max_rads=math.radians(30))
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 0, 0, 2, hold=8, yaw=90), at(NAV_WAYPOINT, 3, 0, 2, hold=8, yaw=200)],
                       settings, heading_deg=20.0)
    vehicle.run(30.0)
    headings = vehicle.setpoint_headings()
    assert headings[0] == pytest.approx(20.0, abs=1e-6)        # the takeoff (param4 NaN) keeps the armed heading
    steps = [off(b, a) for a, b in zip(headings, headings[1:])]
    assert max(steps) <= 30.0 * DT + 1e-9 and max(steps) > 0.9 * 30.0 * DT
    reached = vehicle.reached_at()
    for seq, wanted in ((1, 90.0), (2, 200.0)):
        end_of_hold = [h for t, _, h, _ in vehicle.log if t <= reached[seq] + 8.0][-1]
        assert off(end_of_hold, wanted) < 1.0, seq


def test_a_nan_yaw_faces_the_next_waypoint_on_the_leg_and_keeps_its_heading_while_holding_there():
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 0, 0, 2), at(NAV_WAYPOINT, 0, 6, 2, hold=3), at(NAV_WAYPOINT, 6, 6, 2)])
    vehicle.run(25.0)
    reached = vehicle.reached_at()
    leg = [(p, h) for t, p, h, _ in vehicle.log if reached[1] + 2.5 < t < reached[2] and p[1] < 4.5]
    assert leg and all(off(h, 0.0) < 2.0 for _, h in leg)                 # flying north, facing north
    holding = [h for t, _, h, _ in vehicle.log if reached[2] < t < reached[2] + 3.0]
    assert max(holding) - min(holding) < 1.0                                # no spinning over the waypoint
    next_leg = [h for t, p, h, _ in vehicle.log if t > reached[2] + 5.0 and p[0] < 4.5]
    assert next_leg and all(off(h, 90.0) < 2.0 for h in next_leg)          # then east, toward the last one


@pytest.mark.parametrize("mode, wanted", [(1, 225.0), (2, 45.0), (3, 45.0), (5, 90.0)])
def test_the_other_heading_modes_face_home_away_from_it_along_the_path_or_keep_the_heading(mode, wanted):
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 0, 0, 2), at(NAV_WAYPOINT, 8, 8, 2)], NavigatorSettings(yaw_mode=mode))
    vehicle.run(20.0)
    mid_leg = [h for _, p, h, _ in vehicle.log if 4.0 < p[0] < 6.0]
    assert mid_leg and all(off(h, wanted) < 2.0 for h in mid_leg), (mode, mid_leg[:3])


def test_yaw_mode_4_turns_to_the_waypoint_before_it_moves_on():
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 0, 0, 2), at(NAV_WAYPOINT, -5, 0, 2)], NavigatorSettings(yaw_mode=4))
    vehicle.run(15.0)
    reached = vehicle.reached_at()
    turning = [(p, h) for t, p, h, _ in vehicle.log if t > reached[1] and off(h, 270.0) > 15.0]
    assert turning and all(abs(p[0]) < 0.05 for p, _ in turning)          # faced west before going west
    assert 2 in reached


def test_a_waypoints_hold_starts_only_once_the_vehicle_faces_its_heading():
    items = [takeoff(), at(NAV_WAYPOINT, 0, 0, 2, hold=1.0, yaw=270.0), at(NAV_WAYPOINT, 0, 3, 2)]
    nav, vehicle = fly(items, heading_deg=90.0, turn_degps=15.0)   # slower than the setpoint's 45 deg/s
    vehicle.run(20.0)
    reached = vehicle.reached_at()
    faced = next(t for t, _, h, _ in vehicle.log if t > reached[1] and off(h, 270.0) < 12.0)   # MIS_YAW_ERR
    assert faced - reached[1] > 5.0                        # the 180 deg turn at 15 deg/s took the time it took ...
    assert reached[2] > faced + 1.0                        # ... and the 1 s hold began after it
    moved_on = next(t for t, _, _, g in vehicle.log if g.setpoint is not None and g.setpoint.position_m[1] > 0.02)
    assert faced + 1.0 - DT <= moved_on <= faced + 1.0 + 0.1   # the next leg starts as the hold ends


def test_a_heading_not_reached_within_mis_yaw_tmt_stops_the_mission_in_hold_with_the_reason():
    items = [takeoff(), at(NAV_WAYPOINT, 0, 0, 2, hold=1.0, yaw=270.0), at(NAV_WAYPOINT, 0, 3, 2)]
    nav, vehicle = fly(items, NavigatorSettings(yaw_timeout_s=2.0), heading_deg=90.0, turn_degps=0.0)   # it cannot turn
    vehicle.run(10.0)
    failures = [(t, g.failure) for t, _, _, g in vehicle.log if g.failure]
    reached = vehicle.reached_at()
    assert len(failures) == 1 and "MIS_YAW_TMT" in failures[0][1]
    assert failures[0][0] == pytest.approx(reached[1] + 2.0, abs=2 * DT)
    assert nav.mode is FlightMode.HOLD and nav.current == 1 and 2 not in reached
    assert np.linalg.norm(vehicle.position - [0.0, 0.0, 2.0]) < 0.35                      # holding where it was


def test_a_condition_yaw_item_is_reached_at_once_and_its_heading_holds_for_the_next_waypoint_only():
    items = [takeoff(), at(NAV_WAYPOINT, 0, 0, 2), condition_yaw(0.0, rate=30.0, direction=1), at(NAV_WAYPOINT, 4, 0, 2, hold=12),
             at(NAV_WAYPOINT, 14, 0, 2)]
    nav, vehicle = fly(items)
    vehicle.run(30.0)
    reached = vehicle.reached_at()
    assert reached[2] == reached[1]                                         # the same tick as the waypoint before
    headings = vehicle.setpoint_headings()
    steps = [math.remainder(b - a, 360.0) for a, b in zip(headings, headings[1:])]
    turn = [s for (t, *_), s in zip(vehicle.log[1:], steps) if reached[2] < t < reached[2] + 8.0]
    assert all(0 <= s <= 30.0 * DT + 1e-9 for s in turn) and max(turn) > 0.29  # clockwise 90 -> 0, the long way, 30 deg/s
    left = next(t for t, _, _, g in vehicle.log if g.setpoint is not None and g.setpoint.position_m[0] > 4.02)
    assert left >= reached[3] + 12.0                                       # its hold began once it faced the heading
    end_of_hold = [h for t, _, h, _ in vehicle.log if t < left][-1]
    assert off(end_of_hold, 0.0) < 1.0                                     # the waypoint's NaN yaw did not undo it
    after = [h for t, p, h, _ in vehicle.log if t > left + 2.5 and p[0] < 12.0]
    assert after and all(off(h, 90.0) < 2.0 for h in after)                # the one after faces its waypoint again


def test_a_relative_condition_yaw_turns_by_its_angle_from_the_setpoint_and_a_waypoints_own_yaw_wins():
    items = [takeoff(), at(NAV_WAYPOINT, 0, 0, 2, hold=3, yaw=0.0), condition_yaw(270.0, relative=1),
             at(NAV_WAYPOINT, 0, 0, 2.2, hold=8), condition_yaw(100.0, direction=-1, relative=1),
             at(NAV_WAYPOINT, 0, 0, 2.4, hold=4), condition_yaw(10.0), at(NAV_WAYPOINT, 0, 0, 2.6, hold=6, yaw=300.0)]
    nav, vehicle = fly(items)
    vehicle.run(40.0)
    reached = vehicle.reached_at()
    end = {seq: [h for t, _, h, _ in vehicle.log if t <= reached[seq] + hold][-1] for seq, hold in ((3, 8.0), (5, 4.0), (7, 6.0))}
    assert end[3] == pytest.approx(270.0, abs=1.0)     # 0 + 270 clockwise: the long way, as asked
    turn = [h for t, _, h, _ in vehicle.log if reached[2] < t < reached[2] + 3.0]
    assert off(turn[-1], 135.0) < 2.0                   # 45 deg/s clockwise through 90 and 180
    assert end[5] == pytest.approx(170.0, abs=1.0)     # 270 - 100, counter-clockwise
    assert end[7] == pytest.approx(300.0, abs=1.0)     # the waypoint's own yaw over the CONDITION_YAW before it


def test_hold_keeps_the_target_and_a_return_faces_home_on_its_way_back():
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 6, 0, 2, hold=2, yaw=45.0), MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)],
                       NavigatorSettings(yaw_rate_max_rads=math.radians(90)))
    vehicle.run(6.0)
    assert nav.set_mode(FlightMode.HOLD, vehicle.state()) is None
    vehicle.run(6.0)
    assert off(vehicle.log[-1][2], 45.0) < 1.0                             # held: still turning to, then on, 45
    assert nav.set_mode(FlightMode.MISSION, vehicle.state()) is None
    vehicle.run(25.0)
    back = [h for _, p, h, _ in vehicle.log[-2500:] if 1.0 < p[0] < 3.0 and p[2] > 2.5]
    assert back and all(off(h, 270.0) < 2.0 for h in back)                 # flying west to home, facing it
    assert nav.landed


def test_loiter_times_param4_is_not_a_heading():
    nav, vehicle = fly([takeoff(), at(NAV_WAYPOINT, 0, 0, 2), at(NAV_LOITER_TIME, 0, 8, 2, hold=1, yaw=120.0)])
    vehicle.run(10.0)
    mid = [h for _, p, h, _ in vehicle.log if 4.5 < p[1] < 6.5]
    assert mid and all(off(h, 0.0) < 2.0 for h in mid)                     # faces the loiter point (north), not 120


def test_a_bad_condition_yaw_is_refused_with_the_reason():
    for item, text, code in [
            (condition_yaw(NAN), "CONDITION_YAW: angle (param1) nan deg is not a number", mavlink.MAV_MISSION_INVALID_PARAM1),
            (condition_yaw(math.inf), "angle (param1) inf", mavlink.MAV_MISSION_INVALID_PARAM1),
            (condition_yaw(90, rate=-5), "rate (param2) -5", mavlink.MAV_MISSION_INVALID_PARAM2),
            (condition_yaw(90, direction=2), "direction (param3) 2 is not -1", mavlink.MAV_MISSION_INVALID_PARAM3),
            (condition_yaw(90, relative=NAN), "param4 nan is not 0 (absolute) or 1 (relative)", mavlink.MAV_MISSION_INVALID_PARAM4)]:
        problem = check_item(item, HOME)
        assert problem is not None and problem[0] == code and text in problem[1], problem
    assert check_item(condition_yaw(270, rate=10, direction=-1, relative=1), HOME) is None
    seq, code, why = check_mission([takeoff(), condition_yaw(NAN)], HOME)
    assert seq == 1 and why.startswith("item 1: CONDITION_YAW: angle")


def test_the_flight_metrics_heading_is_the_one_the_navigator_commands():
    items = [takeoff(), at(NAV_WAYPOINT, 0, 0, 2, yaw=90), condition_yaw(30, relative=1), at(NAV_WAYPOINT, 1, 0, 2),
             at(NAV_WAYPOINT, 2, 0, 2), at(NAV_LOITER_TIME, 2, 0, 2, yaw=5), condition_yaw(200), at(NAV_LAND, 2, 0, 0)]
    assert commanded_headings(items) == [None, 90, None, 120, None, None, None, 200]


# -- the flight core on the simulated physics, flown by the PID ----------------------------------------
def hold_ends(records, seqs):
    """Per item seq, the last tick while it was current (before the mission finished)."""
    return {seq: [r for r in records if r["mission"]["current"] == seq and not r["mission"]["finished"]][-1] for seq in seqs}


def test_the_pid_faces_each_waypoints_heading_by_the_end_of_its_hold_and_the_setpoint_turns_within_the_limit():
    flight = Flight("quadcopter", controller="pid")
    flight_parameters(flight.core).set("MPC_YAWRAUTO_MAX", 60.0, save=False)
    flight.core.set_mission([takeoff(1.5), at(NAV_WAYPOINT, 0, 0, 1.5, hold=4, yaw=90), at(NAV_WAYPOINT, 3, 0, 1.5, hold=4, yaw=200),
                             condition_yaw(330), at(NAV_WAYPOINT, 3, 2, 1.5, hold=4), at(NAV_LAND, 3, 2, 0)])
    flight.run(0.05)
    flight.core.arm(True)
    assert flight.core.set_mode(FlightMode.MISSION) is None
    flight.run(40.0, until=lambda f: f.core.navigator.finished and not f.core.armed)
    assert flight.core.navigator.finished and flight.core.reached == [0, 1, 2, 3, 4, 5]
    ends = hold_ends(flight.records, (1, 2, 4))
    for seq, wanted in ((1, 90.0), (2, 200.0), (4, 330.0)):
        assert off(heading_of(ends[seq]["state"]["quaternion_wxyz"]), wanted) < 5.0, seq
    yaws = [r["setpoint"]["yaw_rad"] for r in flight.records if r["setpoint"] is not None]
    steps = np.abs(np.remainder(np.diff(yaws) + math.pi, 2 * math.pi) - math.pi)
    assert steps.max() <= math.radians(60.0) * 0.01 + 1e-9


# -- one loopback flight: sitl and autopilot as processes, the mission and commands over MAVLink ----------
def test_a_loopback_mission_flies_its_headings_and_condition_yaw_commands_are_obeyed_or_refused(tmp_path):
    items = [takeoff(1.5), at(NAV_WAYPOINT, 0, 0, 1.5, hold=4, yaw=90), at(NAV_WAYPOINT, 3, 0, 1.5, hold=4, yaw=200),
             condition_yaw(330), at(NAV_WAYPOINT, 3, 2, 1.5, hold=5)]
    processes = launch(tmp_path, "tiltrotor", controller="pid")
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        with pytest.raises(GroundError, match="DENIED.*not armed"):
            link.command(mavlink.MAV_CMD_CONDITION_YAW, 90.0, 0.0, 0.0, 0.0)
        link.upload(items)
        link.arm()
        link.start_mission()
        wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "mission finished" in m.text, 90)
        with pytest.raises(GroundError, match="DENIED.*CONDITION_YAW: angle \\(param1\\) nan"):
            link.command(mavlink.MAV_CMD_CONDITION_YAW, math.nan, 0.0, 0.0, 0.0)
        link.command(mavlink.MAV_CMD_CONDITION_YAW, 60.0, 30.0, -1.0, 1.0)   # 60 deg counter-clockwise: 330 -> 270
        wait_for(link, lambda m: off(math.degrees(m.yaw) % 360.0, 270.0) < 3.0, 30, types=("ATTITUDE",))
        link.set_mode("LAND")
        wait_for(link, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 30)
    finally:
        processes.stop()
    ticks = [m for topic, _, m in read_messages(processes.log_path, ["/tick"]) if topic == "/tick"]
    ends = hold_ends(ticks, (1, 2, 4))
    for seq, wanted in ((1, 90.0), (2, 200.0), (4, 330.0)):
        assert off(heading_of(ends[seq]["state"]["quaternion_wxyz"]), wanted) < 5.0, seq
    yaws = np.array([t["setpoint"]["yaw_rad"] for t in ticks if t["setpoint"] is not None])
    assert len(np.unique(np.round(yaws, 3))) > 100                           # the log carries the turning setpoint
    steps = np.abs(np.remainder(np.diff(yaws) + math.pi, 2 * math.pi) - math.pi)
    assert steps.max() <= math.radians(45.0) * 0.01 * 1.05                 # MPC_YAWRAUTO_MAX's default, per 10 ms tick
