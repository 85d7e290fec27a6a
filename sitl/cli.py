"""`vectorpilot sitl` (also `python -m sitl`): the simulator process's command line, lockstep by default.

Faults come from a YAML file (`--faults`, `sitl.faults.SimulatorFaults`: vehicle, link and
gust sections) and from flags, which override the file.
"""

from __future__ import annotations

import argparse
import dataclasses

from vectorpilot.command_line import add_spin_argument
from vectorpilot.simlink import SIM_HOST, SIM_PORT
from vectorpilot.vehicle import ROTORS, VEHICLES


def _floats(count: int):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {count} comma-separated numbers") from None
        if len(values) != count:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {count} comma-separated numbers")
        return values
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--host", default=SIM_HOST, help=f"address to bind (default {SIM_HOST})")
    parser.add_argument("--port", type=int, default=SIM_PORT, help=f"UDP port (default {SIM_PORT})")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds to serve (default 60)")
    parser.add_argument("--realtime", action="store_true", help="pace by the wall clock instead of lockstep")
    parser.add_argument("--speed", type=float, default=1.0, help="real-time speed factor (default 1)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="ask for SCHED_FIFO at priority N (1-99; needs CAP_SYS_NICE; default off)")
    parser.add_argument("--summary", metavar="PATH", help="write the counters as JSON here at exit (sitl/summary.py)")
    add_spin_argument(parser)
    faults = parser.add_argument_group("faults (all off by default)")
    faults.add_argument("--faults", metavar="YAML", help="a fault file: vehicle / link / gust sections")
    faults.add_argument("--faulty-servo", action="append", choices=ROTORS, help="a tilt servo with the paper's fault (repeatable)")
    faults.add_argument("--motor-scale", type=_floats(4), metavar="F,L,B,R", help="thrust multiplier per rotor, 0 = dead")
    faults.add_argument("--faults-from", type=float, metavar="T", help="the servo and motor faults begin at T s (default 0)")
    faults.add_argument("--wind", type=_floats(3), metavar="FX,FY,FZ", help="steady wind force, N, world ENU")
    faults.add_argument("--gust-std", type=float, metavar="N", help="random gust standard deviation, N")
    faults.add_argument("--gust", type=_floats(5), metavar="T,DURATION,FX,FY,FZ", help="a scripted push: at T s for DURATION s")
    faults.add_argument("--loss", type=float, metavar="P", help="link: chance a datagram is lost (both ways)")
    faults.add_argument("--duplicate", type=float, metavar="P", help="link: chance a frame is sent twice")
    faults.add_argument("--delay-ms", type=float, metavar="MS", help="link: extra latency of every frame")
    faults.add_argument("--jitter-ms", type=float, metavar="MS", help="link: uniform extra latency per frame (reorders)")
    faults.add_argument("--sensor-noise", choices=["none", "typical"], help="white noise on IMU, magnetometer, "
                        "barometer and GPS: none (default) or typical (sitl/sensors.py)")
    faults.add_argument("--gps-noise", type=float, metavar="M", help="HIL_GPS position noise, m")


def simulator_faults(args: argparse.Namespace):
    """The fault file, with the flags on top; every value checked like the file's."""
    from sitl.faults import SimulatorFaults
    from sitl.sensors import TYPICAL
    from vectorpilot.config import from_mapping, load_yaml

    base = load_yaml(SimulatorFaults, args.faults) if args.faults else SimulatorFaults()
    vehicle, link, gust, sensors = (dataclasses.asdict(part) for part in (base.vehicle, base.link, base.gust, base.sensors))
    if args.sensor_noise == "typical":
        sensors = dict(TYPICAL)
    elif args.sensor_noise == "none":
        sensors = {}
    if args.gps_noise is not None:
        sensors["gps_m"] = args.gps_noise
    for key, value in (("faulty_servos", args.faulty_servo), ("motor_thrust_scale", args.motor_scale),
                       ("wind_mean_n", args.wind), ("gust_std_n", args.gust_std), ("faults_from_s", args.faults_from)):
        if value is not None:
            vehicle[key] = list(value) if isinstance(value, (list, tuple)) else value
    for key, value in (("loss_probability", args.loss), ("duplicate_probability", args.duplicate),
                       ("delay_ms", args.delay_ms), ("jitter_ms", args.jitter_ms)):
        if value is not None:
            link[key] = value
    if args.gust is not None:
        gust = {"start_s": args.gust[0], "duration_s": args.gust[1], "force_n": list(args.gust[2:])}
    mapping = {"vehicle": vehicle, "link": link, "gust": gust, "sensors": sensors}
    return from_mapping(SimulatorFaults, mapping, "faults")


def lockstep_delay_note(link, realtime: bool) -> str | None:
    """Why a link delay (`link`: the faults' `LinkFaults`) asked of a lockstep run changes only its
    pace (None when none is asked, or the run is in real time): the simulator steps once a step's
    answer is in, however late."""
    if realtime or not (link.delay_ms > 0 or link.jitter_ms > 0):
        return None
    return (f"lockstep: the link's {link.delay_ms:g} ms delay (jitter {link.jitter_ms:g} ms) slows the run and reorders "
            "frames, but each step waits for its own command, so the vehicle flies as on a prompt link; "
            "fly through the delay in real time (sitl --realtime and autopilot --realtime)")


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """`argv` read as the simulator process reads it: a harness records what the simulator was told."""
    parser = argparse.ArgumentParser(prog="sitl")
    add_arguments(parser)
    return parser.parse_args(argv)


def run(args: argparse.Namespace) -> int:
    import signal

    from sitl.server import SimServer
    from sitl.summary import SimSummary
    from sitl.world import SimWorld
    from vectorpilot.realtime import prepare_loop
    from vectorpilot.vehicle import load_vehicle

    faults = simulator_faults(args)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # a clean stop: the counters are still printed
    world = SimWorld(load_vehicle(args.vehicle), faults=faults.vehicle, gust=faults.gust, noise=faults.sensors, seed=args.seed)
    server = SimServer(world, link=faults.link, host=args.host, port=args.port, lockstep=not args.realtime, speed=args.speed,
                       spin_s=args.spin_us * 1e-6)
    print(f"sitl: {world.params.kind} on udp {server.address[0]}:{server.address[1]}, "
          f"{'real time x%g' % args.speed if args.realtime else 'lockstep'}; waiting for the autopilot", flush=True)
    for note in [lockstep_delay_note(faults.link, args.realtime), *prepare_loop(args.rt_priority)]:
        if note:
            print(f"sitl: {note}", flush=True)
    try:
        counters = server.run(args.duration)
    except KeyboardInterrupt:
        counters = server.counters
    finally:
        server.close()
    summary = SimSummary.from_counters(world.params.kind, server.lockstep, counters)
    if args.summary:
        summary.write(args.summary)
    for line in summary.lines():
        print(line, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    from vectorpilot.command_line import process_main

    return process_main("sitl", "the simulator process: one vehicle on the UDP sim link, lockstep by default",
                        add_arguments, run, argv)
