"""The simulator's side of the lockstep protocol: lost answers, stale answers, real time."""

import socket
import threading
import time

import numpy as np

from autopilot.control.pid import CascadedPID
from autopilot.simclient import SimClient
from sitl.server import SimServer
from sitl.world import SimWorld
from vectorpilot.fuzz import Fuzzer
from vectorpilot.messages import ActuatorCommand, Setpoint
from vectorpilot.simlink import encode_command
from vectorpilot.vehicle import load_vehicle


def serve(seconds, **server_options):
    """A quadcopter simulator serving `seconds` in a thread, and a client for it."""
    params = load_vehicle("quadcopter")
    server = SimServer(SimWorld(params), port=0, **server_options)
    thread = threading.Thread(target=server.run, args=(seconds,), daemon=True)
    thread.start()
    return params, server, thread, SimClient(params, *server.address)


def test_a_frame_whose_answer_is_lost_is_sent_again_and_the_flight_goes_on():
    params, server, thread, client = serve(0.5, resend_s=0.05)
    pid, setpoint = CascadedPID(params), Setpoint(position_m=np.array([0.0, 0.0, 1.0]))
    frame, ignored = client.connect(10.0), False
    while frame is not None:
        command = pid.update(frame.state, setpoint, 0.01)
        if frame.time_usec == 200_000 and not ignored:
            ignored = True  # this answer is "lost": wait for the simulator to send the frame again
            client.last_time_usec = frame.time_usec - 1
        else:
            client.send(frame.time_usec, command)
        frame = client.receive_frame(1.0)
    thread.join(5)
    assert server.counters.resends >= 1
    assert server.counters.commands_applied == 50  # every frame was answered once in the end
    server.close()


def test_stale_and_duplicate_answers_are_dropped_and_counted():
    params, server, thread, client = serve(0.1)
    pid, setpoint = CascadedPID(params), Setpoint(position_m=np.array([0.0, 0.0, 1.0]))
    frame = client.connect(10.0)
    while frame is not None:
        command = pid.update(frame.state, setpoint, 0.01)
        if frame.time_usec > 0:
            client.send(frame.time_usec - 10_000, command)  # an answer to the previous frame, again
        client.send(frame.time_usec, command)
        frame = client.receive_frame(1.0)
    thread.join(5)
    assert server.counters.commands_applied == 10
    assert server.counters.stale_dropped == 9
    server.close()


def test_real_time_mode_keeps_the_wall_clock_and_flies_on_the_last_command():
    params, server, thread, client = serve(1.0, lockstep=False, speed=4.0)
    hover = CascadedPID(params)
    start = time.monotonic()
    frame = client.connect(10.0)
    answered = 0
    while frame is not None:
        # answer every other frame (the rest fly on the last command), and none of the last 0.1 s, so
        # that no answer can still be on its way when the simulator stops
        if frame.time_usec % 20_000 == 0 and frame.time_usec < 900_000:
            client.send(frame.time_usec, hover.update(frame.state, Setpoint(position_m=np.array([0.0, 0.0, 1.0])), 0.02))
            answered += 1
        frame = client.receive_frame(0.5)
    thread.join(5)
    wall = time.monotonic() - start - 0.5
    assert server.counters.frames_sent == 100
    assert 0.2 <= wall <= 1.0  # 1 s of simulation at 4x: about 0.25 s
    # Each answer was applied, or came after its frame had passed and was counted stale.
    assert server.counters.commands_applied + server.counters.stale_dropped == answered
    assert server.counters.commands_applied >= answered // 2
    assert server.world.frame().state.position_m[2] > 0.3  # it took off on half the commands
    server.close()


def test_a_hostile_datagram_does_not_stop_the_simulator():
    params, server, thread, client = serve(0.05)
    frame = client.connect(10.0)
    client.sock.sendto(b"\xfd\xff\x00\x00garbage" * 20, client.sim)
    nan = encode_command(client.mav, frame.time_usec, CascadedPID(params).update(
        frame.state, Setpoint(position_m=np.zeros(3)), 0.01), params, True)
    client.sock.sendto(nan, client.sim)
    while frame is not None:
        client.send(frame.time_usec, CascadedPID(params).update(frame.state, Setpoint(position_m=np.array([0, 0, 1.0])), 0.01))
        frame = client.receive_frame(1.0)
    thread.join(5)
    assert server.counters.commands_applied == 5
    server.close()


class StallingServer(SimServer):
    """A simulator whose process is descheduled for 40 ms once, at 0.3 s."""

    def _step(self) -> None:
        if self.world.time_usec == 300_000:
            time.sleep(0.04)
        super()._step()


def test_a_stall_of_the_simulator_is_not_charged_to_the_autopilot():
    params = load_vehicle("quadcopter")
    server = StallingServer(SimWorld(params), port=0, lockstep=False)
    thread = threading.Thread(target=server.run, args=(0.8,), daemon=True)
    thread.start()
    client = SimClient(params, *server.address)
    hover, setpoint = CascadedPID(params), Setpoint(position_m=np.array([0.0, 0.0, 1.0]))
    frame = client.connect(10.0)
    while frame is not None:
        client.send(frame.time_usec, hover.update(frame.state, setpoint, 0.01))
        frame = client.receive_frame(0.5)
    thread.join(5)
    assert server.counters.lateness.max_s >= 0.03         # the frames after the stall went out late ...
    after_stall = [late for late in server.counters.late_log if 0.3 <= late[0] <= 0.4]
    assert after_stall == [], server.counters.late_log    # ... and each still got its answer in time
    assert server.counters.commands_applied == server.counters.frames_sent == 80
    server.close()


def test_a_command_with_a_bad_crc_is_counted_malformed_and_never_flown():
    params, server, thread, client = serve(0.05)
    frame = client.connect(10.0)
    resting_m = frame.state.position_m[2]
    full_thrust = encode_command(client.mav, frame.time_usec, ActuatorCommand(np.full(4, params.thrust_max_n)), params, True)
    client.sock.sendto(full_thrust[:-1] + bytes([full_thrust[-1] ^ 0xFF]), client.sim)
    while frame is not None:
        client.send(frame.time_usec, ActuatorCommand(np.zeros(4)))
        frame = client.receive_frame(1.0)
    thread.join(5)
    assert server.counters.malformed == 1 and server.counters.commands_applied == 5
    assert server.world.frame().state.position_m[2] <= resting_m + 1e-3  # only the zero-thrust answers were flown
    server.close()


def test_fuzzed_datagrams_at_both_ends_of_the_sim_link_do_not_stop_a_flight():
    params, server, thread, client = serve(0.2)
    fuzzer, stranger = Fuzzer(seed=3), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pid, setpoint = CascadedPID(params), Setpoint(position_m=np.array([0.0, 0.0, 1.0]))
    frame = client.connect(10.0)
    while frame is not None:
        for _ in range(10):
            stranger.sendto(fuzzer.datagram(), client.sock.getsockname())
            client.sock.sendto(fuzzer.datagram(), client.sim)  # from the peer's address: the simulator reads them all
        client.send(frame.time_usec, pid.update(frame.state, setpoint, 0.01))
        frame = client.receive_frame(1.0)
    thread.join(5)
    assert not thread.is_alive() and server.counters.commands_applied == 20
    assert server.counters.malformed > 20  # bad CRCs, bad prefixes: counted, never flown
    assert client.malformed > 20           # and at the autopilot's end, counted for its summary
    server.close()
    stranger.close()
