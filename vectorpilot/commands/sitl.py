"""`vectorpilot sitl` (also `python -m sitl`): the simulator process, lockstep by default."""

from __future__ import annotations

import argparse

from vectorpilot.simlink import SIM_HOST, SIM_PORT
from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--host", default=SIM_HOST, help=f"address to bind (default {SIM_HOST})")
    parser.add_argument("--port", type=int, default=SIM_PORT, help=f"UDP port (default {SIM_PORT})")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds to serve (default 60)")
    parser.add_argument("--realtime", action="store_true", help="pace by the wall clock instead of lockstep")
    parser.add_argument("--speed", type=float, default=1.0, help="real-time speed factor (default 1)")


def run(args: argparse.Namespace) -> int:
    from sitl.server import SimServer
    from vectorpilot.vehicle import load_vehicle

    server = SimServer(load_vehicle(args.vehicle), seed=args.seed, host=args.host, port=args.port,
                       lockstep=not args.realtime, speed=args.speed)
    print(f"sitl: {server.params.kind} on udp {server.address[0]}:{server.address[1]}, "
          f"{'real time x%g' % args.speed if args.realtime else 'lockstep'}; waiting for the autopilot", flush=True)
    try:
        counters = server.run(args.duration)
    finally:
        server.close()
    print(f"sitl: served {counters.frames_sent} frames, applied {counters.commands_applied} commands, "
          f"dropped {counters.stale_dropped} stale and {counters.malformed} malformed, resent {counters.resends}")
    return 0
