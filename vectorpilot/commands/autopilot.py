"""`vectorpilot autopilot` (also `python -m autopilot`): the autopilot process on the sim link.

For now it holds one position with the PID or the shipped policy, one control tick per
simulator frame, and prints where the vehicle ended. (Missions, MAVLink ground link,
supervisor and logs come with the processes issue.)
"""

from __future__ import annotations

import argparse

import numpy as np

from vectorpilot.simlink import SIM_HOST, SIM_PORT
from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--controller", choices=["pid", "policy"], default="pid")
    parser.add_argument("--hover", type=float, nargs=3, default=[0.0, 0.0, 2.0], metavar=("X", "Y", "Z"),
                        help="position to hold, metres, x east, y north, z up (default 0 0 2)")
    parser.add_argument("--sim-host", default=SIM_HOST)
    parser.add_argument("--sim-port", type=int, default=SIM_PORT)
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds without a frame that end the flight "
                        "(the first frame is awaited for 30 s)")


def run(args: argparse.Namespace) -> int:
    from autopilot.control import make_controller
    from autopilot.simclient import SimClient
    from vectorpilot.messages import Setpoint
    from vectorpilot.vehicle import load_vehicle

    params = load_vehicle(args.vehicle)
    controller = make_controller(params, args.controller)
    setpoint = Setpoint(position_m=np.asarray(args.hover, dtype=float))
    client = SimClient(params, args.sim_host, args.sim_port)
    frame, ticks, last = None, 0, None
    try:
        while True:
            frame = client.receive_frame(args.timeout) if ticks else client.connect(30.0)
            if frame is None:
                break
            last = frame
            client.send(frame.time_usec, controller.update(frame.state, setpoint, params.timestep_s))
            ticks += 1
    finally:
        client.close()
    if last is None:
        print("autopilot: no frames from the simulator")
        return 1
    error = float(np.linalg.norm(last.state.position_m - setpoint.position_m))
    print(f"autopilot: {ticks} ticks to t = {last.time_usec / 1e6:.2f} s; final position "
          f"{' '.join(repr(float(v)) for v in last.state.position_m)}; {error * 100:.1f} cm from the setpoint")
    return 0
