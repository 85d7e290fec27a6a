"""`vectorpilot gcs ACTION`: a small ground tool on pymavlink for any PX4-style MAVLink vehicle.

    upload FILE      send a .plan or QGC WPL 110 mission, or a bundled one by name (checked before it is sent)
    download [FILE]  fetch the vehicle's mission (print it, or write FILE in either format)
    clear            delete the vehicle's mission
    arm / disarm     (--force skips the vehicle's checks)
    mode NAME        POSCTL, HOLD, MISSION, TAKEOFF, LAND or RTL
    start            start the mission (MISSION_START)
    watch            print heartbeats' mode, mission progress and status texts until Ctrl-C or --for
"""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["upload", "download", "clear", "arm", "disarm", "mode", "start", "watch"])
    parser.add_argument("argument", nargs="?", help="the mission file (upload, download) or the mode name (mode)")
    parser.add_argument("--connect", default="udpin:127.0.0.1:14550",
                        help="pymavlink connection string (default udpin:127.0.0.1:14550, where the autopilot sends)")
    parser.add_argument("--signing-key", metavar="FILE", help="sign what this tool sends (MAVLink 2 signing)")
    parser.add_argument("--force", action="store_true", help="arm/disarm without the vehicle's checks")
    parser.add_argument("--for", dest="duration", type=float, help="watch: stop after this many seconds")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for the vehicle's heartbeat")


def run(args: argparse.Namespace) -> int:
    from vectorpilot.ground_station import GroundError, GroundStation
    from vectorpilot.missionfile import MissionFile, MissionFileError, find_mission, load_mission, save_mission
    from vectorpilot.signing import SigningError, load_key

    needs_argument = {"upload": "a mission file", "mode": "a mode name"}
    if args.action in needs_argument and not args.argument:
        print(f"gcs {args.action}: needs {needs_argument[args.action]}", file=sys.stderr)
        return 2
    try:
        mission = load_mission(find_mission(args.argument)) if args.action == "upload" else None
        key = load_key(args.signing_key) if args.signing_key else None
        link = GroundStation(args.connect, timeout_s=args.timeout, signing_key=key)
        if args.action == "upload":
            link.upload(mission.items)
            print(f"uploaded {len(mission.items)} items")
        elif args.action == "download":
            items = link.download()
            if args.argument:
                save_mission(args.argument, MissionFile(items))
                print(f"downloaded {len(items)} items to {args.argument}")
            else:
                for seq, item in enumerate(items):
                    print(f"{seq:3d} {item.name:22s} frame {item.frame} params {item.param1:g} {item.param2:g} "
                          f"{item.param3:g} {item.param4:g} at {item.latitude_deg:.7f} {item.longitude_deg:.7f} {item.altitude_m:g}")
        elif args.action == "clear":
            link.clear()
            print("mission cleared")
        elif args.action in ("arm", "disarm"):
            link.arm(args.action == "arm", force=args.force)
            print(f"{args.action}ed")
        elif args.action == "mode":
            link.set_mode(args.argument)
            print(f"mode {args.argument.upper()}")
        elif args.action == "start":
            link.start_mission()
            print("mission started")
        else:
            watch(link, args.duration)
    except (GroundError, MissionFileError, SigningError) as exc:
        print(f"gcs {args.action}: {exc}", file=sys.stderr)
        return 1
    return 0


def watch(link, duration: float | None) -> None:
    from vectorpilot.modes import FlightMode

    end = time.monotonic() + duration if duration else float("inf")
    seen = len(link.statustext)
    while time.monotonic() < end:
        msg = link.recv(["HEARTBEAT", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "STATUSTEXT"], 1.0)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            mode = FlightMode.from_custom_mode(msg.custom_mode)
            print(f"heartbeat: {'armed' if msg.base_mode & 128 else 'disarmed'}, mode {mode.name if mode else msg.custom_mode}")
        elif kind == "MISSION_CURRENT":
            print(f"mission: current item {msg.seq} of {msg.total}")
        elif kind == "MISSION_ITEM_REACHED":
            print(f"mission: reached item {msg.seq}")
        else:
            for text in link.statustext[seen:]:
                print(f"status: {text}")
            seen = len(link.statustext)
