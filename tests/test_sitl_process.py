"""`python -m sitl` as a process: its JSON summary, its printed lines, and what it imports."""

import json
import socket
import subprocess
import sys

import numpy as np

from autopilot.simclient import SimClient
from sitl.server import LinkCounters
from sitl.summary import SimSummary
from vectorpilot.messages import NO_TILT, ActuatorCommand
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.harness import free_port

# `python -m sitl`, then the top-level packages it had imported, as the last line of its output
SITL_THEN_MODULES = ("import json, runpy, sys\n"
                     "try:\n"
                     "    runpy.run_module('sitl', run_name='__main__', alter_sys=True)\n"
                     "except SystemExit as stop:\n"
                     "    code = stop.code\n"
                     "print(json.dumps(sorted({name.split('.')[0] for name in sys.modules})))\n"
                     "sys.exit(code)\n")


def sitl(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SITL_THEN_MODULES, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def imported(output: str) -> set[str]:
    return set(json.loads(output.strip().splitlines()[-1]))


def test_help_imports_nothing_of_the_autopilot_or_learning():
    process = sitl("--help")
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 0 and "--summary PATH" in output
    assert not imported(output) & {"autopilot", "learn", "torch", "vectorpilot_cli"}


def test_a_short_flight_writes_its_counters_as_json_and_imports_nothing_of_the_autopilot(tmp_path):
    params, port, path = load_vehicle("quadcopter"), free_port(), tmp_path / "sitl_summary.json"
    process = sitl("--vehicle", "quadcopter", "--port", port, "--duration", 0.2, "--summary", path)
    client = SimClient(params, "127.0.0.1", port)
    hover = ActuatorCommand(thrust_n=np.full(4, params.hover_thrust_n), tilt_rate_rads=NO_TILT)
    frame = client.connect(30.0)
    while frame is not None:
        client.send(frame.time_usec, hover)
        frame = client.receive_frame(1.0)
    output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, output
    summary = json.loads(path.read_text())
    assert summary["vehicle"] == "quadcopter" and summary["mode"] == "lockstep"
    assert summary["commands_applied"] == 20 and summary["frames_sent"] == 20 + summary["resends"]
    assert summary["stale_dropped"] == summary["malformed"] == summary["late_frames"] == 0
    assert summary["lateness"]["count"] == 0 and summary["answer_delay"]["count"] == 20
    assert summary["late_log"] == [] and summary["safed_at_s"] == []
    assert f"served {summary['frames_sent']} frames, applied 20 commands" in output
    assert not imported(output) & {"autopilot", "learn", "torch", "vectorpilot_cli"}


def real_time_counters() -> LinkCounters:
    counters = LinkCounters(frames_sent=400, commands_applied=390, late_frames=12, late_applied=3,
                            late_log=[(1.25, 0.0021, 0.0134), (2.5, -0.0004, None)], safed_at_s=[3.0])
    for seconds in (0.0001, 0.0002, 0.004):
        counters.lateness.add(seconds)
        counters.answer_delay.add(2 * seconds)
    return counters


def test_the_summary_reads_back_and_prints_the_lines_sitl_always_printed(tmp_path):
    counters = real_time_counters()
    summary = SimSummary.from_counters("tiltrotor", False, counters)
    summary.write(tmp_path / "summary.json")
    assert SimSummary.read(tmp_path / "summary.json") == summary
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["mode"] == "realtime" and written["late_applied"] == 3
    assert written["late_log"][1] == {"time_s": 2.5, "sent_late_s": -0.0004, "answer_after_s": None}
    assert written["lateness"] == {"count": 3, "p50_ms": counters.lateness.percentile(50) * 1e3,
                                   "p99_ms": counters.lateness.percentile(99) * 1e3, "max_ms": 4.0}
    assert summary.lines() == [
        "sitl: served 400 frames, applied 390 commands, dropped 0 stale and 0 malformed, resent 0, "
        "link dropped 0 and duplicated 0, 3 late answers flown",
        f"sitl: real time: 12 frames without an answer in time; frame lateness {counters.lateness.describe_ms()}; "
        f"frame sent to answer arrived {counters.answer_delay.describe_ms()}",
        "sitl: the autopilot went silent: motors cut at t = 3.00 s",
        "sitl: late frames at t = 1.25 s (sent +2.1 ms, answer after 13.4 ms), 2.50 s (sent -0.4 ms, no answer)"]


def test_the_harness_never_hands_one_port_to_two_processes(monkeypatch):
    """Two draws of one free port (a simulator's and its autopilot's ground link, picked before
    either binds) once gave the simulator a port the test's ground station had bound first."""
    from vectorpilot_cli import harness

    first = free_port()
    draw, forced = harness._PORT_CHOICE.randrange, [first, first]   # the same port, drawn again
    monkeypatch.setattr(harness._PORT_CHOICE, "randrange", lambda low, high: forced.pop() if forced else draw(low, high))
    second = free_port()
    assert not forced and second != first


def test_the_harness_picks_ports_below_the_range_the_kernel_hands_to_unbound_sockets():
    from vectorpilot_cli.harness import LOWEST_PORT, first_ephemeral_port

    first_ephemeral = first_ephemeral_port()
    assert first_ephemeral > LOWEST_PORT                     # the range was read, not the fallback
    ports = {free_port() for _ in range(20)}
    assert all(LOWEST_PORT <= port < first_ephemeral for port in ports), ports
    assert len(ports) > 1                                    # drawn, not one fixed port
    for port in ports:                                       # and free on loopback
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", port))
