"""`vectorpilot autopilot` (also `python -m autopilot`): the autopilot process's command line.

It flies the vehicle served by `vectorpilot sitl` and talks MAVLink to ground tools; with
`--hover X Y Z` it arms itself and holds that point (no ground tool needed).
"""

from __future__ import annotations

import argparse
import signal

import numpy as np

from vectorpilot.command_line import add_spin_argument
from vectorpilot.simlink import SIM_HOST, SIM_PORT
from vectorpilot.vehicle import VEHICLES

FOXGLOVE_PORT = 8765  # the port Foxglove's "Open connection" offers


def _endpoint(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT") from None


def tcp_port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (0-65535)")
    return port


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autopilot.ground_port import API_PORT, GCS_BIND_PORT, GCS_PORT

    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--controller", choices=["policy", "pid"], default="policy",
                        help="policy: the RL actor with PID fallback (default); pid: the PID alone")
    parser.add_argument("--policy", help="policy file: .npz (numpy) or .onnx (onnxruntime, self-tested at load); "
                        "default: the shipped policy of the vehicle")
    parser.add_argument("--sim-host", default=SIM_HOST)
    parser.add_argument("--sim-port", type=int, default=SIM_PORT)
    parser.add_argument("--gcs-bind", type=_endpoint, default=("127.0.0.1", GCS_BIND_PORT), metavar="HOST:PORT",
                        help=f"the ground link's own address (default 127.0.0.1:{GCS_BIND_PORT})")
    parser.add_argument("--gcs-target", type=_endpoint, action="append", metavar="HOST:PORT",
                        help=f"where telemetry goes before a ground tool talks to us (default 127.0.0.1:{GCS_PORT} "
                        f"and 127.0.0.1:{API_PORT}); repeatable")
    parser.add_argument("--state-dir", default="out/autopilot", help="the stored mission and parameters (default out/autopilot)")
    parser.add_argument("--log", help="MCAP flight log to write (default: none)")
    parser.add_argument("--foxglove", type=tcp_port, nargs="?", const=FOXGLOVE_PORT, metavar="PORT",
                        help=f"serve the log's channels live to Foxglove on ws://127.0.0.1:PORT (default {FOXGLOVE_PORT}, "
                        "Foxglove's own; 0: any free port, printed at start)")
    parser.add_argument("--estimator", choices=["truth", "sensors"], default="sensors",
                        help="sensors: a complementary filter on the IMU, magnetometer, barometer and GPS that the "
                        "simulator sends every frame (default, as a real vehicle flies); truth: the simulator's state "
                        "(the paper's assumption)")
    parser.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing on the ground link: a 32-byte key "
                        "(raw or hex) readable by its owner only; unsigned messages may then only read")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="set a ground parameter for this run (repeatable), over the stored ones and not saved: "
                             "PX4's `param set` in a startup script, e.g. --param SUP_ENV_SPEED=3.5")
    parser.add_argument("--log-meta", action="append", default=[], metavar="KEY=VALUE",
                        help="a note for the flight log's metadata, e.g. the simulator's faults (repeatable)")
    parser.add_argument("--realtime", action="store_true", help="the simulator runs in real time: enforce the policy's deadline")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="ask for SCHED_FIFO at priority N (1-99; needs CAP_SYS_NICE; default off)")
    parser.add_argument("--hover", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        help="arm at once and hold this point, metres, x east, y north, z up")
    parser.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    parser.add_argument("--summary", metavar="PATH", help="write the run's summary here as JSON at exit")
    add_spin_argument(parser)
    parser.add_argument("--hold-on-ground", action="store_true",
                        help="lockstep: while the vehicle waits on the ground for a ground tool (ready to arm, its "
                        "estimator settled; or landed and disarmed after a flight), hold simulated time until it is "
                        "armed in a mode other than HOLD (a mission, a takeoff), so a flight a ground tool sets up is "
                        "the same flight, ending on the same tick, however long the tool took (`fly` and campaigns use it)")
    parser.add_argument("--timeout", type=float, default=5.0, help="wall seconds without a frame that end the flight "
                        "(the first frame is awaited for 30 s)")


def run(args: argparse.Namespace) -> int:
    from autopilot.parameters import ParameterError
    from autopilot.process import AutopilotOptions, AutopilotProcess
    from vectorpilot.realtime import prepare_loop
    from vectorpilot.signing import SigningError, load_key
    from vectorpilot.vehicle import load_vehicle

    if args.hold_on_ground and (args.hover or args.realtime):
        from vectorpilot.config import ConfigError

        raise ConfigError("--hold-on-ground is for a lockstep flight a ground tool starts: not with --hover or --realtime")
    params = load_vehicle(args.vehicle)
    try:
        key = load_key(args.signing_key) if args.signing_key else None
    except SigningError as exc:
        from vectorpilot.config import ConfigError

        raise ConfigError(str(exc)) from None
    options = AutopilotOptions(signing_key=key, controller=args.controller, policy_path=args.policy, sim_host=args.sim_host,
                               sim_port=args.sim_port, gcs_bind=args.gcs_bind, gcs_targets=args.gcs_target,
                               state_dir=args.state_dir, log_path=args.log, realtime=args.realtime, estimator=args.estimator,
                               frame_timeout_s=args.timeout, log_metadata=_metadata(args.log_meta), foxglove_port=args.foxglove,
                               spin_s=args.spin_us * 1e-6, hold_on_ground=args.hold_on_ground,
                               parameters=parameter_values(args.param))
    try:
        pilot = AutopilotProcess(params, options)
    except ParameterError as exc:
        from vectorpilot.config import ConfigError

        raise ConfigError(f"--param: {exc}") from None
    signal.signal(signal.SIGTERM, _interrupt)  # a clean stop: the log gets its index
    address = pilot.port.address
    print(f"autopilot: {params.kind}, {options.controller}; sim link udp {args.sim_host}:{args.sim_port}; ground link udp "
          f"{address[0]}:{address[1]} -> {', '.join(f'{h}:{p}' for h, p in pilot.port.destinations())}", flush=True)
    if pilot.live:
        print(f"autopilot: live view on {pilot.live.url} (Foxglove: Open connection, Foxglove WebSocket)", flush=True)
    print("autopilot: tasks: " + "; ".join(f"{name} {rate}" for name, rate in pilot.task_table()), flush=True)
    for event in pilot.ground.said:
        print(f"autopilot: {event.text}", flush=True)
    notes = prepare_loop(args.rt_priority)
    for note in notes:
        print(f"autopilot: {note}", flush=True)
    hover = np.asarray(args.hover, dtype=float) if args.hover else None
    pilot.core.scripted_hover = hover
    code = 0
    try:
        code = pilot.run(stop_after_s=args.duration)
    except KeyboardInterrupt:
        code = 130
    finally:
        pilot.close()
    summary = pilot.summary(hover)
    summary.notes, summary.exit_code = notes, code
    if args.summary:
        summary.write(args.summary)
    print(summary.describe(), flush=True)
    if pilot.live:
        print(f"autopilot: {pilot.live.describe()}", flush=True)
    if summary.control.missed_at_monotonic_s:
        print("autopilot: missed ticks at monotonic t = " + " ".join(f"{t:.3f}" for t in summary.control.missed_at_monotonic_s),
              flush=True)
    return code


def _pairs(pairs: list[str], flag: str, shape: str, kind=str) -> dict:
    """`flag KEY=VALUE` flags as values by key, each VALUE read as `kind`; one line saying `shape` if not."""
    values = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        try:
            if not sep or not key:
                raise ValueError
            values[key] = kind(text)
        except ValueError:
            from vectorpilot.config import ConfigError

            raise ConfigError(f"{flag} {pair!r}: expected {shape}") from None
    return values


def parameter_values(pairs: list[str]) -> dict[str, float]:
    """`--param NAME=VALUE` flags as values by name (the table checks the names and ranges)."""
    return _pairs(pairs, "--param", "NAME=VALUE with a number", float)


def _metadata(pairs: list[str]) -> dict[str, str]:
    return _pairs(pairs, "--log-meta", "KEY=VALUE")


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    from vectorpilot.command_line import process_main

    return process_main("autopilot", "the autopilot process: flies the vehicle served by `vectorpilot sitl`",
                        add_arguments, run, argv)
