"""The navigator alone, flown by a kinematic vehicle that moves toward its setpoint."""

import math

import numpy as np
import pytest

from autopilot.navigator import Navigator, NavigatorSettings
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import VehicleState
from vectorpilot.mission import (DO_CHANGE_SPEED, FRAME_MISSION, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF,
                                 NAV_WAYPOINT, MissionItem)
from vectorpilot.modes import FlightMode

HOME = GeodeticOrigin()
DT = 0.01


def at(command, east, north, up, p1=0.0, p2=0.0, autocontinue=True):
    lat, lon, _ = HOME.to_geodetic((east, north, 0.0))
    return MissionItem(command, 6, p1, p2, 0.0, math.nan, lat, lon, up, autocontinue)


def state(t, position, velocity=(0.0, 0.0, 0.0)):
    return VehicleState(t, np.asarray(position, float), np.asarray(velocity, float), np.array([1.0, 0, 0, 0]), np.zeros(3))


class KinematicFlight:
    """A vehicle whose velocity is 4/s times its error, at most 3 m/s; it rests on the ground when idle."""

    def __init__(self, navigator):
        self.nav = navigator
        self.position = np.array([0.0, 0.0, 0.04])
        self.velocity = np.zeros(3)
        self.t = 0.0
        self.log = []

    def run(self, seconds):
        for _ in range(int(seconds / DT)):
            guidance = self.nav.update(state(self.t, self.position, self.velocity), DT)
            self.log.append((self.t, self.position.copy(), guidance))
            if guidance.setpoint is not None:
                step = guidance.setpoint.position_m - self.position
                self.velocity = 4.0 * step / max(1.0, 4.0 * np.linalg.norm(step) / 3.0)
                self.position = self.position + self.velocity * DT
                if self.position[2] <= 0.04:  # the ground stops it
                    self.position[2], self.velocity = 0.04, np.zeros(3)
            else:
                self.velocity = np.zeros(3)
            self.t += DT
            if guidance.landed_now:
                self.nav.arm(False, state(self.t, self.position))
        return self


def start(items):
    nav = Navigator(NavigatorSettings(), HOME)
    nav.set_mission(items)
    here = state(0.0, (0.0, 0.0, 0.04))
    nav.arm(True, here)
    assert nav.set_mode(FlightMode.MISSION, here) is None
    return nav, KinematicFlight(nav)


def reached(flight):
    return [seq for _, _, g in flight.log for seq in g.reached]


def test_mission_items_are_reached_in_order_and_the_mission_ends_landed():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_WAYPOINT, 3, 0, 2.0, p2=0.3), at(NAV_WAYPOINT, 3, 3, 3.0, p2=0.3),
             at(NAV_LAND, 3, 3, 0.0)]
    nav, flight = start(items)
    flight.run(30.0)
    assert reached(flight) == [0, 1, 2, 3]
    assert nav.finished and nav.landed
    np.testing.assert_allclose(flight.position[:2], [3.0, 3.0], atol=0.35)
    assert sum(g.finished for _, _, g in flight.log) == 1
    assert sum(g.landed_now for _, _, g in flight.log) == 1


def test_the_carrot_never_leads_the_vehicle_by_more_than_the_envelope():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_WAYPOINT, 40, 0, 2.0, p2=0.5)]
    nav, flight = start(items)
    flight.run(40.0)
    assert reached(flight) == [0, 1]
    leads = [np.linalg.norm(g.setpoint.position_m - p) for _, p, g in flight.log if g.setpoint is not None]
    assert max(leads) <= nav.settings.carrot_lead_m + 1e-9


def test_loiter_holds_for_its_time_before_the_next_item():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_LOITER_TIME, 0, 0, 2.0, p1=3.0), at(NAV_WAYPOINT, 2, 0, 2.0)]
    nav, flight = start(items)
    flight.run(15.0)
    times = {seq: t for t, _, g in flight.log for seq in g.reached}
    assert times[2] - times[1] >= 3.0


def test_change_speed_sets_the_carrot_speed():
    slow = [at(NAV_TAKEOFF, 0, 0, 2.0), MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, 1.0, 0.5, -1.0), at(NAV_WAYPOINT, 5, 0, 2.0)]
    fast = [at(NAV_TAKEOFF, 0, 0, 2.0), MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, 1.0, 2.5, -1.0), at(NAV_WAYPOINT, 5, 0, 2.0)]
    durations = []
    for items in (slow, fast):
        _, flight = start(items)
        flight.run(30.0)
        times = {seq: t for t, _, g in flight.log for seq in g.reached}
        durations.append(times[2] - times[1])
    assert durations[0] > 2.5 * durations[1]


def test_return_to_launch_climbs_flies_home_and_lands():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_WAYPOINT, 4, 2, 2.0), MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)]
    nav, flight = start(items)
    flight.run(40.0)
    assert reached(flight) == [0, 1, 2]
    assert nav.landed and nav.finished
    heights = [p[2] for _, p, _ in flight.log]
    assert max(heights) >= nav.settings.rtl_altitude_m - 0.35  # climbed to the return altitude first
    np.testing.assert_allclose(flight.position[:2], [0.0, 0.0], atol=0.35)


def test_an_item_without_autocontinue_waits_there():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_WAYPOINT, 2, 0, 2.0, autocontinue=False), at(NAV_WAYPOINT, 4, 0, 2.0)]
    nav, flight = start(items)
    flight.run(20.0)
    assert reached(flight) == [0, 1]
    assert nav.current == 1
    assert nav.set_current(2) is None
    flight.run(10.0)
    assert reached(flight) == [0, 1, 2]


def test_mission_mode_needs_a_mission_and_set_current_checks_the_index():
    nav = Navigator()
    assert "no mission" in nav.set_mode(FlightMode.MISSION, state(0, (0, 0, 0.04)))
    nav.set_mission([at(NAV_TAKEOFF, 0, 0, 2.0)])
    assert "does not exist" in nav.set_current(5)


def test_takeoff_mode_climbs_then_holds():
    nav = Navigator(NavigatorSettings(takeoff_altitude_m=2.5), HOME)
    nav.arm(True, state(0, (0, 0, 0.04)))
    nav.set_mode(FlightMode.TAKEOFF, state(0, (0, 0, 0.04)))
    flight = KinematicFlight(nav).run(10.0)
    assert nav.mode is FlightMode.HOLD
    assert flight.position[2] == pytest.approx(2.5, abs=0.35)


def test_a_takeoff_climbs_at_mpc_tko_speed_and_the_legs_fly_at_the_cruise_speed():
    items = [at(NAV_TAKEOFF, 0, 0, 2.0), at(NAV_WAYPOINT, 4, 0, 2.0, p2=0.3)]
    nav = Navigator(NavigatorSettings(climb_speed_mps=0.5, cruise_speed_mps=2.0), HOME)
    nav.set_mission(items)
    here = state(0.0, (0.0, 0.0, 0.04))
    nav.arm(True, here)
    nav.set_mode(FlightMode.MISSION, here)
    flight = KinematicFlight(nav).run(12.0)
    points = [(t, g.setpoint.position_m) for t, _, g in flight.log if g.setpoint is not None]
    climbing = [b[2] - a[2] for (_, a), (_, b) in zip(points, points[1:]) if b[2] < 1.9]
    assert max(climbing) == pytest.approx(0.5 * DT, rel=1e-6)
    along = [np.linalg.norm(b - a) for (_, a), (_, b) in zip(points, points[1:]) if 0.1 < b[0] < 3.0]
    assert max(along) == pytest.approx(2.0 * DT, rel=1e-6)


def test_a_landing_descends_at_mpc_land_speed_and_crawls_for_the_last_metre():
    items = [at(NAV_TAKEOFF, 0, 0, 3.0), at(NAV_LAND, 0, 0, 0.0)]
    nav, flight = start(items)
    flight.run(20.0)
    assert nav.landed
    points = [(p, g.setpoint.position_m) for _, p, g in flight.log if g.setpoint is not None]
    high = [a[2] - b[2] for (_, a), (p, b) in zip(points, points[1:]) if 1.2 < p[2] < 2.5 and b[2] < a[2]]
    low = [a[2] - b[2] for (_, a), (p, b) in zip(points, points[1:]) if 0.2 < p[2] < 0.8 and b[2] < a[2]]
    assert max(high) == pytest.approx(nav.settings.land_speed_mps * DT, rel=1e-6)
    assert max(low) == pytest.approx(nav.settings.land_crawl_speed_mps * DT, rel=1e-6)


def sinking_then_resting(nav, sinking_s, resting_thrust_n, weight_n, sinking_mps=0.15):
    """A landing vehicle 3 cm above its ground, sinking at `sinking_mps` on its full weight in thrust
    for `sinking_s`, then standing on the ground with `resting_thrust_n`; the tick it is declared landed."""
    ground = nav.home_m[2] + nav.settings.ground_height_m
    for k in range(int(3.0 / DT)):
        t = k * DT
        sinking = t < sinking_s
        s = state(t, (0.0, 0.0, ground + (0.03 if sinking else 0.0)), (0.0, 0.0, -sinking_mps if sinking else 0.0))
        s.rotor_thrust_n = np.full(4, (weight_n if sinking else resting_thrust_n) / 4)
        if nav.update(s, DT).landed_now:
            return t
    return None


@pytest.mark.parametrize("sinking_mps, resting_share", [(0.15, 0.3), (0.15, 0.9), (0.05, 0.3)])
def test_a_vehicle_still_sinking_on_its_rotors_is_not_declared_landed_until_it_stands_on_the_ground(sinking_mps,
                                                                                                   resting_share):
    weight = 14.7
    nav = Navigator(NavigatorSettings(), HOME, weight_n=weight)
    nav.arm(True, state(0.0, (0.0, 0.0, 0.04)))
    airborne = state(0.0, (0.0, 0.0, 0.5))
    nav.update(airborne, DT)                                     # the landed state clears
    assert nav.set_mode(FlightMode.LAND, airborne) is None
    landed_at = sinking_then_resting(nav, 1.5, resting_share * weight, weight, sinking_mps)
    # Not while it sank or crept down (it would have been after 0.5 s); half a second after it
    # stood still, whether it rests on the ground or still holds most of its weight on its rotors.
    assert landed_at == pytest.approx(1.5 + nav.settings.landed_time_s, abs=2 * DT)
