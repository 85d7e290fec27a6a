"""`vectorpilot fly [MISSION]` (= `make demo`): sitl and autopilot as processes, a mission flown over MAVLink.

It starts both processes on free loopback ports, uploads the mission with the MAVLink
mission protocol, arms, starts it, follows MISSION_ITEM_REACHED until the mission is done
(and the vehicle landed and disarmed if it ends with a landing), then stops both and prints
a summary from the flight log. The exit status is nonzero if the mission did not complete.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

from vectorpilot.vehicle import VEHICLES

DEFAULT_MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper_tour.plan"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", nargs="?", default=str(DEFAULT_MISSION),
                        help="a QGroundControl .plan or QGC WPL 110 file (default missions/paper_tour.plan)")
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--controller", choices=["policy", "pid"], default="policy")
    parser.add_argument("--policy", help="policy .npz for the autopilot (default: the shipped one)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/fly", help="folder for the flight log and the process logs (default out/fly)")
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                        help="extra argument for `vectorpilot sitl` (repeatable), e.g. --sitl-arg=--gust=5,0.5,8,0,0")
    parser.add_argument("--autopilot-arg", action="append", default=[], metavar="ARG",
                        help="extra argument for `vectorpilot autopilot` (repeatable)")
    parser.add_argument("--timeout", type=float, default=300.0, help="wall seconds before giving up (default 300)")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(args, out: Path) -> tuple[subprocess.Popen, subprocess.Popen, int, Path]:
    sim_port, gcs_port = free_port(), free_port()
    log_path = out / "flight.mcap"
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", args.vehicle, "--port", str(sim_port),
                             "--seed", str(args.seed), "--duration", "3600", *args.sitl_arg],
                            stdout=open(out / "sitl.log", "w"), stderr=subprocess.STDOUT)
    pilot_cmd = [sys.executable, "-m", "autopilot", "--vehicle", args.vehicle, "--controller", args.controller,
                 "--sim-port", str(sim_port), "--gcs-bind", "127.0.0.1:0", "--gcs-target", f"127.0.0.1:{gcs_port}",
                 "--state-dir", str(out / "state"), "--log", str(log_path), *args.autopilot_arg]
    if args.policy:
        pilot_cmd += ["--policy", args.policy]
    pilot = subprocess.Popen(pilot_cmd, stdout=open(out / "autopilot.log", "w"), stderr=subprocess.STDOUT)
    return sitl, pilot, gcs_port, log_path


def run(args: argparse.Namespace) -> int:
    from autopilot.flight_log import read_messages
    from vectorpilot.groundlink import GroundError, GroundLink
    from vectorpilot.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH
    from vectorpilot.missionfile import MissionFileError, load_mission

    try:
        mission = load_mission(args.mission)
    except MissionFileError as exc:
        print(f"fly: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "state" / "mission.json").unlink(missing_ok=True)
    items = mission.items
    ends_landed = items[-1].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
    print(f"fly: {args.mission}: {len(items)} items; {args.vehicle}, {args.controller}; logs in {out}", flush=True)
    sitl, pilot, gcs_port, log_path = launch(args, out)
    started = time.monotonic()
    completed, problem = False, ""
    try:
        link = GroundLink(f"udpin:127.0.0.1:{gcs_port}", timeout_s=30.0)
        link.wait_armable()
        link.upload(items)
        print(f"fly: mission uploaded ({len(items)} items, acknowledged)", flush=True)
        link.arm(True)
        link.start_mission()
        reached, armed, last_beat = set(), True, 0.0
        while time.monotonic() - started < args.timeout:
            if pilot.poll() is not None or sitl.poll() is not None:
                problem = "a process stopped during the flight (see the process logs)"
                break
            if time.monotonic() - last_beat > 1.0:
                link.heartbeat()
                last_beat = time.monotonic()
            msg = link.recv(["MISSION_ITEM_REACHED", "HEARTBEAT"], 0.5)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq not in reached:
                reached.add(msg.seq)
                print(f"fly: reached item {msg.seq} ({items[msg.seq].name}) {len(reached)}/{len(items)}", flush=True)
            elif msg.get_type() == "HEARTBEAT":
                armed = bool(msg.base_mode & 128)
            if len(reached) == len(items) and (armed is False or not ends_landed):
                completed = True
                break
        else:
            problem = f"the mission did not complete within {args.timeout:g} s"
    except GroundError as exc:
        problem = str(exc)
    finally:
        pilot.terminate()
        try:
            pilot.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pilot.kill()
        sitl.kill()
        sitl.wait()
    wall = time.monotonic() - started
    if log_path.exists():
        print(summarise(read_messages(log_path, ["/tick"]), log_path, len(items), wall), flush=True)
    if not completed:
        print(f"fly: FAILED: {problem}", file=sys.stderr)
        return 1
    print("fly: mission complete")
    return 0


def summarise(ticks, log_path: Path, total_items: int, wall_s: float) -> str:
    import numpy as np

    errors, controllers, switches, armed_times, last, previous = [], {}, 0, [], None, None
    for _topic, _time, tick in ticks:
        last = tick
        if tick["armed"]:
            armed_times.append(tick["time_s"])
        if tick["setpoint"] is not None and tick["controller"] != "idle":
            position = np.asarray(tick["state"]["position_m"])
            errors.append(float(np.linalg.norm(position - np.asarray(tick["setpoint"]["position_m"]))))
        controllers[tick["controller"]] = controllers.get(tick["controller"], 0) + 1
        if previous is not None and tick["controller"] != previous and "idle" not in (previous, tick["controller"]):
            switches += 1
        previous = tick["controller"]
    if last is None:
        return f"fly: the log {log_path} has no ticks"
    flown = sum(n for c, n in controllers.items() if c != "idle")
    shares = ", ".join(f"{c} {100 * n / flown:.0f}%" for c, n in controllers.items() if c != "idle" and flown)
    flight = (armed_times[-1] - armed_times[0]) if armed_times else 0.0
    return (f"fly: summary: {last['mission']['reached']}/{total_items} items reached; flight time {flight:.1f} s simulated "
            f"in {wall_s:.1f} s wall ({last['time_s'] / max(wall_s, 1e-9):.1f}x real time overall); tracking error "
            f"mean {np.mean(errors) if errors else 0:.2f} m, max {max(errors) if errors else 0:.2f} m (setpoint = carrot); "
            f"controllers: {shares or 'none'}; {switches} controller switches; log {log_path}")
