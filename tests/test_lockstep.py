"""sitl and autopilot as real processes on a loopback UDP sim link, in lockstep."""

import re
import subprocess
import sys
import tempfile

import pytest

from vectorpilot_cli.harness import free_port


def fly(vehicle: str, controller: str = "pid", seconds: float = 4.0, seed: int = 0, sitl_args=()):
    port = free_port()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port),
                             "--duration", str(seconds), "--seed", str(seed), *sitl_args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with tempfile.TemporaryDirectory(prefix="vp-lockstep-") as state:
            pilot = subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--controller", controller,
                                    "--sim-port", str(port), "--hover", "0", "0", "2", "--timeout", "1",
                                    "--gcs-bind", "127.0.0.1:0", "--gcs-target", f"127.0.0.1:{free_port()}",
                                    "--state-dir", state],
                                   capture_output=True, text=True, timeout=120)
        sitl_out, sitl_err = sitl.communicate(timeout=30)
    finally:
        sitl.kill()
    assert pilot.returncode == 0, pilot.stderr
    assert sitl.returncode == 0, sitl_err
    return pilot.stdout, sitl_out


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_autopilot_takes_off_and_holds_position_over_the_sim_link(vehicle):
    pilot, sitl = fly(vehicle)
    ticks = int(re.search(r"(\d+) ticks", pilot).group(1))
    error_cm = float(re.search(r"([\d.]+) cm from the setpoint", pilot).group(1))
    assert ticks == 400  # one control tick per 10 ms frame, none lost
    assert error_cm < 5.0, pilot
    assert "applied 400 commands, dropped 0 stale and 0 malformed" in sitl


def test_two_seeded_lockstep_runs_end_in_the_identical_state():
    first, _ = fly("tiltrotor", seconds=2.0)
    second, _ = fly("tiltrotor", seconds=2.0)
    position = re.compile(r"final position ([^;]+);")
    assert position.search(first).group(1) == position.search(second).group(1)


def test_lost_duplicated_and_delayed_packets_do_not_change_a_lockstep_flight():
    clean, _ = fly("tiltrotor", seconds=2.0)
    faulty, sitl = fly("tiltrotor", seconds=2.0, sitl_args=["--loss", "0.05", "--duplicate", "0.05", "--delay-ms", "1"])
    position = re.compile(r"final position ([^;]+);")
    assert position.search(clean).group(1) == position.search(faulty).group(1)
    dropped = int(re.search(r"link dropped (\d+)", sitl).group(1))
    duplicated = int(re.search(r"duplicated (\d+)", sitl).group(1))
    assert dropped > 5 and duplicated > 5
