"""`vectorpilot fly [MISSION]` (= `make demo`): sitl and autopilot as processes, a mission flown over MAVLink.

It starts both processes on free loopback ports, uploads the mission with the MAVLink
mission protocol, arms, starts it, follows MISSION_ITEM_REACHED until the mission is done
(and the vehicle landed and disarmed if it ends with a landing), then stops both and prints
a summary from the flight log. The exit status is nonzero if the mission did not complete.

By default the autopilot flies on its sensor estimator and the simulator adds its typical
sensor noise, as a real vehicle flies; `--estimator truth` flies on the simulator's state
(the paper's assumption, and its experiments'), without noise unless `--sensor-noise` asks.

In lockstep (the default) simulated time stands still from the moment the vehicle is ready
to arm (its estimator settled) until the mission starts, and again once it has landed and
disarmed (`autopilot --hold-on-ground`): however long the upload, the arming and the stop took
on the wall clock, the same seed flies the same flight, to the bit, and ends on the same tick.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from vectorpilot.missionfile import bundled_missions
from vectorpilot.vehicle import VEHICLES
from vectorpilot_cli.harness import launch

SENSOR_NOISE = ("none", "typical")   # `vectorpilot sitl --sensor-noise`


def sensor_noise(args: argparse.Namespace) -> str:
    """The noise asked for, else the one that goes with the estimator: a real vehicle's sensors are noisy."""
    return args.sensor_noise or ("typical" if args.estimator == "sensors" else "none")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autopilot.cli import FOXGLOVE_PORT, tcp_port
    from autopilot.estimator import ESTIMATORS

    parser.add_argument("mission", nargs="?", default="paper_tour",
                        help="a QGroundControl .plan or QGC WPL 110 file, or a bundled mission by name: "
                             f"{', '.join(bundled_missions())} (default paper_tour)")
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--controller", choices=["policy", "pid"], default="policy")
    parser.add_argument("--policy", help="policy .npz or .onnx for the autopilot (default: the shipped one)")
    parser.add_argument("--estimator", choices=ESTIMATORS, default="sensors",
                        help="what the autopilot flies on: sensors (default), its estimator on the simulator's sensors, "
                        "as a real vehicle flies; truth, the simulator's state (the paper's assumption)")
    parser.add_argument("--sensor-noise", choices=SENSOR_NOISE, metavar="|".join(SENSOR_NOISE),
                        help="the simulator's sensor noise (`sitl --sensor-noise`; default: typical with the sensor "
                        "estimator, none with the truth)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/fly", help="folder for the flight log and the process logs (default out/fly)")
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                        help="extra argument for `vectorpilot sitl` (repeatable), e.g. --sitl-arg=--gust=5,0.5,8,0,0")
    parser.add_argument("--autopilot-arg", action="append", default=[], metavar="ARG",
                        help="extra argument for `vectorpilot autopilot` (repeatable)")
    parser.add_argument("--timeout", type=float, default=300.0, help="wall seconds before giving up (default 300)")
    parser.add_argument("--foxglove", type=tcp_port, nargs="?", const=FOXGLOVE_PORT, metavar="PORT",
                        help=f"the autopilot serves the flight live to Foxglove on ws://127.0.0.1:PORT (default "
                        f"{FOXGLOVE_PORT}; passed through as `vectorpilot autopilot --foxglove PORT`)")


def check_policy_file(path: str | None, vehicle: str) -> None:
    """Load the policy a flight is asked to fly, as the autopilot will, so that a missing, broken or
    other vehicle's file is refused before the processes start: the autopilot itself flies the PID
    instead (a vehicle keeps flying), and the flight would pass for the policy's."""
    if path:
        from autopilot.control import make_controller
        from vectorpilot.vehicle import load_vehicle

        make_controller(load_vehicle(vehicle), "policy", path)


def say_stored_parameters(state: Path, vehicle: str) -> None:
    """Name the parameters an earlier flight stored in the state folder that differ from the
    defaults: this flight keeps them, as a vehicle keeps what a ground tool set."""
    from autopilot.parameters import default_parameters, stored_changes

    changes = stored_changes(default_parameters(vehicle, state))
    if changes:
        values = ", ".join(f"{name} = {stored:g} (default {default:g})" for name, stored, default in changes)
        print(f"fly: parameters stored in {state} by an earlier flight, kept for this one (delete "
              f"{state / 'parameters.json'} for the defaults): {values}", flush=True)


def run(args: argparse.Namespace) -> int:
    from autopilot.control.policy import PolicyError
    from sitl.cli import lockstep_delay_note, parse_arguments, simulator_faults
    from vectorpilot.ground_station import GroundError, GroundStation
    from vectorpilot.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH
    from vectorpilot.missionfile import MissionFileError, find_mission, load_mission

    try:
        mission = load_mission(find_mission(args.mission))
        check_policy_file(args.policy if args.controller == "policy" else None, args.vehicle)
    except (MissionFileError, PolicyError) as exc:
        print(f"fly: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    (out / "state" / "mission.json").unlink(missing_ok=True)
    say_stored_parameters(out / "state", args.vehicle)
    items = mission.items
    ends_landed = items[-1].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
    noise = sensor_noise(args)
    print(f"fly: {args.mission}: {len(items)} items; {args.vehicle}, {args.controller}, estimator {args.estimator}, "
          f"sensor noise {noise}; logs in {out}", flush=True)
    live = ["--foxglove", str(args.foxglove)] if args.foxglove is not None else []
    lockstep = "--realtime" not in (*args.sitl_arg, *args.autopilot_arg)
    simulator = parse_arguments(args.sitl_arg)
    delay_note = lockstep_delay_note(simulator_faults(simulator).link, not lockstep)
    if delay_note:
        print(f"fly: {delay_note}", flush=True)
    held = ["--hold-on-ground"] if lockstep else []
    processes = launch(out, args.vehicle, controller=args.controller, policy=args.policy, seed=args.seed,
                       estimator=args.estimator, sitl_args=["--sensor-noise", noise, *args.sitl_arg],
                       autopilot_args=[*held, *args.autopilot_arg, *live])
    if live:
        where = f"ws://127.0.0.1:{args.foxglove}" if args.foxglove else f"a free port ({out / 'autopilot.log'} says which)"
        print(f"fly: live view on {where} (Foxglove: Open connection, Foxglove WebSocket)", flush=True)
    sitl, pilot, log_path = processes.sitl, processes.autopilot, processes.log_path
    started = time.monotonic()
    completed, problem = False, ""
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}", timeout_s=30.0)
        link.wait_armable()
        link.upload(items)
        print(f"fly: mission uploaded ({len(items)} items, acknowledged)", flush=True)
        link.arm(True)
        link.start_mission()
        reached, armed, was_armed, alerts, last_beat = set(), True, False, 0, 0.0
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
                was_armed |= armed
            for text in link.alerts[alerts:]:
                print(f"fly: autopilot: {text}", flush=True)
            alerts = len(link.alerts)
            if len(reached) == len(items) and (armed is False or not ends_landed):
                completed = True
                break
            if was_armed and not armed:
                problem = f"the vehicle disarmed after {len(reached)} of {len(items)} items"
                break
        else:
            problem = f"the mission did not complete within {args.timeout:g} s"
    except GroundError as exc:
        problem = str(exc)
    finally:
        processes.stop()
    wall = time.monotonic() - started
    if log_path.exists():
        print(summary_line(log_path, len(items), wall), flush=True)
    if not completed:
        print(f"fly: FAILED: {problem}", file=sys.stderr)
        return 1
    print("fly: mission complete")
    return 0


def summary_line(log_path: Path, total_items: int, wall_s: float) -> str:
    """The flight in one paragraph, from its log (`vectorpilot replay` gives the whole story)."""
    from vectorpilot.flight_log import SUMMARY_TOPICS, load_log
    from replay.summary import summarise

    s = summarise(load_log(log_path, SUMMARY_TOPICS))
    if not s.ticks:
        return f"fly: the log {log_path} has no ticks"
    shares = ", ".join(f"{c} {share:.0%}" for c, share in s.controller_share.items()) or "none"
    simulated = s.duration_s + 0.01
    return (f"fly: summary: {len(s.reached)}/{total_items} items reached; {flown_on(s.metadata)}; "
            f"flight time {s.flight_s:.1f} s simulated "
            f"in {wall_s:.1f} s wall ({simulated / max(wall_s, 1e-9):.1f}x real time overall); tracking error mean "
            f"{s.tracking_mean_m:.2f} m, max {s.tracking_max_m:.2f} m (setpoint = carrot); controllers: {shares}; "
            f"{s.switches} controller switches; log {log_path} (`vectorpilot replay {log_path}` for the whole story)")


def flown_on(metadata: dict) -> str:
    """The estimator that flew and the sensors it had, from the log: what flew, whatever the flags said."""
    import json

    from sitl.sensors import TYPICAL

    sensors = json.loads(metadata["sitl_faults"])["sensors"] if "sitl_faults" in metadata else None
    if sensors is None:
        noise = "sensor noise not recorded"
    elif not any(sensors.values()):
        noise = "no sensor noise"
    elif sensors == TYPICAL:
        noise = "typical sensor noise"
    else:
        noise = "sensor noise " + ", ".join(f"{name} {value:g}" for name, value in sensors.items() if value)
    return f"estimator {metadata.get('estimator', '?')} ({noise})"
