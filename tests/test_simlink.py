"""The sim link survives the trip through MAVLink bytes, and rejects what it cannot use."""

import numpy as np
import pytest

from vectorpilot.messages import ActuatorCommand, VehicleState
from vectorpilot.rotations import uniform_quaternion
from vectorpilot.simlink import (SensorFrame, SensorFrameAssembler, SimLinkError, decode_command, encode_command,
                                 encode_sensor_frame, new_mavlink)
from vectorpilot.simlink_codec import HIL_ACTUATOR_CONTROLS, LAYOUTS, decode_datagram, parse_datagram
from vectorpilot.vehicle import load_vehicle


def a_frame(has_tilt, time_usec=1_230_000):
    rng = np.random.default_rng(1)
    state = VehicleState(time_s=time_usec * 1e-6, position_m=np.array([1.5, -2.0, 4.75]),
                         velocity_mps=np.array([0.3, -0.1, 0.2]), quaternion_wxyz=uniform_quaternion(rng.random(3)),
                         angular_velocity_rads=np.array([0.5, -0.25, 1.0]),
                         tilt_rad=np.array([0.1, -0.2, 0.3, -0.4]) if has_tilt else np.zeros(0),
                         rotor_thrust_n=np.array([3.5, 3.6, 3.7, 3.8]))
    return SensorFrame(time_usec=time_usec, state=state, specific_force_mps2=np.array([0.1, 0.2, 9.81]),
                       angular_rate_rads=np.array([0.5, -0.25, 1.0]))


def parse_all(packets):
    rx = new_mavlink(255, 0)
    return [message for packet in packets for message in decode_datagram(rx, packet)]


def test_sensor_frame_round_trips_through_mavlink(params):
    frame = a_frame(params.has_tilt)
    assembler = SensorFrameAssembler(params.has_tilt)
    decoded = [assembler.add(*m) for m in parse_all(encode_sensor_frame(new_mavlink(1, 1), frame))]
    got = decoded[-1]
    assert decoded[:-1] == [None, None] and got.time_usec == frame.time_usec
    for field in ("position_m", "velocity_mps", "angular_velocity_rads", "tilt_rad", "rotor_thrust_n"):
        np.testing.assert_allclose(getattr(got.state, field), getattr(frame.state, field), atol=1e-6, err_msg=field)
    q, q0 = got.state.quaternion_wxyz, frame.state.quaternion_wxyz
    np.testing.assert_allclose(q * np.sign(q[0]), q0 * np.sign(q0[0]), atol=1e-6)
    np.testing.assert_allclose(got.specific_force_mps2, frame.specific_force_mps2, atol=1e-6)


def test_an_incomplete_frame_is_dropped_for_a_newer_one():
    assembler = SensorFrameAssembler(True)
    old = parse_all(encode_sensor_frame(new_mavlink(1, 1), a_frame(True, 1_000_000)))
    new = parse_all(encode_sensor_frame(new_mavlink(1, 1), a_frame(True, 1_010_000)))
    assert [assembler.add(*m) for m in old[:2]] == [None, None]  # its third packet was lost
    frames = [assembler.add(*m) for m in new]
    assert frames[-1].time_usec == 1_010_000
    assert assembler.add(*old[2]) is None  # the stale straggler does not complete anything


@pytest.mark.parametrize("armed", [True, False])
def test_commands_round_trip_normalised(params, armed):
    command = ActuatorCommand(thrust_n=np.array([0.0, 3.7, 7.5, 15.0]),
                              tilt_rate_rads=np.array([-6.0, -1.0, 1.0, 6.0]) if params.has_tilt else np.zeros(0))
    ((name, fields),) = parse_all([encode_command(new_mavlink(1, 1), 4_560_000, command, params, armed)])
    assert name == "HIL_ACTUATOR_CONTROLS" and max(fields[HIL_ACTUATOR_CONTROLS.index["controls"]][:4]) <= 1.0
    time_usec, got, got_armed = decode_command(fields, params)
    assert (time_usec, got_armed) == (4_560_000, armed)
    if armed:
        np.testing.assert_allclose(got.thrust_n, command.thrust_n, atol=1e-5)
        np.testing.assert_allclose(got.tilt_rate_rads, command.tilt_rate_rads, atol=1e-5)
    else:
        np.testing.assert_array_equal(got.thrust_n, 0.0)  # disarmed: motors off, whatever was asked


def test_non_finite_values_are_rejected():
    params = load_vehicle("tiltrotor")
    mav = new_mavlink(1, 1)
    msg = mav.hil_actuator_controls_encode(1, [float("nan")] * 16, 128, 1)
    with pytest.raises(SimLinkError, match="non-finite"):
        decode_command(HIL_ACTUATOR_CONTROLS.wire_values(msg), params)
    frame = a_frame(True)
    frame.state.position_m = np.array([np.nan, 0.0, 0.0])
    assembler = SensorFrameAssembler(True)
    with pytest.raises(SimLinkError, match="ODOMETRY position"):
        for m in parse_all(encode_sensor_frame(mav, frame)):
            assembler.add(*m)


def test_a_frame_whose_quaternion_is_not_a_unit_one_is_rejected():
    frame = a_frame(False)
    frame.state.quaternion_wxyz = np.array([2.0, 0.0, 0.0, 0.0])
    assembler = SensorFrameAssembler(False)
    with pytest.raises(SimLinkError, match="unit quaternion"):
        for m in parse_all(encode_sensor_frame(new_mavlink(1, 1), frame)):
            assembler.add(*m)


def test_frames_and_commands_come_as_pymavlinks_objects_would_give_them(params):
    """The codec's tuples are pymavlink's field values, so a flight reads the same numbers either way."""
    mav, frame = new_mavlink(1, 154), a_frame(params.has_tilt)
    command = ActuatorCommand(np.array([1.0, 2.0, 30.0, -1.0]), np.array([0.5, -9.0, 0.0, 1.0]) if params.has_tilt
                              else np.zeros(0))
    datagram = b"".join(encode_sensor_frame(mav, frame)) + encode_command(mav, 5, command, params, True)
    through_objects = [(msg.get_type(), LAYOUTS[msg.get_msgId()].wire_values(msg))
                       for msg in parse_datagram(new_mavlink(2, 2), datagram)]
    assert repr(decode_datagram(new_mavlink(2, 2), datagram)) == repr(through_objects)  # repr: NaN equals NaN
