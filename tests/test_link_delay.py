"""The control delay a delay-input policy is told: measured on the sim link with MAVLink
TIMESYNC in real time, 0 in lockstep, or declared with POL_DELAY_MS."""

import dataclasses
import threading

import numpy as np
import pytest

from autopilot.flight_core import FlightCore
from autopilot.link_delay import LinkDelay, LinkDelaySettings
from autopilot.parameters import flight_parameters
from autopilot.simclient import SimClient
from autopilot.summary import AutopilotSummary
from learn.export import export_policy
from learn.networks import TiltActor
from learn.trials import TrialConditions
from sitl.faults import LinkFaults
from sitl.server import SimServer
from sitl.world import SimWorld
from vectorpilot.flight_log import read_messages
from vectorpilot.messages import ActuatorCommand, Setpoint
from vectorpilot.observation import ObservationLayout
from vectorpilot.simlink import control_delay_periods
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.harness import launch

DELAY_INPUT = ObservationLayout(heading_frame=True, action_history=1, delay_input=True)


@pytest.fixture
def delay_input_policy(tmp_path):
    return export_policy(TiltActor(layout=DELAY_INPUT), tmp_path / "delay_input.npz", ground=True)


def test_a_command_answering_an_old_frame_acts_whole_periods_late():
    assert [control_delay_periods(ms * 1e-3, 0.01) for ms in (0.0, 4.0, 9.9, 10.0, 31.5, 45.0)] == [0, 0, 0, 1, 3, 4]


def test_a_30_ms_sim_link_makes_commands_act_as_many_periods_late_as_trials_and_the_autopilot_count():
    """A real-time simulator through a 30 ms link: each of three one-frame thrust pulses shows in
    the rotors as many steps late as a 30 ms trial delays its commands and as the autopilot
    tells its policy."""
    params = load_vehicle("quadcopter")
    server = SimServer(SimWorld(params), port=0, lockstep=False, link=LinkFaults(delay_ms=30.0))
    thread = threading.Thread(target=server.run, args=(1.0,), daemon=True)
    thread.start()
    client = SimClient(params, *server.address)
    pulses, first_thrust, sent = (300_000, 500_000, 700_000), {}, set()
    idle = ActuatorCommand(thrust_n=np.zeros(4))
    full = ActuatorCommand(thrust_n=np.full(4, params.thrust_max_n))
    frame, before = client.connect(10.0), 0.0
    while frame is not None:
        thrust = frame.state.rotor_thrust_n.max()
        for pulse in pulses:  # the frame after the step the pulse was flown in is the first whose thrust rises
            if thrust > before + 1e-3 and pulse not in first_thrust and frame.time_usec > pulse:
                first_thrust[pulse] = frame.time_usec
        before = thrust
        if frame.time_usec in pulses:
            sent.add(frame.time_usec)
        client.send(frame.time_usec, full if frame.time_usec in pulses else idle)
        frame = client.receive_frame(0.5)
    thread.join(5)
    server.close()
    late = [(first_thrust[p] - server.world.period_usec - p) // server.world.period_usec for p in pulses if p in first_thrust]
    expected = control_delay_periods(0.030, server.world.period_usec * 1e-6)
    assert expected == TrialConditions.flight(30.0).delay_steps == 3
    # A loaded host may make the client pass over a pulse's frame for a newer one: that pulse is never flown.
    assert len(sent) >= 2 and sorted(first_thrust) == sorted(sent), (sent, first_thrust)
    assert min(late) == expected                           # never sooner, and the rule is not one period short
    assert late.count(expected) >= 2                       # a descheduled test process may make one pulse later


def test_the_smallest_recent_round_trip_is_the_link_delay_and_a_declared_delay_overrides_it():
    delay = LinkDelay()
    assert delay.delay_s() == 0.0                       # nothing measured yet
    for seconds in (0.038, 0.031, 0.036, 0.040):        # waits in the simulator's loop only ever add
        assert delay.add_round_trip(seconds)
    assert delay.delay_s() == 0.031 and delay.periods(0.01) == 3
    for seconds in [0.012] * 10:                        # the link got faster: the window forgets
        delay.add_round_trip(seconds)
    assert delay.periods(0.01) == 1
    delay.settings = LinkDelaySettings(delay_ms=20.0)
    assert delay.periods(0.01) == 2


@pytest.mark.parametrize("seconds", [-0.001, float("nan"), float("inf"), 5.0])
def test_a_round_trip_that_cannot_be_the_links_is_ignored(seconds):
    delay = LinkDelay()
    assert not delay.add_round_trip(seconds)
    assert delay.delay_s() == 0.0


def test_the_flight_core_tells_a_delay_input_policy_the_delay_and_the_operator_hears_it(delay_input_policy):
    params = load_vehicle("tiltrotor")
    world = SimWorld(params)
    core = FlightCore(params, policy_path=str(delay_input_policy))
    core.control(world.frame())
    assert core.policy.delay_periods == 0 and not core.take_events()   # lockstep: nothing to tell
    core.link_delay.add_round_trip(0.0312)
    core.control(world.frame())
    assert core.policy.delay_periods == 3
    assert [e.text for e in core.take_events()] == ["policy told a control delay of 3 periods (31 ms)"]
    core.policy.update(core.state, Setpoint(position_m=np.array([0.0, 0.0, 1.0])), 0.01)
    assert core.policy.last_observation[DELAY_INPUT.delay_index] == 3.0
    table = flight_parameters(core)
    table.get("POL_DELAY_MS").set(0.0)                  # declared: overrides the measurement
    core.control(world.frame())
    assert core.policy.delay_periods == 0 and core.take_events()


def test_a_policy_is_told_no_more_delay_than_it_trained_on_and_the_operator_hears_the_links(tmp_path):
    from learn.onnx_export import export_onnx
    from learn.trials import run_trial
    from learn.task import HoverTask

    trained = export_policy(TiltActor(layout=DELAY_INPUT), tmp_path / "trained_on_2.npz", ground=True, delay_max=2)
    onnx_path, _error = export_onnx(trained, tmp_path / "trained_on_2.onnx")
    params = load_vehicle("tiltrotor")
    for path in (trained, onnx_path):
        core = FlightCore(params, policy_path=str(path))
        assert core.policy.delay_max == 2
        flight_parameters(core).get("POL_DELAY_MS").set(50.0)
        core.control(SimWorld(params).frame())
        assert core.policy.delay_periods == 2
        assert [e.text for e in core.take_events()] == [
            "policy told a control delay of 2 periods, the most it trained on: the link's is 5 periods (50 ms)"]
        run_trial(params, dataclasses.replace(HoverTask(), max_steps=2), core.policy, 0,
                  conditions=TrialConditions.flight(delay_ms=40.0))
        assert core.policy.delay_periods == 2                       # a trial tells it no more either
    unrecorded = FlightCore(params, policy_path=str(export_policy(TiltActor(layout=DELAY_INPUT), tmp_path / "old.npz")))
    assert unrecorded.policy.delay_max is None                      # a file from before the record: told what the link is
    flight_parameters(unrecorded).get("POL_DELAY_MS").set(50.0)
    unrecorded.control(SimWorld(params).frame())
    assert unrecorded.policy.delay_periods == 5


def test_a_real_time_autopilot_measures_a_30_ms_sim_link_and_tells_the_policy(tmp_path, delay_input_policy):
    processes = launch(tmp_path, "tiltrotor", policy=str(delay_input_policy),
                       sitl_args=["--realtime", "--delay-ms", "30"],
                       autopilot_args=["--realtime", "--hover", "0", "0", "1", "--duration", "1.5"])
    try:
        assert processes.autopilot.wait(timeout=60) == 0
    finally:
        processes.stop()
    told = [m["message"] for topic, _, m in read_messages(processes.log_path, ["/events"])
            if "control delay" in m["message"]]
    # The delay is the smallest recent round trip: a first one slowed by a loaded host may say 4 periods
    # until the next ones come; the link's own 30 ms is what it settles on, and never less.
    periods = [int(t.split("control delay of ")[1].split()[0]) for t in told]
    assert told and told[-1].startswith("policy told a control delay of 3 periods (3") and min(periods) == 3, told
    summary = AutopilotSummary.read(processes.autopilot_summary)
    assert 30.0 <= summary.sim_link.round_trip_ms < 40.0 and "ms (TIMESYNC)" in summary.describe()


def test_only_answers_to_the_autopilots_own_timesync_requests_are_measured_and_each_once():
    import socket
    import time

    from autopilot.simclient import SimClient
    from vectorpilot.simlink import encode_timesync_answer, new_mavlink

    simulator = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    simulator.bind(("127.0.0.1", 0))
    simulator.settimeout(5.0)
    client = SimClient(load_vehicle("quadcopter"), sim_port=simulator.getsockname()[1])
    try:
        client.request_timesync()
        data, autopilot = simulator.recvfrom(1024)
        request = new_mavlink(1, 154).parse_buffer(data)[0]
        assert request.get_type() == "TIMESYNC" and request.tc1 == 0
        mav = new_mavlink(1, 154)
        forged = type("Forged", (), {"ts1": request.ts1 + 1})()
        for answer in (forged, request, request):        # a stamp we never sent, ours, ours again (duplicated)
            simulator.sendto(encode_timesync_answer(mav, time.monotonic_ns(), answer), autopilot)
        deadline = time.monotonic() + 5.0
        while len(client.round_trips_s) < 1 and time.monotonic() < deadline:
            client.poll_frame(0.05)
        client.poll_frame(0.2)
        assert len(client.round_trips_s) == 1 and 0.0 <= client.round_trips_s[0] < 1.0
    finally:
        client.close()
        simulator.close()
