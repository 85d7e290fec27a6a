"""Per-frame cost of the sim link's encoding and decoding, in microseconds, on this machine now
(it is shared: compare figures of one run only).

    python tools/simlink_codec_bench.py [--vehicle tiltrotor] [--repeats 7]

One frame is what one tick carries: the simulator encodes HIL_SENSOR, ODOMETRY and
ACTUATOR_OUTPUT_STATUS (plus HIL_GPS, 10 Hz: counted at every frame here, the worst tick)
and decodes one HIL_ACTUATOR_CONTROLS; the autopilot decodes that datagram and encodes its
answer. Columns: the same numbers to bytes and back through pymavlink's message objects and
through `vectorpilot.simlink_codec` (taken in turn), and the sim link's functions in
`vectorpilot.simlink` end to end (numbers in frames' conventions to packets; datagrams to a
checked `SensorFrame` or `ActuatorCommand`). Figures are medians of best-of-5 timings.
"""

from __future__ import annotations

import argparse
import statistics
import timeit

import numpy as np

from vectorpilot import simlink, simlink_codec as codec
from vectorpilot.messages import ActuatorCommand, VehicleState
from vectorpilot.simlink_codec import decode_datagram, parse_datagram
from vectorpilot.vehicle import load_vehicle

GEODETIC = (47.3977, 8.5456, 490.25)


def a_frame(has_tilt: bool) -> simlink.SensorFrame:
    state = VehicleState(time_s=12.34, position_m=np.array([1.5, -2.0, 4.75]), velocity_mps=np.array([0.3, -0.1, 0.2]),
                         quaternion_wxyz=np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3]),
                         angular_velocity_rads=np.array([0.5, -0.25, 1.0]),
                         tilt_rad=np.array([0.1, -0.2, 0.3, -0.4]) if has_tilt else np.zeros(0),
                         rotor_thrust_n=np.array([3.5, 3.6, 3.7, 3.8]))
    return simlink.SensorFrame(time_usec=12_340_000, state=state, specific_force_mps2=np.array([0.1, 0.2, 9.81]),
                               angular_rate_rads=np.array([0.5, -0.25, 1.0]),
                               magnetic_field_gauss=np.array([0.21, 0.02, -0.43]), pressure_hpa=1007.5)


def packet_cases(frame: simlink.SensorFrame) -> tuple[dict, dict]:
    """The same packets, from the same numbers, through pymavlink's message objects and through the codec."""
    mav, rx = simlink.new_mavlink(1, 154), simlink.new_mavlink(1, 1)
    s, t = frame.state, frame.time_usec

    def objects():
        return (mav.hil_sensor_encode(t, *frame.specific_force_mps2, *frame.angular_rate_rads, *frame.magnetic_field_gauss,
                                      frame.pressure_hpa, 0.0, 100.0, 15.0, 0xBFF, 0),
                mav.odometry_encode(t, 1, 12, *s.position_m, list(s.quaternion_wxyz), *s.velocity_mps,
                                    *s.angular_velocity_rads, [float("nan")] * 21, [float("nan")] * 21, 0, 1, 100),
                mav.actuator_output_status_encode(t, 0xFF, [*s.rotor_thrust_n, *s.tilt_rad] + [0.0] * (28 - s.tilt_rad.size)),
                mav.hil_gps_encode(t, 3, 473977000, 85456000, 490250, 30, 30, 31, 30, 20, -10, 3370, 12))

    def command():
        return mav.hil_actuator_controls_encode(t, [0.2, 0.21, 0.22, 0.23, 0.1, -0.1, 0.2, -0.2] + [0.0] * 8, 128, 1)

    frame_values = [(codec.LAYOUTS[m.get_msgId()], codec.LAYOUTS[m.get_msgId()].wire_values(m)) for m in objects()]
    command_values = codec.HIL_ACTUATOR_CONTROLS.wire_values(command())
    datagram, answer = b"".join(m.pack(mav) for m in objects()), command().pack(mav)
    reference = {"encode frame + gps": lambda: b"".join(m.pack(mav) for m in objects()),
                 "decode frame + gps": lambda: parse_datagram(rx, datagram),
                 "encode command": lambda: command().pack(mav),
                 "decode command": lambda: parse_datagram(rx, answer)}
    packed = {"encode frame + gps": lambda: b"".join([codec.pack(mav, layout, *values) for layout, values in frame_values]),
              "decode frame + gps": lambda: decode_datagram(rx, datagram),
              "encode command": lambda: codec.pack(mav, codec.HIL_ACTUATOR_CONTROLS, *command_values),
              "decode command": lambda: decode_datagram(rx, answer)}
    return reference, packed


def link_cases(params, frame, command) -> dict:
    """The sim link as the processes run it: numbers to bytes and back to a SensorFrame or ActuatorCommand."""
    mav, rx = simlink.new_mavlink(1, 154), simlink.new_mavlink(1, 1)
    assembler = simlink.SensorFrameAssembler(params.has_tilt)

    def encode_frame():
        packets = simlink.encode_sensor_frame(mav, frame)
        packets.append(simlink.encode_gps(mav, frame.time_usec, GEODETIC, frame.state.velocity_mps, 0.3))
        return b"".join(packets)

    def decode_frame():
        for name, fields in decode_datagram(rx, datagram):
            if name == "HIL_GPS":
                simlink.decode_gps(fields)
            else:
                assembler.add(name, fields)

    datagram = encode_frame()
    answer = simlink.encode_command(mav, frame.time_usec, command, params, True)
    return {"encode frame + gps": encode_frame,
            "decode frame + gps": decode_frame,
            "encode command": lambda: simlink.encode_command(mav, frame.time_usec, command, params, True),
            "decode command": lambda: simlink.decode_command(decode_datagram(rx, answer)[0][1], params)}


def best_us(fn, number: int = 300) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def compare(cases, repeats: int) -> list[float]:
    """Medians of best-of-5 timings of each case, taken in turn so that the machine's drift falls on all alike."""
    rounds = [[best_us(case) for case in cases] for _ in range(repeats)]
    return [statistics.median(column) for column in zip(*rounds)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle", default="tiltrotor")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    params = load_vehicle(args.vehicle)
    frame = a_frame(params.has_tilt)
    command = ActuatorCommand(np.array([3.0, 3.1, 3.2, 3.3]), np.array([0.1, -0.1, 0.2, -0.2]) if params.has_tilt
                              else np.zeros(0))
    reference, packed = packet_cases(frame)
    link = link_cases(params, frame, command)
    print(f"{args.vehicle}: us per frame, medians of {args.repeats} best-of-5 timings")
    print(f"{'':22s}{'pymavlink objects':>18s}{'codec':>8s}{'ratio':>7s}{'sim link functions':>20s}")
    for name in reference:
        before, after, whole = compare((reference[name], packed[name], link[name]), args.repeats)
        print(f"{name:22s}{before:18.1f}{after:8.1f}{before / after:6.1f}x{whole:20.1f}")


if __name__ == "__main__":
    main()
