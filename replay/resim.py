"""Re-simulation: the logged actuator commands fed back through the simulator from the logged
start, frame by frame, through the simulator's world (`sitl.world.SimWorld`) built with the
seed and faults the log's metadata records (`sitl_seed`, `sitl_faults`: JSON); the
divergence from the logged state says whether the flight reproduces. A lockstep flight
reproduces exactly: every command goes through the same sim-link encoding it went through
in flight, and the comparison goes through the same frame decoding."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from vectorpilot.config import ConfigError
from vectorpilot.flight_log import FlightRecord
from vectorpilot.messages import ActuatorCommand
from vectorpilot.simlink import SensorFrameAssembler, decode_command, encode_command, encode_sensor_frame, new_mavlink
from vectorpilot.simlink_codec import decode_datagram
from vectorpilot.vehicle import load_vehicle

if TYPE_CHECKING:
    from sitl.faults import SimulatorFaults

OLDER_LOG_NOTE = ("the log does not record the simulator's seed and faults (sitl_seed, sitl_faults): "
                  "re-simulated on the default simulator")


@dataclasses.dataclass
class Divergence:
    ticks: int
    identical: bool
    first_difference_tick: int | None
    max_position_error_m: float
    final_position_error_m: float
    sitl_options: str   # the log's note of the simulator's arguments, for people
    note: str = ""      # how the simulator was rebuilt, when not from the log's record of it


def _recorded_simulator(record: FlightRecord) -> tuple[int, SimulatorFaults, str]:
    """The simulator's seed and faults as the log's metadata records them (`sitl_seed`, `sitl_faults`),
    and a note when it records neither (a log from before they were recorded)."""
    from sitl.faults import SimulatorFaults

    metadata = record.metadata
    if "sitl_faults" not in metadata and "sitl_seed" not in metadata:
        return 0, SimulatorFaults(), OLDER_LOG_NOTE
    try:
        seed = int(metadata.get("sitl_seed", "0"))
    except ValueError:
        raise ConfigError(f"{record.path}: metadata sitl_seed: {metadata['sitl_seed']!r} is not an integer") from None
    faults = SimulatorFaults.from_json(metadata.get("sitl_faults", "{}"), f"{record.path}: metadata sitl_faults")
    return seed, faults, ""


def resimulate(record: FlightRecord) -> Divergence:
    from sitl.world import SimWorld

    ticks = record.topic("/tick")
    if not ticks:
        raise ValueError(f"{record.path}: no ticks to re-simulate")
    params = load_vehicle(record.metadata.get("vehicle", "tiltrotor"))
    seed, faults, note = _recorded_simulator(record)
    world = SimWorld(params, faults=faults.vehicle, gust=faults.gust, noise=faults.sensors, seed=seed)
    encoder, decoder, link = new_mavlink(1, 1), new_mavlink(1, 1), new_mavlink(1, 154)
    frames = SensorFrameAssembler(params.has_tilt)
    errors, first = [], None
    for index, tick in enumerate(ticks):
        while world.time_usec < tick["time_usec"]:  # frames the autopilot never answered (it had not started)
            world.step()
        frame = None
        for name, fields in decode_datagram(decoder, b"".join(encode_sensor_frame(link, world.frame()))):
            frame = frames.add(name, fields) or frame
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
        world.apply(decode_command(decode_datagram(decoder, packet)[0][1], params)[1])
        world.step()
    return Divergence(len(ticks), first is None, first, max(errors), errors[-1], record.metadata.get("sitl", ""), note)
