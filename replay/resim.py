"""Re-simulation: the logged actuator commands fed back through the simulator from the logged
start, frame by frame, with the simulator's recorded options (seed and faults); the
divergence from the logged state says whether the flight reproduces. A lockstep flight
reproduces exactly: every command goes through the same sim-link encoding it went through
in flight, and the comparison goes through the same frame decoding."""

from __future__ import annotations

import argparse
import dataclasses
import shlex

import numpy as np

from vectorpilot.flight_log import FlightRecord
from vectorpilot.messages import ActuatorCommand
from vectorpilot.simlink import SensorFrameAssembler, decode_command, encode_command, encode_sensor_frame, new_mavlink, parse_datagram
from vectorpilot.vehicle import load_vehicle


@dataclasses.dataclass
class Divergence:
    ticks: int
    identical: bool
    first_difference_tick: int | None
    max_position_error_m: float
    final_position_error_m: float
    sitl_options: str


def _simulator_options(record: FlightRecord) -> argparse.Namespace:
    from sitl.cli import add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(shlex.split(record.metadata.get("sitl", "")))


def resimulate(record: FlightRecord) -> Divergence:
    from sitl.server import SimServer
    from sitl.cli import simulator_faults

    ticks = record.topic("/tick")
    if not ticks:
        raise ValueError(f"{record.path}: no ticks to re-simulate")
    params = load_vehicle(record.metadata.get("vehicle", "tiltrotor"))
    options = _simulator_options(record)
    faults = simulator_faults(options)
    sim = SimServer(params, faults=faults.vehicle, gust=faults.gust, noise=faults.sensors, seed=options.seed, port=0)
    encoder, decoder, link = new_mavlink(1, 1), new_mavlink(1, 1), new_mavlink(1, 154)
    frames = SensorFrameAssembler(params.has_tilt)
    errors, first = [], None
    try:
        for index, tick in enumerate(ticks):
            while sim.time_usec < tick["time_usec"]:  # frames the autopilot never answered (it had not started)
                sim._step()
            frame = None
            for msg in parse_datagram(decoder, b"".join(encode_sensor_frame(link, sim.frame()))):
                frame = frames.add(msg) or frame
            # the log holds the state as float32, the sim link's precision
            error = float(np.max(np.abs(frame.state.position_m.astype(np.float32) - np.asarray(tick["state"]["position_m"],
                                                                                                 dtype=np.float32))))
            errors.append(error)
            if first is None and (error > 0 or frame.time_usec != tick["time_usec"]):
                first = index
            command = tick["command"]
            thrust = np.array([0.0 if v is None else v for v in command["thrust_n"]])
            tilt = np.array([0.0 if v is None else v for v in command["tilt_rate_rads"]])
            packet = encode_command(encoder, tick["time_usec"], ActuatorCommand(thrust, tilt), params, tick["armed"])
            _, applied, _ = decode_command(parse_datagram(decoder, packet)[0], params)
            sim._thrust[0] = applied.thrust_n
            if sim._tilt_rate is not None:
                sim._tilt_rate[0] = applied.tilt_rate_rads
            sim._step()
    finally:
        sim.close()
    return Divergence(len(ticks), first is None, first, max(errors), errors[-1], record.metadata.get("sitl", ""))
