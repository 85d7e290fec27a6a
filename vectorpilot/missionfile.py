"""Mission files as ground tools write them: QGroundControl `.plan` (JSON) and `QGC WPL 110`.

`find_mission` turns what a user typed into a file: a path as given, else one of the missions
bundled as package data in `vectorpilot/missions/` (so an installed wheel flies them too).
Reading checks the file's structure and every item (`vectorpilot.mission.check_item`), and a
bad file is a `MissionFileError` naming the file, the line or item, and what is wrong.
ArduPilot tools write the home position as row 0 of a WPL file; a row 0 in the
absolute frame marked current is read as that planned home, not as an item. Files written
here follow PX4: no home row, the first row is the first item.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import FRAME_GLOBAL, NAV_WAYPOINT, MissionItem, check_mission

WPL_HEADER = "QGC WPL 110"
BUNDLED_MISSIONS = Path(__file__).resolve().with_name("missions")
MISSION_SUFFIXES = (".plan", ".waypoints")


class MissionFileError(ValueError):
    """A mission file that cannot be read or flown; the message names the file and the problem."""


@dataclasses.dataclass
class MissionFile:
    items: list[MissionItem]
    home: GeodeticOrigin | None = None   # the planned home, if the file has one


def bundled_missions() -> list[str]:
    """The names of the missions shipped with the package (`square` for square.plan and square.waypoints)."""
    return sorted({path.stem for path in BUNDLED_MISSIONS.iterdir() if path.suffix in MISSION_SUFFIXES})


def find_mission(name: str | Path) -> Path:
    """The file `name` stands for: an existing path (relative to the working directory) as given,
    else the bundled mission `square`, `square.plan` or `missions/square.plan` names."""
    given = Path(name)
    if given.is_file():
        return given
    if given.parent in (Path("."), Path("missions")):
        bundled = BUNDLED_MISSIONS / (given.name if given.suffix in MISSION_SUFFIXES else f"{given.name}.plan")
        if bundled.is_file():
            return bundled
    raise MissionFileError(f"{name}: no such file and no bundled mission of that name "
                           f"(bundled: {', '.join(bundled_missions())})")


def load_mission(path: str | Path, home: GeodeticOrigin | None = None) -> MissionFile:
    """Read a `.plan` or WPL file and check every item against `home` (the file's, else PX4's default)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MissionFileError(f"{path}: {exc.strerror or exc}") from None
    mission = _read_wpl(path, text) if text.lstrip().startswith("QGC WPL") else _read_plan(path, text)
    if not mission.items:
        raise MissionFileError(f"{path}: the mission has no items")
    problem = check_mission(mission.items, home or mission.home or GeodeticOrigin())
    if problem is not None:
        raise MissionFileError(f"{path}: {problem[2]}")
    return mission


def save_mission(path: str | Path, mission: MissionFile) -> None:
    """Write `.plan` if the name ends so, else `QGC WPL 110`."""
    path = Path(path)
    path.write_text(_plan_text(mission) if path.suffix == ".plan" else _wpl_text(mission))


def _number(value: str, path: Path, line: int, column: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise MissionFileError(f"{path}:{line}: {column} {value!r} is not a number") from None


def _read_wpl(path: Path, text: str) -> MissionFile:
    lines = text.splitlines()
    if lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"{path}:1: header {lines[0].strip()!r} is not {WPL_HEADER!r}")
    items, home = [], None
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.startswith("#"):
            continue
        cells = line.split("\t") if "\t" in line else line.split()
        if len(cells) != 12:
            raise MissionFileError(f"{path}:{number}: {len(cells)} columns, a WPL row has 12 "
                                   "(INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z AUTOCONTINUE)")
        index, current, frame, command = (_integer(c, path, number, name) for c, name in
                                          zip(cells[:4], ("INDEX", "CURRENT", "FRAME", "COMMAND")))
        values = [_number(c, path, number, f"P{i + 1}") for i, c in enumerate(cells[4:11])]
        autocontinue = _integer(cells[11], path, number, "AUTOCONTINUE")
        if index == 0 and current == 1 and frame == FRAME_GLOBAL and command in (0, NAV_WAYPOINT) and not items:
            home = GeodeticOrigin(values[4], values[5], values[6])
            continue
        expected = len(items) + (1 if home is not None else 0)
        if index != expected:
            raise MissionFileError(f"{path}:{number}: INDEX {index}, expected {expected} (rows must be in order)")
        items.append(MissionItem(command, frame, *values, autocontinue=bool(autocontinue)))
    return MissionFile(items, home)


def _integer(value: str, path: Path, line: int, column: str) -> int:
    number = _number(value, path, line, column)
    if not number.is_integer():
        raise MissionFileError(f"{path}:{line}: {column} {value!r} is not an integer")
    return int(number)


def _read_plan(path: Path, text: str) -> MissionFile:
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: neither a QGC WPL file nor JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(plan, dict) or plan.get("fileType") != "Plan":
        raise MissionFileError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = plan.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(f"{path}: the plan has no mission.items list")
    home = mission.get("plannedHomePosition")
    origin = None
    if home is not None:
        if not (isinstance(home, list) and len(home) == 3 and all(isinstance(v, (int, float)) for v in home)):
            raise MissionFileError(f"{path}: plannedHomePosition must be [latitude, longitude, altitude]")
        origin = GeodeticOrigin(*map(float, home))
    items = []
    for index, entry in enumerate(mission["items"]):
        where = f"{path}: mission item {index}"
        if not isinstance(entry, dict):
            raise MissionFileError(f"{where} is not an object")
        if entry.get("type") != "SimpleItem":
            raise MissionFileError(f"{where} is a {entry.get('type')!r}; only SimpleItem is supported "
                                   "(complex items such as surveys must be expanded by the planner)")
        params = entry.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(f"{where}: params must be a list of 7 numbers or nulls")
        if any(p is not None and not isinstance(p, (int, float)) for p in params):
            raise MissionFileError(f"{where}: params must be numbers or nulls")
        command, frame = entry.get("command"), entry.get("frame")
        if not isinstance(command, int) or not isinstance(frame, int):
            raise MissionFileError(f"{where}: command and frame must be integers")
        values = [math.nan if p is None else float(p) for p in params]
        items.append(MissionItem(command, frame, *values, autocontinue=bool(entry.get("autoContinue", True))))
    return MissionFile(items, origin)


def _plan_text(mission: MissionFile) -> str:
    home = mission.home or GeodeticOrigin()
    items = [{"type": "SimpleItem", "command": item.command, "frame": item.frame, "doJumpId": seq + 1,
              "autoContinue": item.autocontinue,
              "params": [None if math.isnan(v) else v for v in (item.param1, item.param2, item.param3, item.param4,
                                                               item.latitude_deg, item.longitude_deg, item.altitude_m)]}
             for seq, item in enumerate(mission.items)]
    plan = {"fileType": "Plan", "version": 1, "groundStation": "VectorPilot",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5, "hoverSpeed": 2,
                        "globalPlanAltitudeMode": 1,
                        "plannedHomePosition": [home.latitude_deg, home.longitude_deg, home.altitude_m],
                        "items": items},
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2}}
    return json.dumps(plan, indent=4) + "\n"


def _wpl_text(mission: MissionFile) -> str:
    rows = [WPL_HEADER]
    for seq, item in enumerate(mission.items):
        values = (item.param1, item.param2, item.param3, item.param4, item.latitude_deg, item.longitude_deg, item.altitude_m)
        rows.append("\t".join([str(seq), "1" if seq == 0 else "0", str(item.frame), str(item.command),
                               *(f"{v:.8f}" for v in values), "1" if item.autocontinue else "0"]))
    return "\n".join(rows) + "\n"
