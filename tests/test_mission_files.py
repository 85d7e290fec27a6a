"""Mission files (.plan and QGC WPL 110), item checks, and the on-disk mission and parameter stores."""

import json
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mission_store import MissionStore, StoreError
from autopilot.parameters import ParameterError, ParameterTable
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import NAV_TAKEOFF, NAV_WAYPOINT, MissionItem, check_item
from vectorpilot.missionfile import (BUNDLED_MISSIONS, MissionFileError, find_mission, load_mission,
                                     save_mission)

MISSIONS = BUNDLED_MISSIONS
HOME = GeodeticOrigin()


def same_items(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for field in ("command", "frame", "param1", "param2", "param3", "latitude_deg", "longitude_deg", "altitude_m"):
            u, v = getattr(x, field), getattr(y, field)
            assert (math.isnan(u) and math.isnan(v)) or u == pytest.approx(v, abs=1e-7), field


@pytest.mark.parametrize("name", ["headings", "hover", "square", "paper_tour", "survey"])
def test_bundled_missions_exist_in_both_formats_and_agree(name):
    plan = load_mission(MISSIONS / f"{name}.plan")
    wpl = load_mission(MISSIONS / f"{name}.waypoints")
    same_items(plan.items, wpl.items)
    assert plan.items[0].command == NAV_TAKEOFF


@pytest.mark.parametrize("name, file", [("square", "square.plan"), ("square.plan", "square.plan"),
                                        ("missions/square.plan", "square.plan"), ("survey.waypoints", "survey.waypoints")])
def test_a_bundled_mission_is_found_by_its_name_from_any_folder(tmp_path, monkeypatch, name, file):
    monkeypatch.chdir(tmp_path)
    assert find_mission(name) == BUNDLED_MISSIONS / file


@pytest.mark.parametrize("name", ["square.plan", "missions/square.plan"])
def test_a_file_in_the_working_directory_comes_before_the_bundled_mission(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "missions").mkdir()
    (tmp_path / name).write_text("QGC WPL 110\n")
    assert find_mission(name) == Path(name)


@pytest.mark.parametrize("name", ["nowhere", "nowhere.plan", "elsewhere/square.plan"])
def test_an_unknown_mission_is_refused_naming_the_bundled_ones(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissionFileError) as error:
        find_mission(name)
    assert str(error.value) == (f"{name}: no such file and no bundled mission of that name "
                                "(bundled: headings, hover, paper_tour, square, survey)")


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_missions_survive_a_write_and_read(tmp_path, suffix):
    mission = load_mission(MISSIONS / "survey.plan")
    save_mission(tmp_path / f"copy{suffix}", mission)
    same_items(load_mission(tmp_path / f"copy{suffix}").items, mission.items)


def test_an_ardupilot_home_row_is_read_as_the_planned_home(tmp_path):
    lat, lon, _ = HOME.to_geodetic((3.0, 0.0, 0.0))
    (tmp_path / "ap.waypoints").write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME.latitude_deg}\t{HOME.longitude_deg}\t488.0\t1\n"
        f"1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t2.0\t1\n"
        f"2\t0\t3\t16\t0\t0\t0\t0\t{lat}\t{lon}\t2.0\t1\n")
    mission = load_mission(tmp_path / "ap.waypoints")
    assert [i.command for i in mission.items] == [NAV_TAKEOFF, NAV_WAYPOINT]
    assert mission.home.altitude_m == 488.0


@pytest.mark.parametrize("text, message", [
    ("QGC WPL 100\n", "header"),
    ("QGC WPL 110\n0\t1\t6\t22\t0\t0\t0\t0\t47.39\t8.54\n", "10 columns"),
    ("QGC WPL 110\n0\t1\t6\t22\t0\tx\t0\t0\t47.39\t8.54\t2\t1\n", "P2 'x' is not a number"),
    ("QGC WPL 110\n3\t1\t6\t22\t0\t0\t0\t0\t47.39\t8.54\t2\t1\n", "INDEX 3, expected 0"),
    ("QGC WPL 110\n0\t1\t6\t183\t0\t0\t0\t0\t47.39\t8.54\t2\t1\n", "not supported"),
    ("QGC WPL 110\n", "no items"),
    ("{not json", "neither a QGC WPL file nor JSON"),
    ('{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}]}}', "must be expanded"),
    ('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 6, "params": [0, 0]}]}}',
     "params must be a list of 7"),
    ('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 6, '
     '"params": [0, 0, 0, 0, 91.0, 8.5, 2]}]}}', "latitude 91.0"),
])
def test_bad_mission_files_are_refused_with_the_line_and_the_reason(tmp_path, text, message):
    path = tmp_path / "bad.plan"
    path.write_text(text)
    with pytest.raises(MissionFileError, match="bad.plan") as error:
        load_mission(path)
    assert message in str(error.value)


def test_item_checks_name_the_parameter_at_fault():
    lat, lon, _ = HOME.to_geodetic((5.0, 0.0, 0.0))
    far_lat, _, _ = HOME.to_geodetic((0.0, 5000.0, 0.0))
    ok = MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, math.nan, lat, lon, 3.0)
    assert check_item(ok, HOME) is None
    cases = [(MissionItem(NAV_WAYPOINT, 1, 0, 0.3, 0, 0, 1.0, 2.0, 3.0), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
             (MissionItem(NAV_WAYPOINT, 6, -1, 0.3, 0, 0, lat, lon, 3.0), mavlink.MAV_MISSION_INVALID_PARAM1),
             (MissionItem(NAV_WAYPOINT, 6, math.nan, 0.3, 0, 0, lat, lon, 3.0), mavlink.MAV_MISSION_INVALID_PARAM1),
             (MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, 0, lat, 200.0, 3.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
             (MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, 0, far_lat, lon, 3.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
             (MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, 0, lat, lon, -2.0), mavlink.MAV_MISSION_INVALID_PARAM7)]
    for bad, code in cases:
        assert check_item(bad, HOME)[0] == code


def test_the_mission_store_reads_back_what_it_wrote_and_refuses_a_corrupt_file(tmp_path):
    store = MissionStore(tmp_path)
    items = load_mission(MISSIONS / "square.plan").items
    store.save(items)
    same_items(store.load(), items)
    assert [p.name for p in tmp_path.iterdir()] == ["mission.json"]  # no temporary left behind
    store.path.write_text('{"version": 1, "items": [{"command": 16')
    with pytest.raises(StoreError, match="unreadable"):
        store.load()
    assert MissionStore(tmp_path / "empty").load() == []


def test_parameters_are_range_checked_saved_and_applied_again(tmp_path):
    class Gains:
        speed = 1.5

    gains = Gains()

    def cruise_speed(table: ParameterTable) -> None:
        table.add("MPC_XY_CRUISE", lambda: gains.speed, lambda v: setattr(gains, "speed", v), 0.1, 10.0, "speed")

    table = ParameterTable(tmp_path)
    cruise_speed(table)
    assert table.set("MPC_XY_CRUISE", 2.5) == 2.5 and gains.speed == 2.5
    with pytest.raises(ParameterError, match="outside"):
        table.set("MPC_XY_CRUISE", 50.0)
    with pytest.raises(ParameterError, match="no parameter"):
        table.set("NOPE", 1.0)
    gains.speed = 1.5
    again = ParameterTable(tmp_path)
    cruise_speed(again)
    assert again.load() == [] and gains.speed == 2.5
    (tmp_path / "parameters.json").write_text("garbage")
    warnings = again.load()
    assert len(warnings) == 1 and "using defaults" in warnings[0]
    (tmp_path / "parameters.json").write_text(json.dumps({"version": 1, "parameters": {"MPC_XY_CRUISE": 99}}))
    assert "kept the default" in again.load()[0]


@pytest.mark.parametrize("flag, said", [("NO_SUCH_PARAM=1", "no parameter 'NO_SUCH_PARAM'"),
                                        ("MPC_XY_CRUISE=99", "outside"), ("MPC_XY_CRUISE=fast", "NAME=VALUE")])
def test_an_autopilot_told_a_parameter_it_cannot_take_refuses_to_start_in_one_line(tmp_path, flag, said):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "autopilot", "--param", flag, "--gcs-bind", "127.0.0.1:0",
                             "--state-dir", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and said in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
