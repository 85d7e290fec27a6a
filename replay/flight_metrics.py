"""How well a mission was flown, from its log's ticks and mission: the flight benchmark's figures.

Pure functions of the /tick records, the uploaded mission and its home (the log's /mission
record). The planned path is the polyline through the items' positions in the local frame,
built as the navigator flies them (a land item descends over its point, a return climbs,
flies home and descends), never the carrot the controller chases; the benchmark
(`vectorpilot bench flights`) reports these figures per case.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.events import EventKind
from vectorpilot.flight_log import FlightRecord, LogError
from vectorpilot.frames import GeodeticOrigin, euler_ned_frd
from vectorpilot.mission import (CONDITION_YAW, NAV_LAND, NAV_RETURN_TO_LAUNCH, POSITIONAL, MissionItem, item_heading_deg,
                                 local_position_m)


@dataclasses.dataclass(frozen=True)
class PlannedPath:
    """Per item, the polyline the vehicle should follow while that item is current."""

    legs: list[np.ndarray]              # per item: (n, 3) points, ENU, centre of mass height
    landing_point_m: np.ndarray | None  # where the last item lands (x, y), if it lands


@dataclasses.dataclass(frozen=True)
class FlightMetrics:
    items: int
    reached: int                        # distinct items reached
    ends_landed: bool                   # the mission ends with a landing
    landed: bool                        # on the ground after having flown
    completed: bool                     # every item reached, and landed if the mission ends so
    flying_ticks: int                   # controller != idle
    policy_share: float                 # of the flying ticks
    cross_track_p95_m: float            # distance to the current item's leg of the planned path
    heading_error_p95_deg: float | None  # at the end of each item that commands a heading (`commanded_headings`): its
    #                                     last tick, the end of its hold; None: no such item
    touchdown_speed_mps: float | None   # descent speed just before ground contact; None: no landing
    landing_error_m: float | None       # horizontal distance from the landing point; None: no landing
    flown_until_s: float | None = None  # simulated time of the last tick a controller flew (where the flight
    #                                     ended, whenever the log stops); None: it never flew
    disarmed: bool = False              # armed, and disarmed again by the end of the log


def planned_path(items: list[MissionItem], home: GeodeticOrigin, start_m: np.ndarray, ground_height_m: float,
                 rtl_altitude_m: float) -> PlannedPath:
    """The path through `items` from `start_m` (where the vehicle stood when it armed); heights
    are of the centre of mass, which stands `ground_height_m` above the ground when landed."""
    ground_z = float(start_m[2]) - ground_height_m
    here = np.asarray(start_m, dtype=float)
    legs, landing = [], None
    for item in items:
        if item.command == NAV_RETURN_TO_LAUNCH:
            high = max(here[2], ground_z + rtl_altitude_m)
            points = [here, [here[0], here[1], high], [start_m[0], start_m[1], high],
                      [start_m[0], start_m[1], ground_z + ground_height_m]]
        elif item.command == NAV_LAND:
            target = local_position_m(item, home, here)
            points = [here, [target[0], target[1], here[2]], [target[0], target[1], ground_z + ground_height_m]]
        elif item.command in POSITIONAL:
            target = local_position_m(item, home, here)
            points = [here, [target[0], target[1], target[2] + ground_z]]
        else:
            points = [here, here]
        leg = np.array(points, dtype=float)
        legs.append(leg)
        here = leg[-1]
        landing = leg[-1, :2].copy() if item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) else None
    return PlannedPath(legs, landing)


def distance_to_polyline(point: np.ndarray, polyline: np.ndarray) -> float:
    """The shortest distance from `point` to any segment of `polyline` ((n, 3), n >= 1)."""
    p = np.asarray(point, dtype=float)
    if len(polyline) == 1:
        return float(np.linalg.norm(p - polyline[0]))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(p - closest, axis=1)))


def commanded_headings(items: list[MissionItem]) -> list[float | None]:
    """Per item, the heading (MAVLink degrees) the vehicle is told to face while it is current, as
    the navigator sets it: the item's param4 (waypoint, takeoff, land), else that of a CONDITION_YAW
    just before it (a relative one from the heading before); None where the heading mode decides."""
    headings, last, carried = [], None, None
    for item in items:
        heading = None
        if item.command == CONDITION_YAW:
            if item.param4 == 0:
                carried = item.param1
            elif last is not None:
                carried = last + (-item.param1 if item.param3 == -1 else item.param1)
            else:
                carried = None
            last = carried
        elif item.command in POSITIONAL or item.command == NAV_RETURN_TO_LAUNCH:
            heading = item_heading_deg(item)
            heading = carried if heading is None else heading
            carried, last = None, heading
        headings.append(heading)
    return headings


def heading_error_rad(quaternion_wxyz, yaw_deg: float) -> float:
    """The vehicle's heading (NED, clockwise from north) minus a mission yaw (param4, degrees), in [-pi, pi]."""
    heading = euler_ned_frd(np.asarray(quaternion_wxyz, dtype=float))[2]
    return math.remainder(heading - math.radians(yaw_deg), 2 * math.pi)


def flight_metrics(ticks: list[dict], items: list[MissionItem], home: GeodeticOrigin, reached: set[int],
                   ground_height_m: float, rtl_altitude_m: float) -> FlightMetrics:
    """The figures of one mission flight: `ticks` are the log's /tick records in order, `reached`
    the seqs of its item_reached events."""
    armed_at = next((i for i, t in enumerate(ticks) if t["armed"]), None)
    ends_landed = bool(items) and items[-1].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
    flying = [t for t in ticks if t["controller"] != "idle"]
    share = sum(t["controller"] == "policy" for t in flying) / len(flying) if flying else 0.0
    flown_until = flying[-1]["time_s"] if flying else None
    if armed_at is None:
        return FlightMetrics(len(items), len(reached), ends_landed, False, False, len(flying), share,
                             math.nan, None, None, None, flown_until)
    start = np.asarray(ticks[armed_at]["state"]["position_m"], dtype=float)
    path = planned_path(items, home, start, ground_height_m, rtl_altitude_m)
    errors, hold_end = [], {}
    commanded = commanded_headings(items)
    for tick in flying:
        progress = tick["mission"]
        if not tick["armed"] or progress["total"] != len(items) or progress["finished"] \
                or not 0 <= progress["current"] < len(items):
            continue
        position = tick["state"]["position_m"]
        errors.append(distance_to_polyline(position, path.legs[progress["current"]]))
        yaw = commanded[progress["current"]]
        if yaw is not None:   # the last tick on an item is the end of its hold
            hold_end[progress["current"]] = abs(heading_error_rad(tick["state"]["quaternion_wxyz"], yaw))
    landed_at = next((i for i in range(armed_at, len(ticks)) if i > 0 and ticks[i]["landed"]
                      and not ticks[i - 1]["landed"]), None)
    touchdown = landing_error = None
    if ends_landed and landed_at is not None:
        # A vehicle declared landed (and disarmed) before it touched drops the rest of the way:
        # the ground is met within the second after, and that speed counts.
        settled_by = ticks[landed_at]["time_s"] + 1.0
        until = next((i for i in range(landed_at, len(ticks)) if ticks[i]["time_s"] > settled_by), len(ticks))
        touchdown = touchdown_speed_mps(ticks[armed_at:until], float(start[2]))
        if path.landing_point_m is not None:
            final = np.asarray(ticks[landed_at]["state"]["position_m"][:2], dtype=float)
            landing_error = float(np.linalg.norm(final - path.landing_point_m))
    landed = landed_at is not None
    completed = len(reached & set(range(len(items)))) == len(items) and (landed or not ends_landed)
    return FlightMetrics(
        items=len(items), reached=len(reached), ends_landed=ends_landed, landed=landed, completed=completed,
        flying_ticks=len(flying), policy_share=share,
        cross_track_p95_m=float(np.percentile(errors, 95)) if errors else math.nan,
        heading_error_p95_deg=math.degrees(float(np.percentile(list(hold_end.values()), 95))) if hold_end else None,
        touchdown_speed_mps=touchdown, landing_error_m=landing_error, flown_until_s=flown_until,
        disarmed=not ticks[-1]["armed"])


def touchdown_speed_mps(ticks: list[dict], rest_height_m: float, contact_margin_m: float = 0.01,
                        final_m: float = 0.1) -> float | None:
    """The speed the vehicle met the ground with: the fastest descent over its last `final_m`, from
    its last time that high above its resting height (`rest_height_m`, where it stood when it
    armed) to its first tick within `contact_margin_m` of it, whatever it bounced after. (On the
    tick the navigator declares `landed` the vehicle has been still for its landed time, so the
    speed there is near zero by construction.)"""
    heights = np.array([t["state"]["position_m"][2] for t in ticks])
    high = np.flatnonzero(heights > rest_height_m + final_m)
    if len(high) == 0:
        return None
    down = np.flatnonzero(heights[high[-1]:] <= rest_height_m + contact_margin_m)
    if len(down) == 0:
        return None
    final = ticks[high[-1]:high[-1] + down[0] + 1]
    return float(max(0.0, max(-t["state"]["velocity_mps"][2] for t in final)))


def logged_mission(record: FlightRecord) -> tuple[list[MissionItem], GeodeticOrigin]:
    """The last mission uploaded in a log (its /mission record; null yaw is NaN) and its home."""
    missions = record.topic("/mission")
    if not missions:
        raise LogError(f"{record.path}: no mission was uploaded in this flight (no /mission record)")
    nan = {f"param{k}": math.nan for k in range(1, 5)}
    items = [MissionItem.from_dict({**item, **{k: nan[k] for k in nan if item[k] is None}}) for item in missions[-1]["items"]]
    return items, GeodeticOrigin(**missions[-1]["home"])


def log_metrics(record: FlightRecord, ground_height_m: float, rtl_altitude_m: float) -> FlightMetrics:
    """`flight_metrics` of a log read with at least /tick, /events and /mission."""
    items, home = logged_mission(record)
    reached = {e["fields"]["seq"] for e in record.topic("/events") if e.get("kind") == EventKind.ITEM_REACHED.value}
    return flight_metrics(record.topic("/tick"), items, home, reached, ground_height_m, rtl_altitude_m)
