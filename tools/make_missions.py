"""Writes the bundled missions in vectorpilot/missions/ (package data; both .plan and QGC WPL 110) from local ENU points.

Run `python tools/make_missions.py`; the files are committed, this is how they were made.
"""

from __future__ import annotations

from pathlib import Path

from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import (CONDITION_YAW, DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION, NAV_LAND,
                                 NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem)
from vectorpilot.missionfile import MissionFile, save_mission

HOME = GeodeticOrigin()
FOLDER = Path(__file__).resolve().parent.parent / "vectorpilot" / "missions"


def at(command: int, east: float, north: float, up: float, p1: float = 0.0, p2: float = 0.0,
       yaw: float = float("nan")) -> MissionItem:
    lat, lon, _ = HOME.to_geodetic((east, north, 0.0))
    return MissionItem(command, FRAME_GLOBAL_RELATIVE_ALT_INT, p1, p2, 0.0, yaw, round(lat, 7), round(lon, 7), up)


def takeoff(up: float) -> MissionItem:
    return at(NAV_TAKEOFF, 0.0, 0.0, up)


MISSIONS = {
    # take off, hold 5 s, land where it took off
    "hover": [takeoff(2.0), at(NAV_LOITER_TIME, 0.0, 0.0, 2.0, p1=5.0), at(NAV_LAND, 0.0, 0.0, 0.0)],
    # a 3 m square at 2 m, back over home, land
    "square": [takeoff(2.0)] + [at(NAV_WAYPOINT, e, n, 2.0, p2=0.3) for e, n in ((3, 0), (3, 3), (0, 3), (0, 0))]
              + [at(NAV_LAND, 0.0, 0.0, 0.0)],
    # the paper's waypoint tour (Fig. 5d), then return to launch
    "paper_tour": [takeoff(3.0)] + [at(NAV_WAYPOINT, e, n, u, p2=0.3) for e, n, u in
                                    ((3, 0, 3), (3, 3, 4), (0, 3, 4), (0, 0, 3))]
                  + [MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)],
    # a lawnmower over 30 m x 20 m at 5 m, 2 m/s, 5 m line spacing: far legs flown through the carrot
    "survey": [takeoff(5.0), MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, 1.0, 2.0, -1.0, 0.0)]
              + [at(NAV_WAYPOINT, e, float(n), 5.0, p2=0.5) for n in range(0, 25, 5) for e in
                 ((0.0, 30.0) if n % 10 == 0 else (30.0, 0.0))]
              + [MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)],
    # headings: waypoints facing 90 and 200 deg (param4) with 3 s holds, a CONDITION_YAW to 330 deg kept
    # over the next waypoint's hold, land
    "headings": [takeoff(2.0), at(NAV_WAYPOINT, 3, 0, 2.0, p1=3.0, p2=0.3, yaw=90.0),
                 at(NAV_WAYPOINT, 3, 3, 2.0, p1=3.0, p2=0.3, yaw=200.0),
                 MissionItem(CONDITION_YAW, FRAME_MISSION, 330.0, 0.0, 0.0, 0.0),
                 at(NAV_WAYPOINT, 0, 3, 2.0, p1=3.0, p2=0.3), at(NAV_LAND, 0.0, 0.0, 0.0)],
}

if __name__ == "__main__":
    for name, items in MISSIONS.items():
        for suffix in (".plan", ".waypoints"):
            save_mission(FOLDER / f"{name}{suffix}", MissionFile(items, HOME))
            print(FOLDER / f"{name}{suffix}")
