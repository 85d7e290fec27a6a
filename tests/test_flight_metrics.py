"""replay.flight_metrics on synthetic tick records: the flight benchmark's figures, each from a flight whose answer is known."""

import math
from pathlib import Path

import numpy as np
import pytest

from replay.flight_metrics import flight_metrics, logged_mission, planned_path
from vectorpilot.flight_log import FlightRecord, LogError
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
from vectorpilot.rotations import euler_to_quat

HOME = GeodeticOrigin()
GROUND = 0.04   # the centre of mass above the ground when landed
START = np.array([0.0, 0.0, GROUND])


def at(east: float, north: float, height: float, command: int = NAV_WAYPOINT, yaw: float = math.nan) -> MissionItem:
    """An item `east`, `north` metres from home, `height` above it."""
    lat = HOME.latitude_deg + math.degrees(north / 6378137.0)
    lon = HOME.longitude_deg + math.degrees(east / (6378137.0 * math.cos(math.radians(HOME.latitude_deg))))
    return MissionItem(command, param4=yaw, latitude_deg=lat, longitude_deg=lon, altitude_m=height)


def tick(t, position, *, velocity=(0.0, 0.0, 0.0), current=0, total=3, armed=True, landed=False, controller="pid",
         finished=False, yaw_enu=0.0):
    return {"time_s": t, "state": {"position_m": list(position), "velocity_mps": list(velocity),
                                   "quaternion_wxyz": list(euler_to_quat(np.array([0.0, 0.0, yaw_enu])))},
            "controller": controller, "armed": armed, "landed": landed,
            "mission": {"current": current, "total": total, "finished": finished, "reached": 0}}


def hop(lateral_m: float = 0.0, land_at=(0.0, 0.0), descent_mps: float = 0.5, controller="pid", yaw_enu=0.0):
    """Take off to 2 m, fly 4 m east `lateral_m` north of the line, descend at `descent_mps` and land at `land_at`."""
    ticks = [tick(0.0, START, armed=False, landed=True, controller="idle")]
    ticks += [tick(0.1 * i, (0, 0, GROUND + 0.2 * i), current=0, landed=i == 0, controller=controller) for i in range(11)]
    ticks += [tick(1 + 0.1 * i, (0.1 * i, lateral_m, 2.0), current=1, controller=controller, yaw_enu=yaw_enu)
              for i in range(41)]
    heights = np.arange(2.0, GROUND, -descent_mps * 0.1)
    ticks += [tick(6 + 0.1 * i, (*land_at, h), velocity=(0, 0, -descent_mps), current=2, controller=controller)
              for i, h in enumerate(heights)]
    ticks += [tick(9 + 0.1 * i, (*land_at, GROUND), current=2) for i in range(6)]
    ticks.append(tick(10.0, (*land_at, GROUND), current=2, armed=False, landed=True, controller="idle", finished=True))
    return ticks


MISSION = [at(0, 0, 2, NAV_TAKEOFF), at(4, 0, 2), at(4, 0, 0, NAV_LAND)]


def test_the_planned_path_takes_off_from_the_arming_point_and_lands_by_descending_over_the_land_point():
    path = planned_path(MISSION, HOME, START, GROUND, 3.0)
    np.testing.assert_allclose(path.legs[0], [[0, 0, GROUND], [0, 0, 2.0]], atol=1e-6)
    np.testing.assert_allclose(path.legs[1], [[0, 0, 2.0], [4, 0, 2.0]], atol=1e-6)
    np.testing.assert_allclose(path.legs[2], [[4, 0, 2.0], [4, 0, 2.0], [4, 0, GROUND]], atol=1e-6)
    np.testing.assert_allclose(path.landing_point_m, [4, 0], atol=1e-6)


def test_a_return_to_launch_climbs_to_the_return_altitude_flies_home_and_descends():
    path = planned_path([at(0, 0, 2, NAV_TAKEOFF), at(5, 5, 2), MissionItem(NAV_RETURN_TO_LAUNCH)], HOME, START, GROUND, 3.0)
    np.testing.assert_allclose(path.legs[2], [[5, 5, 2], [5, 5, 3], [0, 0, 3], [0, 0, GROUND]], atol=1e-6)
    np.testing.assert_allclose(path.landing_point_m, [0, 0], atol=1e-6)


def test_the_cross_track_error_is_the_distance_from_the_planned_leg():
    metrics = flight_metrics(hop(lateral_m=0.25, land_at=(4, 0)), MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert metrics.cross_track_p95_m == pytest.approx(0.25, abs=1e-6)
    assert flight_metrics(hop(land_at=(4, 0)), MISSION, HOME, {0, 1, 2}, GROUND, 3.0).cross_track_p95_m < 1e-6


def test_the_touchdown_speed_is_the_descent_speed_at_ground_contact_not_at_the_landed_tick():
    metrics = flight_metrics(hop(land_at=(4, 0), descent_mps=0.8), MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert metrics.touchdown_speed_mps == pytest.approx(0.8)
    assert metrics.landed and metrics.completed


def test_a_bounce_after_contact_does_not_change_the_touchdown_speed():
    ticks = hop(land_at=(4, 0), descent_mps=0.8)
    settled = next(i for i, t in enumerate(ticks) if t["time_s"] >= 9)
    ticks[settled + 1] = tick(9.1, (4, 0, GROUND + 0.03), velocity=(0, 0, 0.05), current=2)   # up 3 cm, slowly
    metrics = flight_metrics(ticks, MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert metrics.touchdown_speed_mps == pytest.approx(0.8)


def test_a_vehicle_declared_landed_above_the_ground_is_timed_where_it_drops_onto_it():
    ticks = hop(land_at=(4, 0), descent_mps=0.2)
    low = next(i for i, t in enumerate(ticks) if t["time_s"] >= 6 and t["state"]["position_m"][2] < GROUND + 0.05)
    t0 = ticks[low]["time_s"]
    ticks = ticks[:low] + [tick(t0, (4, 0, GROUND + 0.03), velocity=(0, 0, -0.2), current=2, armed=False, landed=True,
                                controller="idle", finished=True),
                           tick(t0 + 0.1, (4, 0, GROUND), velocity=(0, 0, -0.9), armed=False, landed=True,
                                controller="idle", finished=True)]
    metrics = flight_metrics(ticks, MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert metrics.touchdown_speed_mps == pytest.approx(0.9)


def test_the_landing_error_is_the_horizontal_distance_from_the_land_item():
    metrics = flight_metrics(hop(land_at=(4.3, 0.4)), MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert metrics.landing_error_m == pytest.approx(0.5, abs=1e-6)


def test_a_mission_is_completed_only_with_every_item_reached_and_the_landing():
    ticks = hop(land_at=(4, 0))
    assert not flight_metrics(ticks, MISSION, HOME, {0, 1}, GROUND, 3.0).completed
    airborne = [t for t in ticks if not (t["landed"] and t["time_s"] > 5)]
    unlanded = flight_metrics(airborne, MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    assert not unlanded.landed and not unlanded.completed and unlanded.touchdown_speed_mps is None


def test_the_policy_share_counts_only_the_flying_ticks():
    ticks = hop(land_at=(4, 0), controller="policy")
    metrics = flight_metrics(ticks, MISSION, HOME, {0, 1, 2}, GROUND, 3.0)
    flying = [t for t in ticks if t["controller"] != "idle"]
    assert metrics.policy_share == pytest.approx(sum(t["controller"] == "policy" for t in flying) / len(flying))
    assert 0.5 < metrics.policy_share < 1.0   # the six still ticks on the ground are the PID's


def test_the_heading_error_is_measured_only_on_legs_with_a_commanded_yaw():
    assert flight_metrics(hop(land_at=(4, 0)), MISSION, HOME, {0, 1, 2}, GROUND, 3.0).heading_error_p95_deg is None
    facing_east = [MISSION[0], at(4, 0, 2, yaw=90.0), MISSION[2]]   # param4: degrees clockwise from north
    on_heading = flight_metrics(hop(land_at=(4, 0), yaw_enu=0.0), facing_east, HOME, {0, 1, 2}, GROUND, 3.0)
    assert on_heading.heading_error_p95_deg == pytest.approx(0.0, abs=1e-6)
    facing_north = flight_metrics(hop(land_at=(4, 0), yaw_enu=math.pi / 2), facing_east, HOME, {0, 1, 2}, GROUND, 3.0)
    assert facing_north.heading_error_p95_deg == pytest.approx(90.0, abs=1e-6)
    across_north = [MISSION[0], at(4, 0, 2, yaw=350.0), MISSION[2]]
    wrapped = flight_metrics(hop(land_at=(4, 0), yaw_enu=math.radians(80)), across_north, HOME, {0, 1, 2}, GROUND, 3.0)
    assert wrapped.heading_error_p95_deg == pytest.approx(20.0, abs=1e-6)


def test_a_log_without_a_mission_is_refused_in_one_line():
    with pytest.raises(LogError, match="no mission was uploaded"):
        logged_mission(FlightRecord(Path("empty.mcap"), {}, [], True))
